"""The one helper that keeps a library's global random state apart from the caller's.

Libraries such as stable-baselines3, Nevergrad and Optuna seed and draw from Python's
``random``, numpy's legacy global generator and torch's global generator. Inside
``with sandbox:`` those generators are the sandbox's own; outside they are the caller's,
unchanged:

* on entry the caller's states are saved and the sandbox's installed: seeded from ``seed``
  the first time (``seed=None``: left as the caller's, i.e. only save and restore), the state
  saved at the last exit afterwards;
* on exit the sandbox's states are saved and the caller's restored.

So a run's draws depend on its seed only (same seed, same draws, whatever the caller draws in
between), and the caller's generators are never advanced by a library. ``torch=True`` adds
torch's CPU generator (torch is imported; ``"auto"``: only when torch is already imported) and
``torch_threads`` sets torch's intra-op thread count inside (restored on exit).

Not re-entrant: a sandbox is entered by one thread at a time, which is how the ask/tell
adapters use it (the worker thread runs only while the caller is blocked inside ``with``).
"""

from __future__ import annotations

import random
import sys

import numpy as np

__all__ = ["RNGSandbox"]


class RNGSandbox:
    """``with RNGSandbox(seed):`` -- see the module docstring."""

    def __init__(self, seed: int | None = None, *, torch: bool | str = False,
                 torch_threads: int | None = None):
        if torch not in (True, False, "auto"):
            raise ValueError(f"torch must be True, False or 'auto', got {torch!r}")
        self.seed = seed
        self.torch = torch
        self.torch_threads = torch_threads
        self._own = None        # (random, numpy, torch) states saved at the last exit
        self._saved = None      # the caller's, while inside

    def _torch(self):
        if self.torch is True:
            import torch  # noqa: PLC0415

            return torch
        if self.torch == "auto":
            return sys.modules.get("torch")
        return None

    def __enter__(self):
        if self._saved is not None:
            raise RuntimeError("RNGSandbox is not re-entrant (already entered)")
        th = self._torch()
        self._saved = (random.getstate(), np.random.get_state(),
                       None if th is None else th.get_rng_state(),
                       None if th is None else th.get_num_threads(), th)
        if self._own is not None:
            random.setstate(self._own[0])
            np.random.set_state(self._own[1])
            if th is not None and self._own[2] is not None:
                th.set_rng_state(self._own[2])
        elif self.seed is not None:
            random.seed(self.seed)
            np.random.seed(self.seed)
            if th is not None:
                th.manual_seed(self.seed)
        if th is not None and self.torch_threads is not None:
            th.set_num_threads(self.torch_threads)
        return self

    def __exit__(self, *exc):
        py, npst, tst, threads, th = self._saved
        self._saved = None
        if self.seed is not None:
            self._own = (random.getstate(), np.random.get_state(),
                         None if th is None else th.get_rng_state())
        random.setstate(py)
        np.random.set_state(npst)
        if th is not None:
            th.set_rng_state(tst)
            th.set_num_threads(threads)
        return False
