"""Recognising a file before anything is written to it.

A store carries the header's application id :data:`.schema.APPLICATION_ID` and one ``schema``
row with its version. :func:`precheck` looks at the file itself (a directory, unreadable, not
SQLite); :func:`classify` decides from what a read-only, immutable look inside found
(:class:`Facts`, read by :mod:`.storage`, the one module with SQL): another program's database,
a damaged file, a version newer than this code (refused: :class:`.errors.StoreError` naming the
file, the versions and what to do), an older version or an incomplete one (``"upgrade"``), or a
store of this version (``"ours"``). :func:`check_writable` refuses a read-only place before a
writable open.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

from .errors import StoreError, damaged
from .schema import APPLICATION_ID, SCHEMA_VERSION, TABLES

SQLITE_MAGIC = b"SQLite format 3\x00"


@dataclass(frozen=True)
class Facts:
    """What a read-only look inside an SQLite file found."""

    tables: frozenset[str]
    application_id: int
    schema_columns: tuple[str, ...]      # the ``schema`` table's columns (empty: no table)
    versions: tuple[int, ...]            # its rows
    quick_check: tuple[str, ...] | None  # SQLite's quick_check (None: not run)


@dataclass(frozen=True)
class State:
    """``kind``: ``"new"`` (nothing there), ``"ours"`` (a complete store of this version) or
    ``"upgrade"`` (a writable open runs the migrations after ``version``; 0: all of them)."""

    kind: str
    version: int = 0


def precheck(path: str) -> bool:
    """True if there is nothing at ``path`` (no file, or an empty one); StoreError for a
    directory, an unreadable file or one that is not SQLite; False: look inside."""
    if os.path.isdir(path):
        raise StoreError(f"store {path!r} cannot be opened: it is a directory; give a file "
                         f"path")
    if not os.path.exists(path) or os.path.getsize(path) == 0:
        return True
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(SQLITE_MAGIC))
    except OSError as exc:
        raise StoreError(f"store {path!r} cannot be read ({exc}); check its "
                         f"permissions") from None
    if head != SQLITE_MAGIC:
        raise StoreError(f"store {path!r} is not an SQLite file (it does not start with "
                         f"{SQLITE_MAGIC!r}); it was not changed: give another --store path")
    return False


def classify(path: str, f: Facts) -> State:
    """The :class:`State` of the SQLite file at ``path`` from ``f``; StoreError for a damaged
    file, another program's database or a schema version this code cannot use."""
    if f.quick_check is not None and list(f.quick_check) != ["ok"]:
        raise damaged(path, "SQLite quick_check: " + "; ".join(f.quick_check[:3]))
    if not f.tables and f.application_id == 0:
        return State("new")
    # a store written before the marker: its ``schema (version INTEGER)`` table
    legacy = f.application_id == 0 and "schema" in f.tables and f.schema_columns == ("version",)
    if f.application_id != APPLICATION_ID and not legacy:
        raise StoreError(f"{path!r} is an SQLite database of another program (tables "
                         f"{sorted(f.tables)}, application_id {f.application_id}), not a "
                         f"leaderboard store; it was not changed: give another --store path")
    v = list(f.versions)
    if len(v) == 1 and v[0] > SCHEMA_VERSION:
        raise StoreError(f"store {path!r} has schema version {v}; this quad-att-env reads and "
                         f"writes only version {SCHEMA_VERSION}; upgrade quad-att-env to use "
                         f"it (older versions are upgraded in place, newer ones cannot be); "
                         f"it was not changed (or use another --store)")
    if len(v) != 1 or not 1 <= v[0] <= SCHEMA_VERSION:
        raise StoreError(f"store {path!r} has schema version {v}; this quad-att-env reads "
                         f"versions 1 to {SCHEMA_VERSION} (one row); it was not changed: "
                         f"give another --store path")
    if f.application_id != APPLICATION_ID or not set(TABLES) <= f.tables:
        return State("upgrade", 0)   # version 1 before the marker or a table: complete it
    return State("ours", v[0]) if v[0] == SCHEMA_VERSION else State("upgrade", v[0])


def ro_uri(path: str, immutable: bool = False) -> str:
    """A read-only SQLite URI; ``immutable``: no locks, no ``-wal``/``-shm`` files created
    (for looking at a file that may not be ours; committed WAL content is not seen)."""
    from urllib.parse import quote

    return f"file:{quote(os.path.abspath(path))}?mode=ro" + ("&immutable=1" if immutable
                                                             else "")


def wal_pending(path: str) -> bool:
    """True if a ``-wal`` file beside ``path`` holds commits the main file may lack."""
    try:
        return os.path.getsize(path + "-wal") > 0
    except OSError:
        return False


def can_write(path: str) -> bool:
    parent = os.path.dirname(os.path.abspath(path))
    return os.access(path, os.W_OK) and os.access(parent, os.W_OK | os.X_OK)


def check_writable(path: str) -> None:
    """StoreError unless ``path`` and its directory can be written (SQLite writes its journal
    and the lock beside the store)."""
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
