"""The SQLite store: the pipeline's one writer.

Tables: ``schema`` (one row: the schema version; a store with another version is refused),
``runs`` (one row per cell, primary key the cell identity), ``refs`` (the paper gains' held-out
cost per task and bank), ``policies`` (``evaluate-agent`` results). The coordinator writes each
run as soon as it ends, in ONE transaction (WAL journal), so a SIGKILL at any moment leaves
either the whole row or nothing, and a rerun (which skips ``done`` cells) stores each cell
exactly once. Lists (seeds, histories, gains) are stored as JSON text.
"""
from __future__ import annotations

import json
import os
import sqlite3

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


class StoreError(ValueError):
    """The store cannot be used (unwritable path, not a store, other schema version)."""


def _ddl(name, cols):
    return f"CREATE TABLE IF NOT EXISTS {name} ({', '.join(f'{c} {t}' for c, t in cols)})"


class Store:
    """Open (or create) the store at ``path``; raises :class:`StoreError` if unusable."""

    def __init__(self, path: str):
        self.path = str(path)
        parent = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(parent):
            raise StoreError(f"store {self.path!r}: directory {parent!r} does not exist")
        try:
            self.db = sqlite3.connect(self.path, timeout=30, isolation_level=None)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=FULL")
            tables = {r[0] for r in self.db.execute(
                "SELECT name FROM sqlite_master WHERE type='table'")}
        except sqlite3.Error as exc:
            raise StoreError(f"store {self.path!r} cannot be opened as SQLite: {exc}") from None
        if "schema" in tables:
            rows = self.db.execute("SELECT version FROM schema").fetchall()
            if rows != [(SCHEMA_VERSION,)]:
                found = [r[0] for r in rows]
                self.db.close()
                raise StoreError(f"store {self.path!r} has schema version {found}; this "
                                 f"leaderboard reads and writes only version {SCHEMA_VERSION} "
                                 f"(use another --store)")
        elif tables:
            self.db.close()
            raise StoreError(f"store {self.path!r} is an SQLite file but not a leaderboard store "
                             f"(tables {sorted(tables)}); use another --store")
        try:
            with self.transaction():
                self.db.execute("CREATE TABLE IF NOT EXISTS schema (version INTEGER)")
                if not self.db.execute("SELECT 1 FROM schema").fetchall():
                    self.db.execute("INSERT INTO schema VALUES (?)", (SCHEMA_VERSION,))
                self.db.execute(_ddl("runs", RUN_COLUMNS))
                self.db.execute(_ddl("policies", POLICY_COLUMNS))
                self.db.execute("CREATE TABLE IF NOT EXISTS refs (task_hash TEXT, heldout_hash "
                                "TEXT, name TEXT, gains TEXT, heldout_cost REAL, "
                                "PRIMARY KEY (task_hash, heldout_hash, name))")
        except sqlite3.Error as exc:
            raise StoreError(f"store {self.path!r} cannot be written: {exc}") from None

    # --------------------------------------------------------------------------------------
    def transaction(self):
        return _Txn(self.db)

    def close(self) -> None:
        self.db.close()

    def done_ids(self) -> set[str]:
        return {r[0] for r in self.db.execute("SELECT cell_id FROM runs WHERE status='done'")}

    def failed_ids(self) -> set[str]:
        return {r[0] for r in self.db.execute("SELECT cell_id FROM runs WHERE status='failed'")}

    def put_run(self, row: dict) -> None:
        """Insert (or replace a failed) run row in one transaction."""
        names = [c for c, _ in RUN_COLUMNS]
        vals = [json.dumps(row.get(c)) if c in JSON_COLUMNS else row.get(c) for c in names]
        with self.transaction():
            self.db.execute(f"INSERT OR REPLACE INTO runs ({', '.join(names)}) "
                            f"VALUES ({', '.join('?' * len(names))})", vals)

    def runs(self, cell_ids=None) -> list[dict]:
        names = [c for c, _ in RUN_COLUMNS]
        rows = self.db.execute(f"SELECT {', '.join(names)} FROM runs ORDER BY task, optimizer, "
                               f"run").fetchall()
        out = []
        for r in rows:
            d = {c: (json.loads(v) if c in JSON_COLUMNS and v is not None else v)
                 for c, v in zip(names, r, strict=True)}
            if cell_ids is None or d["cell_id"] in cell_ids:
                out.append(d)
        return out

    def put_ref(self, task_hash, heldout_hash, name, gains, cost) -> None:
        with self.transaction():
            self.db.execute("INSERT OR REPLACE INTO refs VALUES (?, ?, ?, ?, ?)",
                            (task_hash, heldout_hash, name, json.dumps(list(gains)), cost))

    def ref(self, task_hash, heldout_hash, name="paper"):
        r = self.db.execute("SELECT heldout_cost FROM refs WHERE task_hash=? AND heldout_hash=? "
                            "AND name=?", (task_hash, heldout_hash, name)).fetchone()
        return None if r is None else r[0]

    def put_policy(self, row: dict) -> None:
        names = [c for c, _ in POLICY_COLUMNS]
        with self.transaction():
            self.db.execute(f"INSERT OR REPLACE INTO policies ({', '.join(names)}) "
                            f"VALUES ({', '.join('?' * len(names))})",
                            [row.get(c) for c in names])

    def block_stats(self) -> tuple[int, float]:
        """(count, total wall s) of the stored Case 2/3 blocks of `quadatt paper`."""
        return tuple(self.db.execute("SELECT COUNT(*), COALESCE(SUM(wall_s), 0.0) "
                                     "FROM paper_evals").fetchone())

    def policies(self) -> list[dict]:
        names = [c for c, _ in POLICY_COLUMNS]
        rows = self.db.execute(f"SELECT {', '.join(names)} FROM policies ORDER BY task, "
                               f"heldout_cost").fetchall()
        return [dict(zip(names, r, strict=True)) for r in rows]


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
