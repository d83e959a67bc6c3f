"""Where jobs run: serially in this process, on a supervised pool of spawned processes, or on a
Dask cluster; with attempts, time limits and memory limits. It knows jobs, not cells.

A job is any picklable value and its function a module-level ``fn(job) -> result``;
:meth:`Executor.map_unordered` yields ``(job, result)`` as jobs finish, in any order. Workers
return results and never write: the coordinator (:mod:`.coordinator`) stores them.

Faults (docs/leaderboard.md, "Faults"): the pool is a small supervisor of spawned worker
processes, one job each, so it knows which job a dead or killed worker was running
(``concurrent.futures``' pool breaks as a whole, without saying which job or signal): a
worker that dies is replaced and its job rerun, a job is given up after ``attempts`` deaths,
one past its time limit has its worker killed, and each worker may run under an address-space
limit. On Dask the scheduler retries (``allowed_failures``) and the executor times jobs from
what the scheduler reports executing. A job given up on becomes a :class:`Fault`, handed to
the caller's ``on_fault``.
"""
from __future__ import annotations

import time
import traceback
from collections import deque
from dataclasses import dataclass

from .cluster import connect_dask


def single_thread() -> None:
    """Worker initializer: one numba thread per process, so N workers use N cores."""
    import numba

    numba.set_num_threads(1)


#: a job whose worker dies this many times is given up (Dask: the scheduler's allowed_failures
#: is set to ATTEMPTS - 1 while an Executor is connected)
ATTEMPTS = 3


@dataclass(frozen=True)
class Fault:
    """Why the executor gave up on a job: its worker died ``attempts`` times running it
    (``died``), it ran past its time limit (``timeout``: its worker is killed and replaced) or
    out of memory (``memory``). ``wall_s``: how long its last attempt ran."""

    kind: str                       # "died" | "timeout" | "memory"
    detail: str = ""                # "signal 9", "exit code 1", "Dask KilledWorker", ...
    attempts: int = 1
    limit_s: float | None = None    # the time limit (timeout)
    wall_s: float = 0.0

    def reason(self, noun: str = "job") -> str:
        if self.kind == "timeout":
            return f"timed out after {self.limit_s:g} s"
        if self.kind == "memory":
            return f"out of memory ({self.detail})"
        times = "once" if self.attempts == 1 else f"{self.attempts} times"
        return f"worker died ({self.detail}) {times} running this {noun}"


class JobFailed(RuntimeError):
    """Raised by :meth:`Executor.map_unordered` for a job given up on when the caller passed
    no ``on_fault``."""

    def __init__(self, job, fault: Fault):
        super().__init__(f"{fault.reason()}: {job!r}"[:500])
        self.job, self.fault = job, fault


class Deadline(BaseException):
    """Raised in the serial path by SIGALRM (BaseException: a job function that catches
    Exception does not catch it)."""


def _limit_memory(memory_mb: int) -> None:
    """Worker initializer: cap the address space (RLIMIT_AS), so a runaway job gets
    MemoryError instead of the machine's OOM killer."""
    import resource

    cap = int(memory_mb) * 2 ** 20
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (cap if hard == resource.RLIM_INFINITY
                                            else min(cap, hard), hard))


def _worker_main(conn, memory_mb, preload) -> None:
    """A pool worker: one job at a time from ``conn``, its outcome sent back; ends at None or
    when the coordinator's end of the pipe closes."""
    import importlib

    single_thread()
    for m in preload:
        importlib.import_module(m)
    if memory_mb:
        _limit_memory(memory_mb)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        fn, job = msg
        try:
            conn.send(("start",))            # the job's clock starts here, not at the spawn
        except (EOFError, OSError):
            return
        try:
            out = ("ok", fn(job))
        except MemoryError as exc:
            out = ("memory", f"MemoryError: {exc}" if str(exc) else "MemoryError")
        except BaseException as exc:  # re-raised in the coordinator, with this traceback
            out = ("raised", exc, traceback.format_exc())
        try:
            conn.send(out)
        except (EOFError, OSError):
            return
        except Exception as exc:  # the result or the exception does not pickle
            conn.send(("raised", RuntimeError(f"the job's outcome cannot be sent back: "
                                              f"{type(exc).__name__}: {exc}"), ""))


