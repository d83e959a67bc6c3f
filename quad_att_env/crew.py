"""The kernel's helper threads: per process, persistent threads that each wait on a plain lock.

:func:`on_threads` runs a job on the calling thread and on a :class:`Crew` of ``nthreads - 1``
helpers: :func:`advance` runs the kernel's chunks (:func:`quad_att_env.kernel.advance_range`)
that way, and the vector env its step (``env.compiled.step_chunks``: one compiled job per
thread, which share out chunks of envs with ``env.compiled.ticket``). A vector env step is one
such call per control period, so the handoff is paid at every step: waking a helper and waiting
for it cost two releases and two acquires of ``threading.Lock`` here, where a
``ThreadPoolExecutor`` job also builds a future, a work item and a condition under the GIL.
Measured 2026-12-24 on the 2-core VM (1024 envs, the step's time beyond its longer chunk, median
over 1000 steps, median of 5 interleaved repetitions; the env's per-chunk work then ran as
Python hooks): 52 us here against 84 us with the executor. Polling a flag off the GIL instead of
sleeping on the helper's lock saved 7 us more there, within the repetitions' spread, and was
left out.

One call runs on a crew at a time (:meth:`Crew.claim`); a call that finds it busy (another
Python thread's) runs all its chunks on its own thread, which gives the same numbers (the
kernel's results never depend on the schedule).
"""
from __future__ import annotations

import os
import threading
from typing import Callable

import numpy as np

from . import kernel


class Crew:
    """``n`` daemon threads that each run the job of :meth:`run` once per call."""

    def __init__(self, n: int):
        self._go = [threading.Lock() for _ in range(n)]
        self._done = [threading.Lock() for _ in range(n)]
        for lock in self._go + self._done:
            lock.acquire()
        self._job: Callable[[], object] | None = None
        self._errors: list[BaseException] = []
        self._busy = threading.Lock()
        self.broken = False
        for i in range(n):
            threading.Thread(target=self._loop, args=(i,), name=f"quad-kernel-{i}",
                             daemon=True).start()

    def _loop(self, i: int) -> None:
        go, done = self._go[i], self._done[i]
        while True:
            go.acquire()
            try:
                self._job()
            except BaseException as e:  # handed to the caller by run()
                self._errors.append(e)
            finally:
                done.release()

    def claim(self) -> bool:
        """Whether this call may use the crew (then :meth:`release` it after :meth:`run`)."""
        return not self.broken and self._busy.acquire(blocking=False)

    def release(self) -> None:
        self._busy.release()

    def run(self, job: Callable[[], object]) -> None:
        """``job()`` on every helper and on the calling thread; returns when all have
        finished, raising the calling thread's exception, else the first helper's."""
        self._job = job
        for go in self._go:
            go.release()
        try:
            job()
        finally:
            try:
                for done in self._done:
                    done.acquire()
            except BaseException:  # interrupted while a helper runs: never reuse this crew
                self.broken = True
                raise
            self._job = None
            errors, self._errors = self._errors, []
        if errors:
            raise errors[0]


_CREWS: dict = {}
_CREWS_LOCK = threading.Lock()


def crew(n: int) -> Crew:
    """This process's crew of ``n`` helpers (a forked child makes its own; a broken one is
    replaced)."""
    key = (os.getpid(), n)
    with _CREWS_LOCK:
        c = _CREWS.get(key)
        if c is None or c.broken:
            c = _CREWS[key] = Crew(n)
    return c


def on_threads(job: Callable[[], object], nthreads: int) -> None:
    """``job()`` on the calling thread and on ``nthreads - 1`` helpers of this process's
    :class:`Crew` (on the calling thread alone while another call holds the crew)."""
    c = crew(nthreads - 1) if nthreads > 1 else None
    if c is None or not c.claim():
        job()
        return
    try:
        c.run(job)
    finally:
        c.release()


def cuts(nb: int, nchunks: int) -> np.ndarray:
    """The bounds of nchunks chunks of nb episodes as even as they divide: chunk ch is episodes
    ``cuts[ch]`` .. ``cuts[ch + 1] - 1``."""
    return np.array([(ch * nb) // nchunks for ch in range(nchunks + 1)], dtype=np.int64)


def advance(bt: kernel.Batch, nsteps: int, nchunks: int, nthreads: int) -> None:
    """Advance the episodes of the batch ``bt`` by nsteps steps each, in ``nchunks`` chunks
    over ``nthreads`` threads.

    Each chunk is one :func:`kernel.advance_range` call (compiled ``nogil``). The calling
    thread and ``nthreads - 1`` helper threads (:func:`on_threads`) take the chunks one at a
    time from a shared counter, so a thread whose core is busy with another process takes
    fewer of them; results never depend on the schedule. (Python threads rather than
    ``numba.prange``: a parallel numba entry point would compile the whole kernel once more.)
    """
    arrays = tuple(bt)
    bounds = cuts(bt.x.shape[0], nchunks).tolist()
    chunks = iter(range(nchunks))  # next() on it is atomic under the GIL

    def work():
        for ch in chunks:
            kernel.advance_range(arrays, nsteps, bounds[ch], bounds[ch + 1], kernel._NO_REC)

    on_threads(work, min(nthreads, nchunks))
