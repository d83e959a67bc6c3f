"""The SQLite store: the pipeline's one writer, and the only module that speaks SQL.

Tables: ``schema`` (one row: the schema version; a store with another version is refused),
``runs`` (one row per cell, primary key the cell identity), ``refs`` (the paper gains' cost per
task and scenario bank), ``policies`` (``evaluate-agent`` results), ``paper_evals`` (the blocks
of episodes of ``quadatt paper``'s Cases 2 and 3, keyed by their content hash). The
coordinator writes each run as soon as it ends, in ONE transaction (WAL journal), so a SIGKILL
at any moment leaves either the whole row or nothing, and a rerun (which skips ``done`` cells)
stores each cell exactly once. Lists (seeds, histories, gains, payloads) are stored as JSON text.
"""
from __future__ import annotations

import json
import os
import sqlite3
from contextlib import contextmanager
from datetime import datetime, timezone

SCHEMA_VERSION = 1

RUN_COLUMNS = [
    # identity
    ("cell_id", "TEXT PRIMARY KEY"), ("task", "TEXT"), ("task_hash", "TEXT"),
    ("task_spec", "TEXT"), ("optimizer", "TEXT"), ("params", "TEXT"), ("run", "INTEGER"),
    ("budget", "INTEGER"), ("plan_seed", "INTEGER"), ("optimizer_seed", "INTEGER"),
    ("train_seeds", "TEXT"), ("train_inertia", "TEXT"), ("heldout_hash", "TEXT"),
    # provenance
    ("version", "TEXT"), ("git_commit", "TEXT"), ("git_dirty", "INTEGER"),
    ("numpy", "TEXT"), ("numba", "TEXT"), ("scipy", "TEXT"), ("gymnasium", "TEXT"),
    ("sb3", "TEXT"), ("python", "TEXT"), ("platform", "TEXT"), ("host", "TEXT"),
    ("started", "TEXT"), ("ended", "TEXT"), ("wall_s", "REAL"),
    # result
    ("status", "TEXT"), ("error", "TEXT"), ("evaluations", "INTEGER"),
    ("episodes_train", "INTEGER"), ("episodes_heldout", "INTEGER"),
    ("final_cost", "REAL"), ("heldout_cost", "REAL"), ("best_gains", "TEXT"),
    ("history", "TEXT"), ("heldout_curve", "TEXT"),
]
JSON_COLUMNS = {"train_seeds", "train_inertia", "best_gains", "history", "heldout_curve",
                "task_spec"}
#: columns that vary between identical reruns (excluded when comparing stores)
VOLATILE = {"git_commit", "git_dirty", "numpy", "numba", "scipy", "gymnasium", "sb3", "python",
            "platform", "host", "started", "ended", "wall_s"}

POLICY_COLUMNS = [
    ("policy_id", "TEXT PRIMARY KEY"), ("agent", "TEXT"), ("mode", "TEXT"), ("task", "TEXT"),
    ("task_hash", "TEXT"), ("heldout_hash", "TEXT"), ("plan_seed", "INTEGER"),
    ("seed", "INTEGER"), ("timesteps", "INTEGER"), ("train_steps", "INTEGER"),
    ("train_episodes", "INTEGER"),
    ("loaded_from", "TEXT"), ("heldout_cost", "REAL"), ("heldout_episodes", "INTEGER"),
    ("version", "TEXT"), ("git_commit", "TEXT"), ("git_dirty", "INTEGER"), ("sb3", "TEXT"),
    ("started", "TEXT"), ("ended", "TEXT"), ("wall_s", "REAL"), ("status", "TEXT"),
    ("error", "TEXT"),
]


REF_COLUMNS = [("task_hash", "TEXT"), ("heldout_hash", "TEXT"), ("name", "TEXT"),
               ("gains", "TEXT"), ("heldout_cost", "REAL")]
REF_KEY = "task_hash, heldout_hash, name"
BLOCK_COLUMNS = [
    ("key", "TEXT PRIMARY KEY"), ("cas", "TEXT"), ("setting", "TEXT"), ("spec", "TEXT"),
    ("payload", "TEXT"), ("version", "TEXT"), ("created", "TEXT"), ("wall_s", "REAL"),
]


class StoreError(ValueError):
    """The store cannot be used (unwritable path, not a store, other schema version)."""


