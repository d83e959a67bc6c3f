"""Plug-in optimizers that misbehave in a worker process (the fault tests'; see
:mod:`tests.experiments.fault_helpers`). Importing this module registers them; the tests do it
only inside ``fault_helpers.plugins()``, workers through ``--preload``."""
from __future__ import annotations

import os
import signal
import time

import numpy as np

import optimizers
from optimizers.baselines import RandomSearch


def in_worker() -> bool:
    import multiprocessing as mp

    if mp.parent_process() is not None:
        return True
    try:
        from distributed import get_worker

        get_worker()
        return True
    except (ImportError, ValueError):
        return False


class KillsItsWorker(RandomSearch):
    def _ask(self):
        if in_worker():
            os.kill(os.getpid(), signal.SIGKILL)
        return super()._ask()


class Hangs(RandomSearch):
    everywhere = False

    def _ask(self):
        while self.everywhere or in_worker():
            time.sleep(0.05)
        return super()._ask()


class HangsHere(Hangs):
    everywhere = True


class Allocates(RandomSearch):
    def _ask(self):
        if in_worker():
            import resource

            if resource.getrlimit(resource.RLIMIT_AS)[0] == resource.RLIM_INFINITY:
                raise RuntimeError("fault-alloc runs only under a memory limit (it would take "
                                   "16 GiB of a shared machine)")
            hog = np.ones(2 ** 31)          # 16 GiB, touched
            hog[-1] = 0.0
        return super()._ask()


class Slow(RandomSearch):
    """``random``, but its first ask in a worker sleeps 3 s (a cell surely running when a
    test kills its worker)."""

    def _ask(self):
        if in_worker() and self.n_evals == 0:
            time.sleep(3.0)
        return super()._ask()


for _name, _cls in (("fault-kill", KillsItsWorker), ("fault-hang", Hangs),
                    ("fault-hang-here", HangsHere), ("fault-alloc", Allocates),
                    ("fault-slow", Slow)):
    if _name not in optimizers.available():
        optimizers.register(_name, _cls, description="a fault test's misbehaving plug-in")
