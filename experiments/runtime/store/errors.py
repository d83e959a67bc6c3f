"""What the store raises: :class:`StoreError` (the store cannot be used or written; the message
names the file and what to do), :class:`StoreBusy` (another coordinator writes it), and
:func:`write_error`, the StoreError of a failed write."""
from __future__ import annotations

import os


class StoreError(ValueError):
    """The store cannot be used: missing directory, not SQLite, damaged, another program's
    database, another schema version, read-only, a full disk. The message names the file and
    what to do; the file is never changed by the refusal."""


class StoreBusy(StoreError):
    """Another live coordinator is writing the store (its lock file names it)."""


def damaged(path: str, what: str) -> StoreError:
    return StoreError(f"store {path!r} is damaged ({what}); it was not changed. Restore it "
                      f"from a backup, or move it aside and rerun (its cells run again); "
                      f"'quadatt leaderboard --check-store --store {path}' lists what SQLite "
                      f"finds")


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
        return damaged(path, f"SQLite: {msg}")
    if "locked" in low or "busy" in low:
        return StoreError(f"store {path!r} stayed locked by another process ({msg}); wait "
                          f"for it and rerun")
    return StoreError(f"store {path!r} cannot be written ({type(exc).__name__}: {msg}); "
                      f"what was stored before is intact")
