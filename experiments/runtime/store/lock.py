"""The coordinator lock: one coordinator writes runs to a store at a time.

``PATH.lock`` holds an exclusive ``flock`` (the kernel drops it when its process dies, so a
SIGKILLed coordinator never leaves a live lock) and JSON {pid, host, started}; its mtime is a
heartbeat touched every :data:`HEARTBEAT_S` while held (a lock of another host untouched for
:data:`LOCK_GRACE_S` is stale; ``flock`` may not span hosts on a network file system). A lock
left by a process that is gone is taken over; a live one is :class:`.errors.StoreBusy`.
"""
from __future__ import annotations

import json
import os
import time
from datetime import datetime, timezone

from .errors import StoreBusy, StoreError, write_error

LOCK_SUFFIX = ".lock"
HEARTBEAT_S = 15.0      # the lock file's mtime is touched this often by its coordinator
LOCK_GRACE_S = 120.0    # a lock from another host untouched this long is stale


class Lock:
    """The lock file ``path`` of the store at ``store_path`` (taken by :meth:`acquire`)."""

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
