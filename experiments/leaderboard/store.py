"""The SQLite store: the pipeline's one writer, and the only module that speaks SQL.

Tables: ``schema`` (one row: the schema version; a store with another version is refused),
``runs`` (one row per cell, primary key the cell identity), ``refs`` (the paper gains' cost per
task and scenario bank), ``policies`` (``evaluate-agent`` results; columns added since a store
was written are added to it by its first writable open, a reader sees them as None),
``paper_evals`` (the blocks of episodes of ``quadatt paper``'s Cases 2 and 3, keyed by their
content hash). The coordinator writes each run as soon as it ends, in ONE transaction (WAL
journal), so a SIGKILL at any moment leaves either the whole row or nothing, and a rerun (which
skips ``done`` cells) stores each cell exactly once. Lists (seeds, histories, gains, payloads,
a policy's peak torque) are stored as JSON text.

Faults (docs/leaderboard.md, "Faults"): a file is inspected read-only (immutable: no journal
files appear beside it) before anything is written - a store carries ``PRAGMA application_id``
:data:`APPLICATION_ID`; another program's SQLite file, a file that is not SQLite, a damaged
file (``quick_check``), another schema version or a read-only place is refused with a
:class:`StoreError` naming the file and what to do. An SQLite error in a write (a full disk)
rolls the transaction back and becomes a StoreError. One coordinator writes runs at a time
(:meth:`Store.claim`: ``PATH.lock``, an ``flock`` the kernel drops when its holder dies).
"""
from __future__ import annotations

import json
import os
import sqlite3
import time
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
    # the held-out distribution (agents.episode_summary); residual mode: the paired test
    # against the base gains on the same episodes. Added after schema 1's first stores: a
    # store without them is upgraded in place (ALTER TABLE ADD COLUMN, see Store)
    ("heldout_median", "REAL"), ("heldout_q25", "REAL"), ("heldout_q75", "REAL"),
    ("lost_share", "REAL"), ("peak_torque", "TEXT"), ("base_heldout_cost", "REAL"),
    ("base_heldout_median", "REAL"), ("base_lost_share", "REAL"), ("wilcoxon_p", "REAL"),
    ("wins", "INTEGER"),
]
POLICY_JSON = {"peak_torque"}


TABLES = ("schema", "runs", "policies", "refs", "paper_evals")
REF_COLUMNS = [("task_hash", "TEXT"), ("heldout_hash", "TEXT"), ("name", "TEXT"),
               ("gains", "TEXT"), ("heldout_cost", "REAL")]
REF_KEY = "task_hash, heldout_hash, name"
BLOCK_COLUMNS = [
    ("key", "TEXT PRIMARY KEY"), ("cas", "TEXT"), ("setting", "TEXT"), ("spec", "TEXT"),
    ("payload", "TEXT"), ("version", "TEXT"), ("created", "TEXT"), ("wall_s", "REAL"),
]


class StoreError(ValueError):
    """The store cannot be used: missing directory, not SQLite, damaged, another program's
    database, another schema version, read-only, a full disk. The message names the file and
    what to do; the file is never changed by the refusal."""


class StoreBusy(StoreError):
    """Another live coordinator is writing the store (its lock file names it)."""


#: ``PRAGMA application_id`` of a quad-att-env store (the header's "QATE"): a store is
#: recognised by it (or, written before it, by its ``schema`` and ``runs`` tables) before
#: anything is written to the file
APPLICATION_ID = 0x51415445
SQLITE_MAGIC = b"SQLite format 3\x00"
LOCK_SUFFIX = ".lock"
HEARTBEAT_S = 15.0      # the lock file's mtime is touched this often by its coordinator
LOCK_GRACE_S = 120.0    # a lock from another host untouched this long is stale


def _ddl(name, cols, key=None) -> str:
    body = ", ".join(f"{c} {t}" for c, t in cols) + (f", PRIMARY KEY ({key})" if key else "")
    return f"CREATE TABLE IF NOT EXISTS {name} ({body})"


def _replace(name, cols) -> str:
    return (f"INSERT OR REPLACE INTO {name} ({', '.join(c for c, _ in cols)}) "
            f"VALUES ({', '.join('?' * len(cols))})")