class _Pool:
    """``n`` spawned worker processes, one job at a time each (their pipes and sentinels
    waited on by the coordinator), so the coordinator knows which job a dead or killed worker
    was running; a slot whose worker is gone is refilled with a fresh process."""

    def __init__(self, n: int, memory_mb, preload):
        import multiprocessing as mp

        self.ctx = mp.get_context("spawn")
        self.n, self.memory_mb, self.preload = n, memory_mb, tuple(preload)
        self.procs: list = [None] * n
        self.conns: list = [None] * n

    def send(self, i: int, fn, job) -> None:
        if self.procs[i] is None or not self.procs[i].is_alive():
            self.kill(i)
            parent, child = self.ctx.Pipe()
            p = self.ctx.Process(target=_worker_main, name=f"quadatt-worker-{i}", daemon=True,
                                 args=(child, self.memory_mb, self.preload))
            p.start()
            child.close()
            self.procs[i], self.conns[i] = p, parent
        try:
            self.conns[i].send((fn, job))
        except OSError:                          # it died idle, just now: a fresh one
            self.kill(i)
            self.send(i, fn, job)

    def pids(self) -> list[int]:
        return [p.pid for p in self.procs if p is not None and p.is_alive()]

    def wait(self, slots, timeout) -> list[int]:
        from multiprocessing.connection import wait

        handles = {}
        for i in slots:
            handles[self.conns[i]] = handles[self.procs[i].sentinel] = i
        return sorted({handles[h] for h in wait(list(handles), timeout)})

    def outcome(self, i: int) -> tuple:
        """``("start",)`` (the worker took the job), ``("ok", result)``, ``("raised", exc,
        tb)``, ``("memory", text)`` or ``("died", "signal 9" | "exit code N")`` (the slot is
        then emptied)."""
        conn, proc = self.conns[i], self.procs[i]
        try:
            if conn.poll():
                return conn.recv()
        except (EOFError, OSError):
            pass
        proc.join(10)
        code = proc.exitcode
        self.kill(i)
        return ("died", "still running" if code is None else
                f"signal {-code}" if code < 0 else f"exit code {code}")

    def kill(self, i: int) -> None:
        if self.procs[i] is not None:
            if self.procs[i].is_alive():
                self.procs[i].kill()
            self.procs[i].join(10)
            self.conns[i].close()
        self.procs[i] = self.conns[i] = None

    def close(self) -> None:
        for i, c in enumerate(self.conns):
            if c is not None and self.procs[i].is_alive():
                try:
                    c.send(None)
                except OSError:
                    pass
        for i, p in enumerate(self.procs):
            if p is not None:
                p.join(5)
                self.kill(i)


def as_limit(time_limit):
    """``time_limit``: None, seconds for every job, or ``job -> seconds or None``."""
    if time_limit is None or callable(time_limit):
        return time_limit or (lambda job: None)
    if isinstance(time_limit, bool) or not time_limit > 0:
        raise ValueError(f"time_limit must be seconds > 0, a function or None, got "
                         f"{time_limit!r}")
    return lambda job: float(time_limit)


