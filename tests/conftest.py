"""Shared test configuration: the `rl` marker skips cleanly without stable-baselines3, and
`slow` tests can be deselected with ``-m "not slow"``.

``pip install -e ".[dev]"`` (no RL extra) followed by ``python -m pytest -q`` must pass: every
test that needs SB3 (or torch) is marked ``@pytest.mark.rl`` or calls
``pytest.importorskip("stable_baselines3")``.
"""
from __future__ import annotations

import importlib.util
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
HAVE_SB3 = importlib.util.find_spec("stable_baselines3") is not None


def pytest_collection_modifyitems(config, items):
    if HAVE_SB3:
        return
    skip = pytest.mark.skip(reason="needs stable-baselines3: pip install 'quad-att-env[rl]'")
    for item in items:
        if "rl" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def root() -> pathlib.Path:
    """The repository root (for subprocess tests that run the package from source)."""
    return ROOT
