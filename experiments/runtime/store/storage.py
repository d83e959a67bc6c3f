"""The SQLite store: the pipeline's one writer, and the only module that speaks SQL.

The tables, their versions and migrations are :mod:`.schema`'s, the rows it returns
:mod:`.rows`' frozen dataclasses. The coordinator writes each run as soon as it ends, in ONE
transaction (WAL journal), so a SIGKILL at any moment leaves either the whole row or nothing,
and a rerun (which skips ``done`` cells) stores each cell exactly once.

Faults (docs/leaderboard.md, "Faults"): a file is inspected read-only (immutable: no journal
files appear beside it) before anything is written (:mod:`.recognize`): another program's
SQLite file, a file that is not SQLite, a damaged file (``quick_check``), a newer schema
version or a read-only place is refused with a :class:`.errors.StoreError` naming the file and
what to do; an older version is upgraded in place by a writable open (one transaction) and
read as it is by a read-only one. An SQLite error in a write (a full disk) rolls the
transaction back and becomes a StoreError. One coordinator writes runs at a time
(:meth:`Store.claim`: :class:`.lock.Lock`).
"""
from __future__ import annotations

import os
import sqlite3
from contextlib import contextmanager
from datetime import datetime, timezone

from . import recognize
from .errors import StoreError, damaged, write_error
from .lock import LOCK_SUFFIX, Lock
from .rows import ROWS, BlockRow, PlanRunRow, PolicyRow, RefRow, RunRow
from .schema import MIGRATIONS, SCHEMA_VERSION, TABLES


def _names(table: str) -> list[str]:
    return [c for c, _ in TABLES[table]]


def _ddl(name, cols, key=()) -> str:
    body = ", ".join(f"{c} {t}" for c, t in cols) + (f", PRIMARY KEY ({', '.join(key)})"
                                                      if key else "")
    return f"CREATE TABLE IF NOT EXISTS {name} ({body})"


def _replace(name, names) -> str:
    return (f"INSERT OR REPLACE INTO {name} ({', '.join(names)}) "
            f"VALUES ({', '.join('?' * len(names))})")


def _columns(con: sqlite3.Connection, table: str) -> list[str]:
    return [c[1] for c in con.execute(f"PRAGMA table_info({table})")]


def _tables(con: sqlite3.Connection) -> set[str]:
    return {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}


# ------------------------------------------------------------------------------------------------
# recognising a file (the decisions: recognize.py; here what SQLite says)
# ------------------------------------------------------------------------------------------------
def inspect(path: str, check: bool = True) -> str:
    """``"new"`` (no file, or an empty one), ``"ours"`` (a store of this schema version) or
    ``"upgrade"`` (an older version, or one written before the marker or a table: opening it
    for writing migrates it, in one transaction), read through a read-only connection;
    StoreError for anything else (a directory, a file that is not SQLite, a damaged file
    (``check``: SQLite's ``quick_check``), another program's database, a newer schema
    version). Nothing is written."""
    return _state(path, check).kind


def _state(path: str, check: bool) -> recognize.State:
    if recognize.precheck(path):
        return recognize.State("new")
    try:   # immutable unless a WAL holds commits the main file does not have yet
        con = sqlite3.connect(recognize.ro_uri(path, immutable=not recognize.wal_pending(path)),
                              uri=True)
    except sqlite3.Error as exc:
        raise StoreError(f"store {path!r} cannot be opened as SQLite ({exc}); it was not "
                         f"changed") from None
    try:
        return recognize.classify(path, _facts(con, check))
    except sqlite3.DatabaseError as exc:
        raise damaged(path, f"SQLite: {exc}") from None
    finally:
        con.close()


def _facts(con: sqlite3.Connection, check: bool) -> recognize.Facts:
    qc = tuple(r[0] for r in con.execute("PRAGMA quick_check")) if check else None
    if qc is not None and list(qc) != ["ok"]:
        return recognize.Facts(frozenset(), 0, (), (), qc)
    tables = frozenset(r[0] for r in con.execute(
        "SELECT name FROM sqlite_master WHERE type='table'"))
    app = con.execute("PRAGMA application_id").fetchone()[0]
    cols = tuple(_columns(con, "schema")) if "schema" in tables else ()
    versions = (tuple(r[0] for r in con.execute("SELECT version FROM schema"))
                if "version" in cols else ())
    return recognize.Facts(tables, app, cols, versions, qc)


