"""Helpers for the leaderboard tests: plain external agents and store readers.

Imported as ``tests.experiments.lb_helpers`` by the leaderboard tests and, as
``tests.experiments.lb_helpers:paper_policy`` / ``...:PaperPredictor``, by ``quadatt
evaluate-agent`` (importable wherever the repository root is on ``sys.path``: pytest's
``pythonpath = ["."]``, or ``python -m experiments.cli`` run from the root).
"""
from __future__ import annotations

import sqlite3

import numpy as np

import quad_att_env

_TASK = quad_att_env.make_task("paper-step")
#: Table 2 gains in the env's [-1, 1] action coordinates (a constant policy: a fixed tuning)
PAPER_ACTION = _TASK.space.to_symmetric(_TASK.paper_gains()).astype(np.float32)


def paper_policy(obs):
    """A plain callable obs -> action: the paper's gains, whatever the observation."""
    return PAPER_ACTION


class PaperPredictor:
    """An SB3-style object: ``predict(obs, deterministic)`` returns ``(action, state)``."""

    def predict(self, obs, deterministic=True):
        return PAPER_ACTION, None


def rows_of(db):
    """A store's runs by cell id, without the columns that vary between identical reruns
    (``store.VOLATILE``: timing and provenance)."""
    from experiments.leaderboard import store

    with store.Store(db, readonly=True) as s:
        return {r["cell_id"]: {k: v for k, v in r.items() if k not in store.VOLATILE}
                for r in s.runs()}


def table(db: str, sql: str) -> list[tuple]:
    con = sqlite3.connect(db)
    try:
        return con.execute(sql).fetchall()
    finally:
        con.close()


def zero_torque(obs):
    """A torque-mode policy: no torque at all (the gusts and steps go uncorrected)."""
    return np.zeros(3, dtype=np.float32)


def pid_and_square(x):
    """An executor job (module-level, so a spawned worker imports it by name)."""
    import os

    return os.getpid(), x * x


def crash_in_run(dim, budget, seed, **params):
    """A plug-in optimizer (registry signature): random search, except that it raises in the
    run whose optimizer seed the environment variable QUADATT_TEST_CRASH_SEED names."""
    import os

    import optimizers

    if str(seed) == os.environ.get("QUADATT_TEST_CRASH_SEED"):
        raise RuntimeError(f"crashed in the run with optimizer seed {seed}")
    return optimizers.make("random", dim=dim, budget=budget, seed=seed, **params)