# ------------------------------------------------------------------------------------------------
# where jobs run
# ------------------------------------------------------------------------------------------------
class Executor:
    """The one place where jobs are submitted and their results come back.

    Serial (``workers == 1``: in this process), a local process pool (``workers > 1``: spawn
    context, one numba thread per worker process, so N workers use N cores; started at the
    first job and reused until :meth:`close`) or a Dask cluster (:meth:`dask`: every job a
    future whose task sets one numba thread). Jobs and their functions are plain picklable
    data and module-level functions; workers return results and never write: the caller
    (the coordinator) stores what :meth:`map_unordered` yields. Use as a context manager or
    call :meth:`close`.

    Faults (docs/leaderboard.md, "Faults"): a job whose worker dies is rerun, on a fresh
    worker process (pool) or by Dask's retry (the scheduler's ``allowed_failures`` set to
    ``attempts - 1``), and given up after ``attempts`` deaths; a job past its time limit has
    its worker killed and replaced (pool) or its future cancelled and its worker restarted
    (Dask, nanny) or retired (no nanny); ``memory_mb`` caps each pool worker's address space,
    so a runaway job gets MemoryError. A job given up on is yielded as ``on_fault(job,
    fault)`` (see :meth:`map_unordered`). ``preload``: modules every worker imports before
    its first job (plug-ins that register optimizers).
    """

    def __init__(self, workers: int = 1, client=None, *, local_cluster=None,
                 memory_mb: int | None = None, attempts: int = ATTEMPTS, preload=()):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        if isinstance(attempts, bool) or not isinstance(attempts, int) or attempts < 1:
            raise ValueError(f"attempts must be an integer >= 1, got {attempts!r}")
        if memory_mb is not None:
            if isinstance(memory_mb, bool) or not isinstance(memory_mb, int) or memory_mb < 64:
                raise ValueError(f"memory_mb must be an integer >= 64 (MiB), got {memory_mb!r}")
            if client is not None or workers == 1:
                raise ValueError(f"a per-job memory limit ({memory_mb} MiB) needs a local pool "
                                 f"(workers >= 2); on Dask set the workers' --memory-limit")
        import_modules(preload)
        self.workers, self.client, self.attempts = workers, client, attempts
        self.memory_mb, self.preload = memory_mb, tuple(preload)
        self._cluster = local_cluster
        self._pool = None
        self._busy: dict = {}               # pool slot -> (job, start, limit) while mapping
        self.events: list[str] = []         # what the executor did about faults, in order
        self._allowed_failures = None       # the scheduler's value before ours (restored)
        if client is not None:
            self._allowed_failures = client.run_on_scheduler(_set_allowed_failures,
                                                             n=attempts - 1)

    @classmethod
    def dask(cls, address: str | None = None, local: int | None = None,
             timeout: float = 3.0, **kw) -> "Executor":
        """On the scheduler at ``address`` (checked: reachable, same version), or on a local
        Dask cluster of ``local`` worker processes; ValueError if that cannot be done."""
        if kw.get("memory_mb") is not None:
            raise ValueError(f"a per-job memory limit ({kw['memory_mb']} MiB) needs a local "
                             f"pool; on Dask set the workers' --memory-limit")
        import_modules(kw.get("preload", ()))
        # how to reach the scheduler (runtime.cluster.connect_dask's keywords): not the
        # Executor's
        reach = {k: kw.pop(k) for k in ("security", "insecure", "modules") if k in kw}
        client = connect_dask(address, local, timeout, **reach)
        n = local if local is not None else max(1, len(client.scheduler_info()["workers"]))
        try:
            return cls(n, client, local_cluster=client.cluster if local is not None else None,
                       **kw)
        except Exception:
            cluster = client.cluster if local is not None else None
            client.close()
            if cluster is not None:
                cluster.close()
            raise

    @property
    def kind(self) -> str:
        if self.client is not None:
            return "dask"
        return "serial" if self.workers == 1 else "pool"

    def describe(self) -> str:
        if self.kind == "dask":
            where = "a local cluster" if self._cluster is not None else "the scheduler " + str(
                self.client.scheduler.address)
            return f"Dask, {self.workers} worker(s) on {where}"
        if self.kind == "pool":
            mem = f", {self.memory_mb} MiB each" if self.memory_mb else ""
            return f"a local pool of {self.workers} processes (one numba thread{mem})"
        return "serially in this process"

    def worker_pids(self) -> list[int]:
        """The pool's live worker processes (empty for serial and Dask)."""
        return self._pool.pids() if self._pool is not None else []

    def running(self) -> list[tuple[int, object, float]]:
        """``(pid, job, seconds)`` of the pool's workers running a job now (empty for serial
        and Dask)."""
        now = time.monotonic()
        return [(self._pool.procs[s].pid, job, now - t0)
                for s, (job, t0, _) in list(self._busy.items())
                if self._pool is not None and self._pool.procs[s] is not None]

    def map_unordered(self, fn, jobs, key=None, *, time_limit=None, on_fault=None):
        """Yield ``(job, fn(job))`` as jobs finish, in any order (serial: in order).

        ``fn`` must be a module-level function (it is pickled by reference); ``key(job)``
        names a job's Dask future. ``time_limit``: seconds, ``job -> seconds or None``, or
        None (no limit); enforced on the pool and on Dask (by the coordinator) and, serially,
        by SIGALRM in the main thread. A job the executor gives up on (its worker died
        ``attempts`` times, it timed out, it ran out of memory) is yielded as
        ``(job, on_fault(job, fault))`` with a :class:`Fault`; without ``on_fault`` it raises
        :class:`JobFailed`. An exception ``fn`` raises is re-raised here. Leaving the loop
        early cancels the jobs not started (pool: kills the workers running one)."""
        jobs = list(jobs)
        if not jobs:
            return
        limit = as_limit(time_limit)
        if self.kind == "serial":
            yield from self._serial_map(fn, jobs, limit, on_fault)
        elif self.kind == "pool":
            yield from self._pool_map(fn, jobs, limit, on_fault)
        else:
            yield from self._dask_map(fn, jobs, key, limit, on_fault)

    @staticmethod
    def _give_up(job, fault: Fault, on_fault):
        if on_fault is None:
            raise JobFailed(job, fault)
        return on_fault(job, fault)

    def _serial_map(self, fn, jobs, limit, on_fault):
        import signal
        import threading

        alarm = hasattr(signal, "setitimer") and threading.current_thread() is \
            threading.main_thread()
        for j in jobs:
            s = limit(j)
            if s is None or not alarm:
                yield j, fn(j)
                continue
            t0 = time.perf_counter()
            try:
                yield j, _with_alarm(fn, j, s)
            except Deadline:
                yield j, self._give_up(j, Fault("timeout", limit_s=s,
                                                wall_s=time.perf_counter() - t0), on_fault)

    def _pool_map(self, fn, jobs, limit, on_fault):
        if self._pool is None:
            self._pool = _Pool(self.workers, self.memory_mb, self.preload)
        pool = self._pool
        todo = deque(range(len(jobs)))
        deaths: dict[int, list[str]] = {}
        index: dict[int, int] = {}               # slot -> index of the job it runs
        busy = self._busy                        # slot -> (job, start, limit)
        try:
            while todo or busy:
                for slot in range(pool.n):
                    if todo and slot not in busy:
                        i = index[slot] = todo.popleft()
                        pool.send(slot, fn, jobs[i])
                        busy[slot] = (jobs[i], time.monotonic(), limit(jobs[i]))
                for slot in pool.wait(busy, _next_deadline(busy)):
                    job, t0, s = busy.pop(slot)
                    i, out = index[slot], pool.outcome(slot)
                    wall = time.monotonic() - t0
                    if out[0] == "start":
                        busy[slot] = (job, time.monotonic(), s)
                    elif out[0] == "ok":
                        yield jobs[i], out[1]
                    elif out[0] == "raised":
                        out[1].add_note(f"in a pool worker:\n{out[2]}")
                        raise out[1]
                    elif out[0] == "memory":
                        pool.kill(slot)          # a fresh process for the next job
                        self.events.append(f"job {i} ran out of memory ({out[1]})")
                        yield jobs[i], self._give_up(jobs[i], Fault("memory", out[1],
                                                                    wall_s=wall), on_fault)
                    else:                        # died: rerun first, or give up
                        deaths.setdefault(i, []).append(out[1])
                        n = len(deaths[i])
                        self.events.append(f"a worker died ({out[1]}) running job {i}: "
                                           + ("rerun" if n < self.attempts else "given up")
                                           + f" (attempt {n} of {self.attempts})")
                        if n < self.attempts:
                            todo.appendleft(i)
                            continue
                        how = ", ".join(dict.fromkeys(deaths[i]))
                        yield jobs[i], self._give_up(jobs[i], Fault("died", how, n, wall_s=wall),
                                                     on_fault)
                yield from self._pool_timeouts(jobs, index, on_fault)
        finally:
            for slot in busy:                    # left early: nothing may run on
                pool.kill(slot)
            busy.clear()

    def _pool_timeouts(self, jobs, index, on_fault):
        now = time.monotonic()
        for slot, (_, t0, s) in list(self._busy.items()):
            if s is not None and now - t0 > s:
                self._pool.kill(slot)            # replaced at the next send
                del self._busy[slot]
                i = index[slot]
                self.events.append(f"job {i} timed out after {s:g} s: its worker was killed")
                yield jobs[i], self._give_up(jobs[i], Fault("timeout", limit_s=s,
                                                            wall_s=now - t0), on_fault)

    def _dask_map(self, fn, jobs, key, limit, on_fault):
        from distributed import as_completed

        todo = deque(range(len(jobs)))
        futs: dict = {}                          # future -> job index
        started: dict = {}                       # future -> (monotonic start, worker address)
        timed = any(limit(j) is not None for j in jobs)
        done = as_completed(loop=self.client.loop)   # this client's, not the default one
        polled = -POLL_S
        try:
            while todo or futs:
                cap = max(1, sum(self.client.nthreads().values()))
                while todo and len(futs) < cap:  # one job per worker thread: no queue to age
                    i = todo.popleft()
                    kw = {"key": key(jobs[i])} if key is not None else {}
                    f = self.client.submit(_in_dask_worker, fn, jobs[i], self.preload,
                                           pure=False, **kw)
                    futs[f] = i
                    done.add(f)
                ready = [f for f in done.next_batch(block=False) if f in futs] \
                    if done.has_ready() else []
                for f in ready:                  # (a future cancelled here is not in futs)
                    i = futs.pop(f)
                    started.pop(f, None)
                    yield jobs[i], self._dask_outcome(f, jobs[i], on_fault)
                if timed and time.monotonic() - polled >= POLL_S:
                    polled = time.monotonic()
                    yield from self._dask_timeouts(jobs, futs, started, limit, on_fault)
                if not ready:
                    time.sleep(POLL_S / 20)
        finally:
            self.client.cancel([f for f in futs if not f.done()])

    def _dask_outcome(self, fut, job, on_fault):
        from distributed.scheduler import KilledWorker

        try:
            return fut.result()
        except KilledWorker:
            return self._give_up(job, Fault("died", "Dask KilledWorker", self.attempts),
                                 on_fault)
        except MemoryError as exc:
            return self._give_up(job, Fault("memory", f"MemoryError: {exc}"), on_fault)

    def _dask_timeouts(self, jobs, futs, started, limit, on_fault):
        """Time each running future from when the scheduler first reports it executing;
        cancel those past their limit and restart (nanny) or retire their worker."""
        now = time.monotonic()
        running = self.client.run_on_scheduler(_executing)      # key -> (worker, seconds)
        for f, i in list(futs.items()):
            if f.key in running and f not in started:
                addr, secs = running[f.key]
                started[f] = (now - secs, addr)
            s = limit(jobs[i])
            if f in started and s is not None and now - started[f][0] > s:
                t0, addr = started.pop(f)
                del futs[f]
                f.cancel()
                self.events.append(f"job {i} timed out after {s:g} s: cancelled, worker "
                                   f"{addr} replaced")
                self._replace_dask_worker(addr)
                yield jobs[i], self._give_up(jobs[i], Fault("timeout", limit_s=s,
                                                            wall_s=now - t0), on_fault)

    def _replace_dask_worker(self, addr: str) -> None:
        info = self.client.scheduler_info()["workers"].get(addr)
        if info is None:
            return
        try:
            if info.get("nanny"):
                self.client.restart_workers([addr], timeout=120, raise_for_error=False)
            else:
                self.client.retire_workers([addr], close_workers=True)
        except Exception:  # the worker went away meanwhile: nothing left to replace
            pass

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None
        if self.client is not None:
            if self._allowed_failures is not None and self._cluster is None:
                try:
                    self.client.run_on_scheduler(_set_allowed_failures,
                                                 n=self._allowed_failures)
                except Exception:  # the scheduler is gone: nothing to restore
                    pass
            self.client.close()
            if self._cluster is not None:
                self._cluster.close()
            self.client = self._cluster = None

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