class _Operations:
    """:class:`.schema.Operations` on the connection of the upgrade's transaction."""

    def __init__(self, db: sqlite3.Connection):
        self.db = db

    def set_application_id(self, app_id: int) -> None:
        self.db.execute(f"PRAGMA application_id={int(app_id)}")

    def create_table(self, name: str, columns, key=()) -> None:
        self.db.execute(_ddl(name, columns, key))

    def add_columns(self, table: str, columns) -> None:
        have = set(_columns(self.db, table))
        for c, t in columns:
            if c not in have:
                self.db.execute(f"ALTER TABLE {table} ADD COLUMN {c} {t}")  # NULL in old rows


def _reader(path: str) -> sqlite3.Connection:
    # a writable file: a plain connection (it tidies the WAL up at close); else, as nothing
    # can write it, immutable (no -shm to create beside it)
    try:
        if recognize.can_write(path):
            return sqlite3.connect(path, timeout=30, isolation_level=None)
        return sqlite3.connect(recognize.ro_uri(path, not recognize.wal_pending(path)), uri=True,
                               timeout=30, isolation_level=None)
    except sqlite3.Error as exc:
        raise StoreError(f"store {path!r} cannot be opened for reading ({exc})") from None


def _writer(path: str) -> sqlite3.Connection:
    recognize.check_writable(path)
    try:
        db = sqlite3.connect(path, timeout=30, isolation_level=None)
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=FULL")
    except sqlite3.Error as exc:
        raise write_error(path, exc) from None
    return db


