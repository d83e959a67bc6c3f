"""The arrows of the house point one way: experiments -> optimizers, experiments -> quad_att_env.

``quad_att_env`` (the model, kernel, tasks and envs) imports neither ``optimizers`` nor
``experiments``; ``optimizers`` imports neither ``quad_att_env`` nor ``experiments``. Checked
statically (every import statement of every module) and at run time (what importing the
package and making the env actually loads).
"""
from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
FORBIDDEN = {"quad_att_env": {"optimizers", "experiments"},
             "optimizers": {"quad_att_env", "experiments"}}


def _imports(path: pathlib.Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            yield node.module or ""


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_import_statement_points_the_wrong_way(package):
    files = sorted((ROOT / package).rglob("*.py"))
    assert len(files) >= 5, files
    bad = [(str(p.relative_to(ROOT)), m) for p in files for m in _imports(p)
           if m.split(".")[0] in FORBIDDEN[package]]
    assert bad == []


def test_the_static_check_sees_a_wrong_import(tmp_path):
    p = tmp_path / "m.py"
    p.write_text("import numpy\nfrom optimizers.base import Box\n")
    assert [m for m in _imports(p) if m.split(".")[0] in FORBIDDEN["quad_att_env"]] == [
        "optimizers.base"]


def test_importing_the_core_and_making_the_env_loads_neither():
    code = ("import sys, gymnasium as gym, numpy as np, quad_att_env\n"
            "t = quad_att_env.make_task('paper-step', horizon=0.1)\n"
            "t.evaluate(t.paper_gains())\n"
            "env = gym.make('QuadAttitude-v0', horizon=0.1); env.reset(seed=0)\n"
            "env.step(env.action_space.sample())\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('optimizers', 'experiments')))\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
