"""Inverted control: a foreign optimization loop that calls *us* run behind ask/tell.

Libraries that run their own loop (SB3's ``model.learn``, a scipy-style ``minimize(fun, ...)``,
an IOH algorithm ``alg(problem)``) are run by :class:`InvertedLoop` in a worker thread. Their
objective is ``step(request)``: it hands ``request`` (the points to evaluate) to the caller's
``ask`` through a queue and blocks until the caller's ``tell`` supplies the ``reply``. After a
reply the caller waits until the worker has produced its next request, so the worker only ever
runs while the caller is blocked inside :meth:`InvertedLoop.request` / :meth:`reply` (runs are
deterministic, and a :class:`~optimizers._sandbox.RNGSandbox` given as ``sandbox`` is active for
exactly those stretches).

Stopping: :meth:`close` (and interpreter shutdown, for live loops) sends a private stop message;
the worker's ``step`` raises :class:`StopWorker` (a ``BaseException``, so ``except Exception``
in the foreign loop does not swallow it), the loop unwinds and the thread is joined. A target
that returns (or raises) on its own ends the loop too: :meth:`request` then returns ``None``
and :attr:`error` holds what it raised (None if it returned; :attr:`result` is its value).
"""

from __future__ import annotations

import contextlib
import queue
import threading
import weakref
from typing import Any, Callable

__all__ = ["InvertedLoop", "StopWorker"]


class StopWorker(BaseException):
    """Raised inside the worker's ``step`` to end the foreign loop (private to the adapters)."""


_STOP = object()   # caller -> worker: stop
_DONE = object()   # worker -> caller: the target has returned or raised

_LIVE: "weakref.WeakSet[InvertedLoop]" = weakref.WeakSet()


def _stop_all_live():
    for loop in list(_LIVE):
        loop.close()


if hasattr(threading, "_register_atexit"):   # runs before non-daemon threads are joined
    threading._register_atexit(_stop_all_live)


class InvertedLoop:
    """Run ``target(step)`` in a worker thread, one request/reply at a time.

    ``target`` receives ``step(request) -> reply`` as its objective; ``name`` names the thread;
    ``sandbox`` (a context manager, e.g. an :class:`~optimizers._sandbox.RNGSandbox`) is
    entered around every stretch of worker execution.
    """

    def __init__(self, target: Callable[[Callable[[Any], Any]], Any], name: str,
                 sandbox=None):
        self._target = target
        self.name = name
        self._sandbox = sandbox if sandbox is not None else contextlib.nullcontext()
        self._ask_q: queue.Queue = queue.Queue()
        self._tell_q: queue.Queue = queue.Queue()
        self._thread: threading.Thread | None = None
        self._next: Any = None
        self._stopping = False
        self.finished = False
        self.error: BaseException | None = None

    # ---------------------------------------------------------------- worker side
    def _step(self, request):
        if self._stopping:
            raise StopWorker
        self._ask_q.put(request)
        msg = self._tell_q.get()
        if msg is _STOP:
            raise StopWorker
        return msg

    def _run(self):
        try:
            self._target(self._step)
        except StopWorker:
            pass
        except BaseException as e:  # noqa: BLE001 - reported to the caller through .error
            self.error = e
        finally:
            self._ask_q.put(_DONE)

    # ---------------------------------------------------------------- caller side
    def _wait(self):
        msg = self._ask_q.get()
        if msg is _DONE:
            self._thread.join()
            self._thread = None
            self.finished = True
            _LIVE.discard(self)
            return None
        return msg

    def request(self):
        """The worker's next request (starting the worker on the first call); ``None`` once
        the target has returned or raised."""
        if self._next is None and not self.finished:
            with self._sandbox:
                if self._thread is None:
                    self._thread = threading.Thread(target=self._run, name=self.name)
                    _LIVE.add(self)
                    self._thread.start()
                self._next = self._wait()
        req, self._next = self._next, None
        return req

    def reply(self, value) -> None:
        """Answer the last request and let the worker run to its next one."""
        if self._thread is None:
            raise RuntimeError(f"{self.name}: reply() without a live worker")
        with self._sandbox:
            self._tell_q.put(value)
            self._next = self._wait()

    def close(self) -> None:
        """Stop the worker (StopWorker inside its step) and join it; idempotent."""
        t = self._thread
        if t is None:
            return
        with self._sandbox:
            self._stopping = True
            self._tell_q.put(_STOP)
            while self._ask_q.get() is not _DONE:   # a loop that caught StopWorker asks again
                self._tell_q.put(_STOP)
            t.join()
        self._thread = None
        self._next = None
        self.finished = True
        _LIVE.discard(self)