def _select(name, cols, order) -> str:
    return f"SELECT {', '.join(c for c, _ in cols)} FROM {name} ORDER BY {order}"


def _ro_uri(path: str, immutable: bool = False) -> str:
    """A read-only SQLite URI; ``immutable``: no locks, no ``-wal``/``-shm`` files created
    (for looking at a file that may not be ours; committed WAL content is not seen)."""
    from urllib.parse import quote

    return f"file:{quote(os.path.abspath(path))}?mode=ro" + ("&immutable=1" if immutable
                                                             else "")


def _wal_pending(path: str) -> bool:
    try:
        return os.path.getsize(path + "-wal") > 0
    except OSError:
        return False


def _damaged(path: str, what: str) -> StoreError:
    return StoreError(f"store {path!r} is damaged ({what}); it was not changed. Restore it "
                      f"from a backup, or move it aside and rerun (its cells run again); "
                      f"'quadatt leaderboard --check-store --store {path}' lists what SQLite "
                      f"finds")


def inspect(path: str, check: bool = True) -> str:
    """``"new"`` (no file, or an empty one), ``"ours"`` (a store of this schema version) or
    ``"upgrade"`` (one written before the marker, a table or a policies column existed:
    opening it for writing adds what is missing, in one transaction), read through a
    read-only connection; StoreError for anything else (a directory, a file
    that is not SQLite, a damaged file (``check``: SQLite's ``quick_check``), another
    program's database, another schema version). Nothing is written."""
    if os.path.isdir(path):
        raise StoreError(f"store {path!r} cannot be opened: it is a directory; give a file "
                         f"path")
    if not os.path.exists(path) or os.path.getsize(path) == 0:
        return "new"
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(SQLITE_MAGIC))
    except OSError as exc:
        raise StoreError(f"store {path!r} cannot be read ({exc}); check its "
                         f"permissions") from None
    if head != SQLITE_MAGIC:
        raise StoreError(f"store {path!r} is not an SQLite file (it does not start with "
                         f"{SQLITE_MAGIC!r}); it was not changed: give another --store path")
    try:   # immutable unless a WAL holds commits the main file does not have yet
        con = sqlite3.connect(_ro_uri(path, immutable=not _wal_pending(path)), uri=True)
    except sqlite3.Error as exc:
        raise StoreError(f"store {path!r} cannot be opened as SQLite ({exc}); it was not "
                         f"changed") from None
    try:
        return _inspect_db(path, con, check)
    except sqlite3.DatabaseError as exc:
        raise _damaged(path, f"SQLite: {exc}") from None
    finally:
        con.close()


def _inspect_db(path: str, con: sqlite3.Connection, check: bool) -> str:
    if check:
        qc = [r[0] for r in con.execute("PRAGMA quick_check")]
        if qc != ["ok"]:
            raise _damaged(path, "SQLite quick_check: " + "; ".join(qc[:3]))
    tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    app = con.execute("PRAGMA application_id").fetchone()[0]
    if not tables and app == 0:
        return "new"
    # a store written before the marker: its ``schema (version INTEGER)`` table
    legacy = app == 0 and "schema" in tables and [c[1] for c in con.execute(
        "PRAGMA table_info(schema)")] == ["version"]
    if app != APPLICATION_ID and not legacy:
        raise StoreError(f"{path!r} is an SQLite database of another program (tables "
                         f"{sorted(tables)}, application_id {app}), not a leaderboard store; "
                         f"it was not changed: give another --store path")
    rows = (con.execute("SELECT version FROM schema").fetchall() if "schema" in tables
            else [])
    if rows != [(SCHEMA_VERSION,)]:
        v = [r[0] for r in rows]
        newer = bool(v) and max(v) > SCHEMA_VERSION
        raise StoreError(f"store {path!r} has schema version {v}; this quad-att-env reads and "
                         f"writes only version {SCHEMA_VERSION}"
                         + ("; upgrade quad-att-env to use it" if newer else "")
                         + "; it was not changed (or use another --store)")
    if app != APPLICATION_ID or not set(TABLES) <= tables:
        return "upgrade"
    return "upgrade" if _missing_columns(con, "policies", POLICY_COLUMNS) else "ours"