def _ddl(name, cols, key=None) -> str:
    body = ", ".join(f"{c} {t}" for c, t in cols) + (f", PRIMARY KEY ({key})" if key else "")
    return f"CREATE TABLE IF NOT EXISTS {name} ({body})"


def _replace(name, cols) -> str:
    return (f"INSERT OR REPLACE INTO {name} ({', '.join(c for c, _ in cols)}) "
            f"VALUES ({', '.join('?' * len(cols))})")


def _select(name, cols, order) -> str:
    return f"SELECT {', '.join(c for c, _ in cols)} FROM {name} ORDER BY {order}"


class Store:
    """Open (or create) the store at ``path``; raises :class:`StoreError` if unusable."""

    def __init__(self, path: str):
        self.path = str(path)
        parent = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(parent):
            raise StoreError(f"store {self.path!r}: directory {parent!r} does not exist")
        try:
            self._db = sqlite3.connect(self.path, timeout=30, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            tables = {r[0] for r in self._db.execute(
                "SELECT name FROM sqlite_master WHERE type='table'")}
        except sqlite3.Error as exc:
            raise StoreError(f"store {self.path!r} cannot be opened as SQLite: {exc}") from None
        self._check_schema(tables)
        try:
            with self.transaction():
                self._db.execute("CREATE TABLE IF NOT EXISTS schema (version INTEGER)")
                if not self._db.execute("SELECT 1 FROM schema").fetchall():
                    self._db.execute("INSERT INTO schema VALUES (?)", (SCHEMA_VERSION,))
                self._db.execute(_ddl("runs", RUN_COLUMNS))
                self._db.execute(_ddl("policies", POLICY_COLUMNS))
                self._db.execute(_ddl("refs", REF_COLUMNS, key=REF_KEY))
                self._db.execute(_ddl("paper_evals", BLOCK_COLUMNS))
        except sqlite3.Error as exc:
            raise StoreError(f"store {self.path!r} cannot be written: {exc}") from None

    def _check_schema(self, tables: set[str]) -> None:
        if "schema" in tables:
            rows = self._db.execute("SELECT version FROM schema").fetchall()
            if rows != [(SCHEMA_VERSION,)]:
                self._db.close()
                raise StoreError(f"store {self.path!r} has schema version "
                                 f"{[r[0] for r in rows]}; this leaderboard reads and writes "
                                 f"only version {SCHEMA_VERSION} (use another --store)")
        elif tables:
            self._db.close()
            raise StoreError(f"store {self.path!r} is an SQLite file but not a leaderboard store "
                             f"(tables {sorted(tables)}); use another --store")

    def transaction(self) -> _Txn:
        return _Txn(self._db)

    def close(self) -> None:
        self._db.close()

    # ---- runs ----------------------------------------------------------------------------
    def done_ids(self) -> set[str]:
        return {r[0] for r in self._db.execute("SELECT cell_id FROM runs WHERE status='done'")}

    def failed_ids(self) -> set[str]:
        return {r[0] for r in self._db.execute("SELECT cell_id FROM runs WHERE status='failed'")}

    def put_result(self, cell, result: dict, prov: dict) -> None:
        """Store a finished cell (``engine.run_cell``'s result and the coordinator's
        :func:`provenance`) in one transaction."""
        self.put_run(run_row(cell, result, prov))

    def put_run(self, row: dict) -> None:
        """Insert (or replace a failed) run row in one transaction."""
        vals = [json.dumps(row.get(c)) if c in JSON_COLUMNS else row.get(c)
                for c, _ in RUN_COLUMNS]
        with self.transaction():
            self._db.execute(_replace("runs", RUN_COLUMNS), vals)

    def runs(self, cell_ids=None) -> list[dict]:
        names = [c for c, _ in RUN_COLUMNS]
        out = []
        for r in self._db.execute(_select("runs", RUN_COLUMNS, "task, optimizer, run")):
            d = {c: (json.loads(v) if c in JSON_COLUMNS and v is not None else v)
                 for c, v in zip(names, r, strict=True)}
            if cell_ids is None or d["cell_id"] in cell_ids:
                out.append(d)
        return out

    # ---- references ----------------------------------------------------------------------
    def put_ref(self, task_hash, heldout_hash, name, gains, cost) -> None:
        with self.transaction():
            self._db.execute(_replace("refs", REF_COLUMNS),
                             (task_hash, heldout_hash, name, json.dumps(list(gains)), cost))

    def ref(self, task_hash, heldout_hash, name="paper"):
        r = self._db.execute("SELECT heldout_cost FROM refs WHERE task_hash=? AND "
                             "heldout_hash=? AND name=?",
                             (task_hash, heldout_hash, name)).fetchone()
        return None if r is None else r[0]

    # ---- policies ------------------------------------------------------------------------
    def put_policy(self, row: dict) -> None:
        with self.transaction():
            self._db.execute(_replace("policies", POLICY_COLUMNS),
                             [row.get(c) for c, _ in POLICY_COLUMNS])

    def policies(self) -> list[dict]:
        names = [c for c, _ in POLICY_COLUMNS]
        return [dict(zip(names, r, strict=True)) for r in
                self._db.execute(_select("policies", POLICY_COLUMNS, "task, heldout_cost"))]

    # ---- blocks of episodes (quadatt paper, Cases 2 and 3) -------------------------------
    def put_block(self, key: str, case: str, setting: str, spec: dict, payload: dict,
                  wall_s: float) -> None:
        """Store one block (``setting``: the setting's key) in one transaction."""
        import quad_att_env

        created = datetime.now(timezone.utc).isoformat(timespec="seconds")
        with self.transaction():
            self._db.execute(_replace("paper_evals", BLOCK_COLUMNS),
                             (key, case, setting, json.dumps(spec), json.dumps(payload),
                              quad_att_env.__version__, created, wall_s))

    def get_block(self, key: str):
        """The payload stored under ``key``, or None."""
        r = self._db.execute("SELECT payload FROM paper_evals WHERE key=?", (key,)).fetchone()
        return None if r is None else json.loads(r[0])

    def block_stats(self) -> tuple[int, float]:
        """(number of stored blocks, their summed simulation wall time in seconds)."""
        n, wall = self._db.execute("SELECT COUNT(*), SUM(wall_s) FROM paper_evals").fetchone()
        return int(n), float(wall or 0.0)


@contextmanager
def using(store):
    """``store`` as an open :class:`Store`: a Store is used as it is, a path is opened here
    and closed on exit."""
    if isinstance(store, Store):
        yield store
        return
    st = Store(store)
    try:
        yield st
    finally:
        st.close()


class _Txn:
    """``BEGIN IMMEDIATE`` ... ``COMMIT`` (``ROLLBACK`` on error): one atomic write."""

    def __init__(self, db):
        self.db = db

    def __enter__(self):
        self.db.execute("BEGIN IMMEDIATE")
        return self.db

    def __exit__(self, exc_type, *_):
        self.db.execute("ROLLBACK" if exc_type else "COMMIT")
        return False


def run_row(cell, result: dict, prov: dict) -> dict:
    """The store row of a finished cell: identity + provenance + result."""
    return {**prov, **result,
            "cell_id": cell.id, "task": cell.task.name, "task_hash": cell.task.hash,
            "task_spec": cell.task.to_json(), "optimizer": cell.optimizer,
            "params": cell.params, "run": cell.run, "budget": cell.budget,
            "plan_seed": cell.plan_seed, "optimizer_seed": cell.optimizer_seed,
            "train_seeds": list(cell.train.gusts),
            "train_inertia": None if cell.train.inertia is None
            else [list(v) for v in cell.train.inertia],
            "heldout_hash": cell.heldout.hash, "version": cell.version}


def provenance() -> dict:
    """Versions, platform and git state of the coordinator (stored beside every run)."""
    import platform
    import subprocess
    import sys
    from importlib import metadata

    import quad_att_env

    def ver(pkg):
        try:
            return metadata.version(pkg)
        except metadata.PackageNotFoundError:
            return None

    here = os.path.dirname(os.path.abspath(__file__))
    commit, dirty = None, None
    try:
        commit = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=5, check=True).stdout.strip() or None
        st = subprocess.run(["git", "-C", here, "status", "--porcelain"], capture_output=True,
                            text=True, timeout=5, check=True).stdout
        dirty = int(bool(st.strip()))
    except (OSError, subprocess.SubprocessError):
        pass
    return {"version": quad_att_env.__version__, "git_commit": commit, "git_dirty": dirty,
            "numpy": ver("numpy"), "numba": ver("numba"), "scipy": ver("scipy"),
            "gymnasium": ver("gymnasium"), "sb3": ver("stable-baselines3"),
            "python": sys.version.split()[0], "platform": platform.platform()}