# ------------------------------------------------------------------------------------------------
# the store
# ------------------------------------------------------------------------------------------------
class Store:
    """Open (or create) the store at ``path``; raises :class:`.errors.StoreError` if unusable.

    The file is inspected through a read-only connection first (:func:`inspect`): a file
    that is not a store this code can use is refused before anything is written.
    ``readonly``: read it only (``--report-only``, a notebook next to a running coordinator;
    WAL: readers never block the writer; an older schema version is read as it is, the
    columns it lacks as None); a missing store is then an error. Otherwise a new or older
    store is migrated to :data:`.schema.SCHEMA_VERSION` in one transaction (a store of this
    version: opening writes nothing). ``quick_check``: refuse a damaged file at once (SQLite's
    ``quick_check``; off for ``--check-store``, which reports what ``integrity_check`` finds).
    Writers of runs take the coordinator lock (:meth:`claim`)."""

    def __init__(self, path: str, readonly: bool = False, quick_check: bool = True):
        self.path = str(path)
        self.readonly = readonly
        self._lock = None
        self._claims = 0
        parent = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(parent):
            raise StoreError(f"store {self.path!r}: directory {parent!r} does not exist")
        state = _state(self.path, quick_check)
        if readonly:
            if state.kind == "new":
                raise StoreError(f"store {self.path!r} does not exist (or is empty): nothing to "
                                 f"read; run without --report-only first")
            self._db = _reader(self.path)
            return
        self._db = _writer(self.path)
        if state.kind != "ours":
            try:
                self._migrate(state.version)
            except BaseException:
                self._db.close()
                raise

    def _migrate(self, version: int) -> None:
        """Run the migrations after ``version`` and record :data:`.schema.SCHEMA_VERSION`, in
        one transaction."""
        with self.transaction():
            op = _Operations(self._db)
            for v in range(version + 1, SCHEMA_VERSION + 1):
                MIGRATIONS[v](op)
            self._db.execute("DELETE FROM schema")
            self._db.execute("INSERT INTO schema VALUES (?)", (SCHEMA_VERSION,))

    def schema_version(self) -> int:
        """The version the file says it has (an older one when opened read-only)."""
        return int(self._db.execute("SELECT version FROM schema").fetchone()[0])

    # ---- the coordinator lock -----------------------------------------------------------
    @contextmanager
    def claim(self, log=None):
        """Hold the store's coordinator lock (``PATH.lock``, re-entrant): StoreBusy if
        another live process holds it; a lock left by a process that is gone is taken over
        (``log`` is told). Readers never take it."""
        if self.readonly:
            raise StoreError(f"store {self.path!r} was opened read-only: it cannot run cells")
        if self._claims == 0:
            self._lock = Lock(self.path + LOCK_SUFFIX, self.path)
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

    # ---- reading and writing typed rows -------------------------------------------------
    def _rows(self, table: str, order: str) -> list:
        """Every row of ``table`` as its :data:`.rows.ROWS` type; columns the file lacks (an
        older version opened read-only) are None."""
        have = set(_columns(self._db, table))
        names = [c for c in _names(table) if c in have]
        sql = f"SELECT {', '.join(names)} FROM {table} ORDER BY {order}"
        return [ROWS[table].from_record(names, r) for r in self._db.execute(sql)]

    def _put(self, table: str, row) -> None:
        names = _names(table)
        self._db.execute(_replace(table, names), row.record(names))

    # ---- runs ----------------------------------------------------------------------------
    def done_ids(self) -> set[str]:
        return {r[0] for r in self._db.execute("SELECT cell_id FROM runs WHERE status='done'")}

    def failed_ids(self) -> set[str]:
        return {r[0] for r in self._db.execute("SELECT cell_id FROM runs WHERE status='failed'")}

    def put_result(self, cell, result: dict, prov: dict) -> None:
        """Store a finished cell (a worker's result dict, e.g. the leaderboard's ``run_cell``'s,
        and the coordinator's :func:`experiments.runtime.provenance.provenance`) in one
        transaction."""
        self.put_run(run_row(cell, result, prov))

    def put_run(self, row: RunRow | dict) -> None:
        """Insert (or replace a failed) run row in one transaction (a dict: by column name,
        other keys ignored); a ``done`` row is never replaced (a cell is stored once:
        StoreError)."""
        if isinstance(row, dict):
            row = RunRow.from_dict(row)
        with self.transaction():
            if self._db.execute("SELECT 1 FROM runs WHERE cell_id=? AND status='done'",
                                (row.cell_id,)).fetchone():
                raise StoreError(f"store {self.path!r} already holds cell {row.cell_id} "
                                 f"as done: a cell is stored once")
            self._put("runs", row)

    def runs(self, cell_ids=None) -> list[RunRow]:
        """The runs (of ``cell_ids``; None: all) by task, optimizer, run."""
        rows = self._rows("runs", "task, optimizer, run")
        return rows if cell_ids is None else [r for r in rows if r.cell_id in cell_ids]

    # ---- references ----------------------------------------------------------------------
    def put_ref(self, task_hash, heldout_hash, name, gains, cost) -> None:
        with self.transaction():
            self._put("refs", RefRow(task_hash, heldout_hash, name, list(gains), cost))

    def ref(self, task_hash, heldout_hash, name="paper"):
        """The held-out cost stored for (task, bank, name), or None."""
        r = self._db.execute("SELECT heldout_cost FROM refs WHERE task_hash=? AND "
                             "heldout_hash=? AND name=?",
                             (task_hash, heldout_hash, name)).fetchone()
        return None if r is None else r[0]

    def refs(self) -> list[RefRow]:
        return self._rows("refs", "task_hash, heldout_hash, name")

    # ---- policies ------------------------------------------------------------------------
    def put_policy(self, row: PolicyRow | dict) -> None:
        """Insert (or replace) an ``evaluate-agent`` row in one transaction (a dict: by column
        name)."""
        if isinstance(row, dict):
            row = PolicyRow.from_dict(row)
        with self.transaction():
            self._put("policies", row)

    def policies(self) -> list[PolicyRow]:
        """Every policy row (by task, held-out cost). A store opened read-only that was
        written before a column existed gives None for it."""
        return self._rows("policies", "task, heldout_cost")

    # ---- plans' runs --------------------------------------------------------------------
    def put_plan_run(self, row: PlanRunRow) -> None:
        """Record one coordinator run of a plan (one transaction)."""
        with self.transaction():
            self._put("plan_runs", row)

    def plan_runs(self, plan_key: str | None = None) -> list[PlanRunRow]:
        """The recorded runs (of the plan ``plan_key``; None: all), oldest first; empty for a
        store written before version 3 (opened read-only)."""
        if "plan_runs" not in _tables(self._db):
            return []
        rows = self._rows("plan_runs", "started")
        return rows if plan_key is None else [r for r in rows if r.plan_key == plan_key]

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
        (every column but :data:`.schema.VOLATILE`), or a reference or block of the same key
        with another value, is a conflict: left as it is here and listed. Returns
        ``{"runs": n, "refs": n, "policies": n, "blocks": n, "conflicts": [text]}``."""
        mine = {r.cell_id: r for r in self.runs()}
        out = {"runs": 0, "refs": 0, "policies": 0, "blocks": 0, "conflicts": []}
        with self.transaction():
            for r in other.runs():
                have = mine.get(r.cell_id)
                if have is not None and have.status == "done":
                    if r.status == "done" and r.result() != have.result():
                        out["conflicts"].append(_diff("run", r.cell_id, have, r))
                    continue
                if have is None or r.status == "done":
                    self._put("runs", r)
                    out["runs"] += 1
            out["refs"] += self._merge("refs", other.refs(), self.refs(), lambda r: r.key,
                                       lambda r: r.record(_names("refs")), out["conflicts"])
            out["policies"] += self._merge("policies", other.policies(), self.policies(),
                                           lambda r: r.policy_id, None, None)
            out["blocks"] += self._merge("paper_evals", other.blocks(), self.blocks(),
                                         lambda r: r.key, BlockRow.core, out["conflicts"])
        return out

    def _merge(self, table, theirs, ours, key, core, conflicts) -> int:
        """Rows of ``theirs`` whose ``key`` is new here; a key held by both with another
        ``core`` is a conflict (``conflicts`` None: keep ours). Columns ``other`` was written
        without (an earlier version's store) are stored NULL."""
        here = {key(r): r for r in ours}
        n = 0
        for r in theirs:
            k = key(r)
            if k not in here:
                self._put(table, r)
                n += 1
            elif conflicts is not None and core(r) != core(here[k]):
                conflicts.append(f"{table} {k}: differs between the stores")
        return n

    def backup(self, dest: str) -> None:
        """A consistent copy at ``dest`` (SQLite's online backup; a running coordinator is
        not blocked). ``dest`` must not exist."""
        if os.path.exists(dest):
            raise StoreError(f"backup {dest!r} exists; give a new file (nothing was changed)")
        recognize.check_writable(dest)
        try:
            out = sqlite3.connect(dest)
            try:
                self._db.backup(out)
            finally:
                out.close()
        except sqlite3.Error as exc:
            raise write_error(dest, exc) from None

    # ============================================================================================
    # the paper's tables: blocks of episodes of ``quadatt paper`` (Cases 2 and 3)
    # ============================================================================================
    def put_block(self, key: str, case: str, setting: str, spec: dict, payload: dict,
                  wall_s: float) -> None:
        """Store one block (``setting``: the setting's key) in one transaction."""
        import quad_att_env

        created = datetime.now(timezone.utc).isoformat(timespec="seconds")
        with self.transaction():
            self._put("paper_evals", BlockRow(key, case, setting, spec, payload,
                                              quad_att_env.__version__, created, wall_s))

    def block_keys(self) -> set[str]:
        """The keys of the stored blocks (their payloads not read)."""
        return {r[0] for r in self._db.execute("SELECT key FROM paper_evals")}

    def get_block(self, key: str):
        """The payload stored under ``key``, or None."""
        import json

        r = self._db.execute("SELECT payload FROM paper_evals WHERE key=?", (key,)).fetchone()
        return None if r is None else json.loads(r[0])

    def blocks(self) -> list[BlockRow]:
        """Every stored block, by key."""
        return self._rows("paper_evals", "key")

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


# ------------------------------------------------------------------------------------------------
# transactions
# ------------------------------------------------------------------------------------------------
def _commit(db: sqlite3.Connection) -> None:
    """COMMIT. Test hook: the fault tests replace it (monkeypatch on this module) with one
    raising ``sqlite3.OperationalError("database or disk is full")`` to simulate a full
    disk."""
    db.execute("COMMIT")


class _Txn:
    """``BEGIN IMMEDIATE`` ... ``COMMIT`` (``ROLLBACK`` on error): one atomic write. An SQLite
    error becomes a :class:`.errors.StoreError` naming the file and what to do; a coordinator
    that lost its lock (:meth:`Store.claim`) writes nothing."""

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


# ------------------------------------------------------------------------------------------------
def _diff(what, key, ours: RunRow, theirs: RunRow) -> str:
    a, b = ours.result(), theirs.result()
    cols = sorted(k for k in a if a[k] != b[k])
    return f"{what} {key}: both stores hold it as done with other results (columns {cols})"


def run_row(cell, result: dict, prov: dict) -> RunRow:
    """The store row of a finished cell: identity + provenance + result."""
    return RunRow.from_dict({
        **prov, **result,
        "cell_id": cell.id, "task": cell.task.name, "task_hash": cell.task.hash,
        "task_spec": cell.task.to_json(), "optimizer": cell.optimizer,
        "params": cell.params, "run": cell.run, "budget": cell.budget,
        "plan_seed": cell.plan_seed, "optimizer_seed": cell.optimizer_seed,
        "train_seeds": list(cell.train.gusts),
        "train_inertia": None if cell.train.inertia is None
        else [list(v) for v in cell.train.inertia],
        "heldout_hash": cell.heldout.hash, "version": cell.version})