def _columns(con: sqlite3.Connection, table: str) -> list[str]:
    return [c[1] for c in con.execute(f"PRAGMA table_info({table})")]


def _missing_columns(con: sqlite3.Connection, table: str, cols) -> list[tuple[str, str]]:
    """The columns of ``cols`` that ``table`` (written by an earlier version) lacks."""
    have = set(_columns(con, table))
    return [(c, t) for c, t in cols if c not in have]


def _can_write(path: str) -> bool:
    parent = os.path.dirname(os.path.abspath(path))
    return os.access(path, os.W_OK) and os.access(parent, os.W_OK | os.X_OK)


def _writable(path: str) -> None:
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise StoreError(f"store {path!r}: directory {parent!r} does not exist")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise StoreError(f"store {path!r} is read-only; make it writable to run cells "
                         f"(--report-only reads it as it is); it was not changed")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise StoreError(f"store {path!r}: its directory {parent!r} is read-only (SQLite "
                         f"writes its journal and the lock beside the store); make it "
                         f"writable or copy the store elsewhere (--report-only reads it as "
                         f"it is); it was not changed")


def write_error(path: str, exc: Exception) -> StoreError:
    """A StoreError naming the file and what to do for a failed write or commit."""
    msg = str(exc)
    low = msg.lower()
    if "full" in low or getattr(exc, "errno", None) == 28:
        return StoreError(f"store {path!r}: the disk is full ({msg}); the write was rolled "
                          f"back and what was stored before is intact. Free space on the file "
                          f"system of {os.path.dirname(os.path.abspath(path))!r} (or move the "
                          f"store) and rerun: finished cells are kept")
    if "readonly" in low or "read-only" in low:
        return StoreError(f"store {path!r} became read-only ({msg}); make it and its "
                          f"directory writable and rerun: finished cells are kept")
    if "malformed" in low or "corrupt" in low or "not a database" in low:
        return _damaged(path, f"SQLite: {msg}")
    if "locked" in low or "busy" in low:
        return StoreError(f"store {path!r} stayed locked by another process ({msg}); wait "
                          f"for it and rerun")
    return StoreError(f"store {path!r} cannot be written ({type(exc).__name__}: {msg}); "
                      f"what was stored before is intact")