POLL_S = 1.0   # how often the Dask coordinator looks at running jobs when they have time limits


def _next_deadline(busy) -> float | None:
    now = time.monotonic()
    left = [t0 + s - now for _, t0, s in busy.values() if s is not None]
    return max(0.0, min(left)) + 0.01 if left else None


def _with_alarm(fn, job, seconds: float):
    import signal

    def ring(signum, frame):
        raise Deadline()

    old = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        return fn(job)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def import_modules(modules) -> None:
    """Import ``modules`` (ValueError naming the one that cannot be imported)."""
    import importlib

    for m in modules:
        try:
            importlib.import_module(m)
        except ImportError as exc:
            raise ValueError(f"preload module {m!r} cannot be imported ({exc}); give a module "
                             f"importable here and on every worker") from None


def _in_dask_worker(fn, job, preload=()):
    single_thread()  # numba's thread count is per calling thread: set it in the task's thread
    import_modules(preload)
    return fn(job)


def _executing(dask_scheduler=None) -> dict:
    """On the scheduler: ``{key: (worker address, seconds running)}`` of executing tasks."""
    return {ts.key: (ws.address, float(d)) for ws in dask_scheduler.workers.values()
            for ts, d in ws.executing.items()}


def _set_allowed_failures(dask_scheduler=None, n: int = ATTEMPTS - 1) -> int:
    """On the scheduler: set ``allowed_failures`` to ``n``; return the previous value."""
    old, dask_scheduler.allowed_failures = dask_scheduler.allowed_failures, n
    return old

