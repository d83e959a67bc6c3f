"""The kernel warmed up before any worker starts: loaded from numba's cache or, with no valid
cache, compiled once (helper processes compile its big callees in parallel), with a heartbeat
saying how far it is. Workers then load it from the cache and never compile the same code.
"""
from __future__ import annotations

import threading
import time

from .progress import Progress


class KernelLoad:
    """The kernel loaded (or, with no valid numba cache, compiled) before any worker starts,
    so that workers load it from the cache and never compile the same code.

    A compile runs on three processes: this one compiles :func:`kernel.advance_range` in a
    thread while :data:`kernel.COMPILE_HELPERS` compile its two big callees in helper
    processes (it loads them from the cache when it comes to them). The core's unit-cube map
    (:mod:`quad_att_env.boxmap`) is compiled here too (both signatures the workers call it
    with).
    Meanwhile the :class:`~.progress.Progress` heartbeat says how far it is; the compile's
    wall time is kept beside numba's cache files, so the next compile on this machine (a new
    version, a new numba) announces how long it takes."""

    RECORD = "quadatt-compile.json"

    def __init__(self, progress):
        self.say, self.beat, self.stage, self.helpers = progress.say, progress, "inlining", []
        self.error = None
        self.done = threading.Event()

    def start(self) -> "KernelLoad":
        from quad_att_env import kernel
        self.t0 = time.perf_counter()
        self.compiling = kernel.batch_path_cached() is not True
        if self.compiling:
            last = self._last()
            self.say("compiling the kernel: once per install (numba caches it for every later "
                     "run and worker); " + (f"about {last:.0f} s (the last compile here)"
                                            if last else "the first compile on this machine")
                     + f"; a line every {Progress.EVERY_S:.0f} s until it is done")
            import multiprocessing as mp

            ctx = mp.get_context("spawn")
            self.helpers = [ctx.Process(target=f, daemon=True) for f in kernel.COMPILE_HELPERS]
            for p in self.helpers:
                p.start()
            self.beat.stage = self._progress
        threading.Thread(target=self._compile, daemon=True).start()
        return self

    def _compile(self) -> None:
        from quad_att_env import kernel
        try:
            kernel.compile_batch_path(self._join_helpers if self.helpers else None)
            self.stage = "the unit-cube map"
            _compile_box()
        except BaseException as exc:  # re-raised by wait()
            self.error = exc
        finally:
            self.done.set()

    def _join_helpers(self) -> None:
        self.stage = "waiting for the helper processes"
        for p in self.helpers:
            p.join()
        self.stage = "typing and linking"

    def _progress(self) -> str:
        if self.done.is_set():
            return "setting up"
        left = sum(p.is_alive() for p in self.helpers)
        return (f"compiling the kernel ({self.stage}; {len(self.helpers) - left} of "
                f"{len(self.helpers)} helper processes done)")

    def wait(self) -> None:
        self.done.wait()
        if self.error is not None:
            self.abandon()                       # no helper compiles on after a failure
            raise self.error
        if self.compiling:
            wall = time.perf_counter() - self.t0
            self._record(wall)
            self.say(f"kernel compiled in {wall:.1f} s; later runs load it from the numba "
                     f"cache")

    def abandon(self) -> None:
        for p in self.helpers:
            if p.is_alive():
                p.terminate()

    def _path(self):
        import os

        from quad_att_env import kernel
        d = kernel.cache_dir()
        return None if d is None else os.path.join(d, self.RECORD)

    def _last(self) -> float | None:
        import json

        try:
            with open(self._path()) as fh:
                return float(json.load(fh)["seconds"])
        except (OSError, TypeError, ValueError, KeyError):
            return None

    def _record(self, seconds: float) -> None:
        import json

        from quad_att_env import __version__

        try:
            with open(self._path(), "w") as fh:
                json.dump({"seconds": round(seconds, 1), "version": __version__,
                           "helpers": len(self.helpers)}, fh)
        except (OSError, TypeError):
            pass  # no record: the next compile says it is the first


def _compile_box() -> None:
    """The core's unit-cube map (:mod:`quad_att_env.boxmap`, through which every worker maps
    asked points to gains), for the writable and the read-only points the workers pass it (an
    optimizer's asked array may be read-only)."""
    import numpy as np

    from quad_att_env.boxmap import units_to_values

    lo, hi, log = np.ones(2), np.full(2, 2.0), np.zeros(2, dtype=bool)
    u = np.full((1, 2), 0.5)
    units_to_values(u, lo, hi, log)
    u.setflags(write=False)
    units_to_values(u, lo, hi, log)