class Store:
    """Open (or create) the store at ``path``; raises :class:`StoreError` if unusable.

    The file is inspected through a read-only connection first (:func:`inspect`): a file
    that is not a store of this schema version is refused before anything is written.
    ``readonly``: read it only (``--report-only``, a notebook next to a running coordinator;
    WAL: readers never block the writer); a missing store is then an error. ``quick_check``:
    refuse a damaged file at once (SQLite's ``quick_check``; off for ``--check-store``, which
    reports what ``integrity_check`` finds). Writers of runs take the coordinator lock
    (:meth:`claim`)."""

    def __init__(self, path: str, readonly: bool = False, quick_check: bool = True):
        self.path = str(path)
        self.readonly = readonly
        self._lock = None
        self._claims = 0
        parent = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(parent):
            raise StoreError(f"store {self.path!r}: directory {parent!r} does not exist")
        state = inspect(self.path, check=quick_check)
        if readonly:
            if state == "new":
                raise StoreError(f"store {self.path!r} does not exist (or is empty): nothing to "
                                 f"read; run without --report-only first")
            # a writable file: a plain connection (it tidies the WAL up at close); else, as
            # nothing can write it, immutable (no -shm to create beside it)
            try:
                self._db = (sqlite3.connect(self.path, timeout=30, isolation_level=None)
                            if _can_write(self.path) else
                            sqlite3.connect(_ro_uri(self.path, not _wal_pending(self.path)),
                                            uri=True, timeout=30, isolation_level=None))
            except sqlite3.Error as exc:
                raise StoreError(f"store {self.path!r} cannot be opened for reading ({exc})"
                                 ) from None
            return
        _writable(self.path)
        try:
            self._db = sqlite3.connect(self.path, timeout=30, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
        except sqlite3.Error as exc:
            raise write_error(self.path, exc) from None
        if state == "ours":
            return                      # nothing to create: opening writes nothing
        with self.transaction():
            self._db.execute(f"PRAGMA application_id={APPLICATION_ID}")
            self._db.execute("CREATE TABLE IF NOT EXISTS schema (version INTEGER)")
            if not self._db.execute("SELECT 1 FROM schema").fetchall():
                self._db.execute("INSERT INTO schema VALUES (?)", (SCHEMA_VERSION,))
            self._db.execute(_ddl("runs", RUN_COLUMNS))
            self._db.execute(_ddl("policies", POLICY_COLUMNS))
            for c, t in _missing_columns(self._db, "policies", POLICY_COLUMNS):
                self._db.execute(f"ALTER TABLE policies ADD COLUMN {c} {t}")  # NULL in old rows
            self._db.execute(_ddl("refs", REF_COLUMNS, key=REF_KEY))
            self._db.execute(_ddl("paper_evals", BLOCK_COLUMNS))

    # ---- the coordinator lock -----------------------------------------------------------
    @contextmanager
    def claim(self, log=None):
        """Hold the store's coordinator lock (``PATH.lock``, re-entrant): StoreBusy if
        another live process holds it; a lock left by a process that is gone is taken over
        (``log`` is told). Readers never take it."""
        if self.readonly:
            raise StoreError(f"store {self.path!r} was opened read-only: it cannot run cells")
        if self._claims == 0:
            self._lock = _Lock(self.path + LOCK_SUFFIX, self.path)
            self._lock.acquire(log)
        self._claims += 1
        try:
            yield self
        finally:
            self._claims -= 1
            if self._claims == 0:
                self._lock.release()
                self._lock = None

    def _check_claim(self) -> None:
        if self._lock is not None:
            self._lock.check()

    def transaction(self) -> _Txn:
        return _Txn(self)

    def __enter__(self) -> "Store":
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    def close(self) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock, self._claims = None, 0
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
        """Insert (or replace a failed) run row in one transaction; a ``done`` row is never
        replaced (a cell is stored once: StoreError)."""
        vals = [json.dumps(row.get(c)) if c in JSON_COLUMNS else row.get(c)
                for c, _ in RUN_COLUMNS]
        with self.transaction():
            if self._db.execute("SELECT 1 FROM runs WHERE cell_id=? AND status='done'",
                                (row["cell_id"],)).fetchone():
                raise StoreError(f"store {self.path!r} already holds cell {row['cell_id']} "
                                 f"as done: a cell is stored once")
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

    # ---- checks, merges, backups ---------------------------------------------------------
    def integrity(self) -> list[str]:
        """SQLite's ``integrity_check`` (``["ok"]`` for a sound file)."""
        try:
            return [r[0] for r in self._db.execute("PRAGMA integrity_check")]
        except sqlite3.DatabaseError as exc:
            return [f"SQLite: {exc}"]

    def merge_from(self, other: "Store") -> dict:
        """Copy into this store, in ONE transaction, what ``other`` holds and this one does
        not: runs (a ``done`` run also replaces a ``failed`` one), references, policies,
        paper blocks. A run whose cell id both hold as ``done`` but whose results differ
        (every column but :data:`VOLATILE`), or a reference or block of the same key with
        another value, is a conflict: left as it is here and listed. Returns
        ``{"runs": n, "refs": n, "policies": n, "blocks": n, "conflicts": [text]}``."""
        mine = {r["cell_id"]: r for r in self.runs()}
        out = {"runs": 0, "refs": 0, "policies": 0, "blocks": 0, "conflicts": []}
        with self.transaction():
            for r in other.runs():
                have = mine.get(r["cell_id"])
                if have is not None and have["status"] == "done":
                    if r["status"] == "done" and _result(r) != _result(have):
                        out["conflicts"].append(_diff("run", r["cell_id"], have, r))
                    continue
                if have is None or r["status"] == "done":
                    self._put_row("runs", RUN_COLUMNS, r)
                    out["runs"] += 1
            out["refs"] += self._merge_table(other, "refs", REF_COLUMNS, 3, out["conflicts"])
            out["policies"] += self._merge_table(other, "policies", POLICY_COLUMNS, 1, None)
            out["blocks"] += self._merge_table(other, "paper_evals", BLOCK_COLUMNS, 1,
                                               out["conflicts"])
        return out

    def _put_row(self, table, cols, row) -> None:
        vals = [json.dumps(row.get(c)) if table == "runs" and c in JSON_COLUMNS
                else row.get(c) for c, _ in cols]
        self._db.execute(_replace(table, cols), vals)

    def _merge_table(self, other, table, cols, nkey, conflicts) -> int:
        """Rows of ``other``'s ``table`` whose first ``nkey`` columns are new here; a key
        held by both with other values is a conflict (``conflicts`` None: keep ours). Columns
        ``other`` was written without (an earlier version's store) are left NULL."""
        theirs = set(_columns(other._db, table))
        cols = [(c, t) for c, t in cols if c in theirs]
        names = [c for c, _ in cols]
        sql = f"SELECT {', '.join(names)} FROM {table}"
        here = {r[:nkey]: r for r in self._db.execute(sql)}
        n = 0
        for r in other._db.execute(sql):
            if r[:nkey] not in here:
                self._db.execute(_replace(table, cols), r)
                n += 1
            elif conflicts is not None and _core(table, names, r) != _core(table, names,
                                                                            here[r[:nkey]]):
                conflicts.append(f"{table} {r[:nkey]}: differs between the stores")
        return n

    def backup(self, dest: str) -> None:
        """A consistent copy at ``dest`` (SQLite's online backup; a running coordinator is
        not blocked). ``dest`` must not exist."""
        if os.path.exists(dest):
            raise StoreError(f"backup {dest!r} exists; give a new file (nothing was changed)")
        _writable(dest)
        try:
            out = sqlite3.connect(dest)
            try:
                self._db.backup(out)
            finally:
                out.close()
        except sqlite3.Error as exc:
            raise write_error(dest, exc) from None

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
        """Insert (or replace) an ``evaluate-agent`` row in one transaction (``peak_torque``,
        a list, as JSON)."""
        vals = [None if row.get(c) is None else json.dumps(row[c]) if c in POLICY_JSON
                else row.get(c) for c, _ in POLICY_COLUMNS]
        with self.transaction():
            self._db.execute(_replace("policies", POLICY_COLUMNS), vals)

    def policies(self) -> list[dict]:
        """Every policy row (by task, held-out cost). A store opened read-only that was
        written before a column existed gives None for it."""
        have = set(_columns(self._db, "policies"))
        cols = [(c, t) for c, t in POLICY_COLUMNS if c in have]
        out = []
        for r in self._db.execute(_select("policies", cols, "task, heldout_cost")):
            d = dict.fromkeys(c for c, _ in POLICY_COLUMNS)
            d.update((c, json.loads(v) if c in POLICY_JSON and v is not None else v)
                     for (c, _), v in zip(cols, r, strict=True))
            out.append(d)
        return out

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


def _commit(db: sqlite3.Connection) -> None:
    """COMMIT. Test hook: the fault tests replace it (monkeypatch) with one raising
    ``sqlite3.OperationalError("database or disk is full")`` to simulate a full disk."""
    db.execute("COMMIT")


class _Txn:
    """``BEGIN IMMEDIATE`` ... ``COMMIT`` (``ROLLBACK`` on error): one atomic write. An SQLite
    error becomes a :class:`StoreError` naming the file and what to do; a coordinator that
    lost its lock (:meth:`Store.claim`) writes nothing."""

    def __init__(self, store: Store):
        self.store, self.db = store, store._db

    def __enter__(self):
        if self.store.readonly:
            raise StoreError(f"store {self.store.path!r} was opened read-only: nothing can "
                             f"be written")
        self.store._check_claim()
        try:
            self.db.execute("BEGIN IMMEDIATE")
        except sqlite3.Error as exc:
            raise write_error(self.store.path, exc) from None
        return self.db

    def __exit__(self, exc_type, exc, tb):
        try:
            if exc_type is None:
                _commit(self.db)
                return False
        except sqlite3.Error as err:
            exc = err
        if self.db.in_transaction:
            try:
                self.db.execute("ROLLBACK")
            except sqlite3.Error:
                pass
        if isinstance(exc, sqlite3.Error):
            raise write_error(self.store.path, exc) from None
        return False


class _Lock:
    """``PATH.lock``: an exclusive ``flock`` (the kernel drops it when its process dies, so a
    SIGKILLed coordinator never leaves a live lock) holding JSON {pid, host, started}; its
    mtime is a heartbeat touched every HEARTBEAT_S while held (a lock of another host untouched
    for LOCK_GRACE_S is stale; ``flock`` may not span hosts on a network file system)."""

    def __init__(self, path: str, store_path: str):
        self.path, self.store_path = path, store_path
        self.fd, self.me, self._stop = None, None, None

    def acquire(self, log=None) -> None:
        import fcntl
        import platform

        fd = self._open_locked()
        old = self._read(fd)
        host = platform.node()
        if old and old.get("host") != host and time.time() - os.fstat(fd).st_mtime < \
                LOCK_GRACE_S:
            os.close(fd)
            raise StoreBusy(self._busy(old, "its heartbeat is fresh"))
        self.me = {"pid": os.getpid(), "host": host,
                   "started": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(self.me).encode(), 0)
            os.fsync(fd)
        except OSError as exc:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
            raise write_error(self.store_path, exc) from None
        self.fd = fd
        if old and log is not None:
            log(f"took over the lock {self.path!r} of pid {old.get('pid')} on "
                f"{old.get('host')} (started {old.get('started')}): that process is gone")
        self._beat()

    def _open_locked(self) -> int:
        import fcntl

        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise write_error(self.store_path, exc) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                old = self._read(fd)
                os.close(fd)
                raise StoreBusy(self._busy(old, "it holds the lock")) from None
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                return fd
            os.close(fd)  # released and removed meanwhile: lock the new file

    def _busy(self, old, why) -> str:
        old = old or {}
        return (f"store {self.store_path!r} is being written by another coordinator: pid "
                f"{old.get('pid', '?')} on host {old.get('host', '?')}, started "
                f"{old.get('started', '?')} ({why}; lock file {self.path!r}). Wait for it to "
                f"finish, or read the store meanwhile with --report-only")

    @staticmethod
    def _read(fd):
        try:
            return json.loads(os.pread(fd, 4096, 0).decode() or "null")
        except (OSError, ValueError):
            return None

    def _beat(self) -> None:
        import threading

        self._stop = threading.Event()

        def beat(stop=self._stop, path=self.path):
            while not stop.wait(HEARTBEAT_S):
                try:
                    os.utime(path)
                except OSError:
                    pass

        threading.Thread(target=beat, name="store-lock-heartbeat", daemon=True).start()

    def check(self) -> None:
        """StoreError unless the lock file still names this process (fencing)."""
        if self.fd is None:
            return
        try:
            with open(self.path, encoding="utf-8") as fh:
                now = json.load(fh)
        except (OSError, ValueError):
            now = None
        if now != self.me:
            raise StoreError(f"store {self.store_path!r}: this coordinator (pid "
                             f"{os.getpid()}) lost its lock {self.path!r} (now {now}); "
                             f"nothing more is written")

    def release(self) -> None:
        import fcntl

        if self.fd is None:
            return
        self._stop.set()
        try:
            os.unlink(self.path)
        except OSError:
            pass
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)
        self.fd = None


def _result(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in VOLATILE}


def _core(table, names, row) -> tuple:
    """A row without its creation time and wall time (blocks computed twice differ there)."""
    skip = {"created", "wall_s", "version"} if table == "paper_evals" else set()
    return tuple(v for n, v in zip(names, row, strict=True) if n not in skip)


def _diff(what, key, ours, theirs) -> str:
    cols = sorted(k for k in _result(ours) if ours.get(k) != theirs.get(k))
    return f"{what} {key}: both stores hold it as done with other results (columns {cols})"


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
