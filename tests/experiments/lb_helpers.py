"""Helpers for the leaderboard tests: plain external agents and store readers.

Imported as ``tests.experiments.lb_helpers`` by the leaderboard tests and, as
``tests.experiments.lb_helpers:paper_policy`` / ``...:PaperPredictor``, by ``quadatt
evaluate-agent`` (importable wherever the repository root is on ``sys.path``: pytest's
``pythonpath = ["."]``, or ``python -m experiments.cli`` run from the root).
"""
from __future__ import annotations

import hashlib
import os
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
    """A store's runs by cell id (``RunRow``), the columns that vary between identical reruns
    (``VOLATILE``: timing and provenance) set to None."""
    import dataclasses

    from experiments.runtime.store import VOLATILE, Store

    with Store(db, readonly=True) as s:
        return {r.cell_id: dataclasses.replace(r, **dict.fromkeys(VOLATILE)) for r in s.runs()}


#: the tables of a schema-1 store, as the first stores created them (before the policies'
#: distribution columns of version 2): the migration tests build old stores from this, not
#: from the code's current schema
V1_DDL = (
    "CREATE TABLE schema (version INTEGER)",
    "CREATE TABLE runs (cell_id TEXT PRIMARY KEY, task TEXT, task_hash TEXT, task_spec TEXT, "
    "optimizer TEXT, params TEXT, run INTEGER, budget INTEGER, plan_seed INTEGER, "
    "optimizer_seed INTEGER, train_seeds TEXT, train_inertia TEXT, heldout_hash TEXT, "
    "version TEXT, git_commit TEXT, git_dirty INTEGER, numpy TEXT, numba TEXT, scipy TEXT, "
    "gymnasium TEXT, sb3 TEXT, python TEXT, platform TEXT, host TEXT, started TEXT, "
    "ended TEXT, wall_s REAL, status TEXT, error TEXT, evaluations INTEGER, "
    "episodes_train INTEGER, episodes_heldout INTEGER, final_cost REAL, heldout_cost REAL, "
    "best_gains TEXT, history TEXT, heldout_curve TEXT)",
    "CREATE TABLE policies (policy_id TEXT PRIMARY KEY, agent TEXT, mode TEXT, task TEXT, "
    "task_hash TEXT, heldout_hash TEXT, plan_seed INTEGER, seed INTEGER, timesteps INTEGER, "
    "train_steps INTEGER, train_episodes INTEGER, loaded_from TEXT, heldout_cost REAL, "
    "heldout_episodes INTEGER, version TEXT, git_commit TEXT, git_dirty INTEGER, sb3 TEXT, "
    "started TEXT, ended TEXT, wall_s REAL, status TEXT, error TEXT)",
    "CREATE TABLE refs (task_hash TEXT, heldout_hash TEXT, name TEXT, gains TEXT, "
    "heldout_cost REAL, PRIMARY KEY (task_hash, heldout_hash, name))",
    "CREATE TABLE paper_evals (key TEXT PRIMARY KEY, cas TEXT, setting TEXT, spec TEXT, "
    "payload TEXT, version TEXT, created TEXT, wall_s REAL)",
)
#: the header marker of a store ("QATE"), as the first stores wrote it
V1_APPLICATION_ID = 0x51415445


def v1_store(path: str, *sql: str, version: int = 1) -> None:
    """A store as the first quad-att-env wrote it (marker, ``schema`` row ``version``, the
    version-1 tables), then the statements ``sql`` (rows to hold)."""
    con = sqlite3.connect(path)
    con.execute(f"PRAGMA application_id={V1_APPLICATION_ID}")
    for q in V1_DDL:
        con.execute(q)
    con.execute("INSERT INTO schema VALUES (?)", (version,))
    for q in sql:
        con.execute(q)
    con.commit()
    con.close()


def digest(path) -> str:
    """sha256 of a file's bytes."""
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def beside(path) -> list[str]:
    """Files next to ``path`` that share its name (``-wal``, ``-shm``, ``.lock``)."""
    d, name = os.path.split(str(path))
    return sorted(f for f in os.listdir(d) if f.startswith(name) and f != name)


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
