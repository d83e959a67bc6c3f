"""Execution: what a worker does with a cell, and where jobs run.

:func:`run_cell` is the whole job of a worker: build the cell's objective, run the optimizer to
its budget (one ``evaluate`` call per asked batch and inertia variant), score the incumbent on
the held-out bank at the anytime checkpoints and at the end, and RETURN a plain dict. Workers
never write; the coordinator (:mod:`.store`) does. A run that raises returns a ``failed``
result with the traceback.

:class:`Executor` is the one place where jobs (leaderboard cells, the paper's Case 2/3 blocks)
are submitted and results come back: serially in this process, on a local process pool or on a
Dask cluster (:func:`connect_dask`, :func:`check_cluster`). :func:`run_cells` yields results as
cells finish, in any order; every result depends only on its cell, so serial, pool and Dask
runs are bit-identical.
"""
from __future__ import annotations

import platform
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from datetime import datetime, timezone

import numpy as np

from .plan import Cell
from .tasks import Objective

N_CHECKPOINTS = 8


def checkpoints(budget: int, n: int = N_CHECKPOINTS) -> list[int]:
    """~n log-spaced evaluation counts ending at the budget (held-out anytime curve)."""
    pts = np.unique(np.round(np.geomspace(max(1.0, budget / 2 ** (n - 1)), budget, n)))
    return [int(p) for p in pts]


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def single_thread() -> None:
    """Worker initializer: one numba thread per process, so N workers use N cores."""
    import numba

    numba.set_num_threads(1)


def run_cell(cell: Cell) -> dict:
    """Run one cell; never raises (an exception becomes a ``failed`` result)."""
    t0 = time.perf_counter()
    out = {"cell_id": cell.id, "started": _now(), "host": platform.node(),
           "platform": platform.platform()}
    try:
        out.update(_run(cell))
        out["status"], out["error"] = "done", None
    except Exception as exc:  # a failed run is a row, the plan goes on
        out["status"] = "failed"
        out["error"] = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=8)}"
    out["ended"] = _now()
    out["wall_s"] = time.perf_counter() - t0
    return out


def _run(cell: Cell) -> dict:
    import optimizers

    train = Objective(cell.task, cell.train)
    heldout = Objective(cell.task, cell.heldout)
    scored: dict[bytes, float] = {}  # held-out cost by incumbent (unit-cube bytes)

    def score(u: np.ndarray) -> float:
        key = u.tobytes()
        if key not in scored:
            scored[key] = float(heldout(train.from_unit(u[None]))[0])
        return scored[key]

    marks = checkpoints(cell.budget)
    history: list[tuple[int, float]] = []   # (evaluation count, new best cost)
    curve: list[tuple[int, float]] = []     # (evaluation count, held-out cost of the incumbent)
    best_u, best = None, np.inf
    n = 0
    opt = optimizers.make(cell.optimizer, dim=train.space.dim, budget=cell.budget,
                          seed=cell.optimizer_seed)
    try:
        while not opt.stop():
            U = opt.ask()
            costs = train(train.from_unit(U))
            opt.tell(U, costs)
            for u, c in zip(U, costs, strict=True):          # the incumbent after each evaluation
                n += 1
                if c < best:
                    best, best_u = float(c), np.array(u)
                    history.append((n, best))
                while marks and marks[0] <= n:
                    curve.append((marks.pop(0), score(best_u)))
    finally:
        opt.close()
    assert n == opt.n_evals == cell.budget, (n, opt.n_evals, cell.budget)
    u_rec, c_rec = opt.recommend()
    assert c_rec == best, (c_rec, best)
    return {
        "evaluations": n, "episodes_train": train.episodes, "episodes_heldout": heldout.episodes,
        "final_cost": best, "heldout_cost": score(best_u),
        "best_gains": [float(g) for g in train.from_unit(best_u)],
        "history": history, "heldout_curve": curve,
    }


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
    """

    def __init__(self, workers: int = 1, client=None, *, local_cluster=None):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self.workers = workers
        self.client = client
        self._cluster = local_cluster
        self._pool = None

    @classmethod
    def dask(cls, address: str | None = None, local: int | None = None,
             timeout: float = 3.0) -> "Executor":
        """On the scheduler at ``address`` (checked: reachable, same version), or on a local
        Dask cluster of ``local`` worker processes; ValueError if that cannot be done."""
        client = connect_dask(address, local, timeout)
        n = local if local is not None else max(1, len(client.scheduler_info()["workers"]))
        return cls(n, client, local_cluster=client.cluster if local is not None else None)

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
            return f"a local pool of {self.workers} processes (one numba thread each)"
        return "serially in this process"

    def map_unordered(self, fn, jobs, key=None):
        """Yield ``(job, fn(job))`` as jobs finish, in any order (serial: in order).

        ``fn`` must be a module-level function (it is pickled by reference); ``key(job)``
        names a job's Dask future. Leaving the loop early cancels the jobs not started."""
        jobs = list(jobs)
        if not jobs:
            return
        if self.kind == "serial":
            for j in jobs:
                yield j, fn(j)
        elif self.kind == "pool":
            yield from self._pool_map(fn, jobs)
        else:
            yield from self._dask_map(fn, jobs, key)

    def _pool_map(self, fn, jobs):
        if self._pool is None:
            import multiprocessing as mp

            self._pool = ProcessPoolExecutor(max_workers=self.workers,
                                             mp_context=mp.get_context("spawn"),
                                             initializer=single_thread)
        futs = {self._pool.submit(fn, j): j for j in jobs}
        try:
            for fut in as_completed(futs):
                yield futs[fut], fut.result()
        finally:
            for f in futs:
                f.cancel()

    def _dask_map(self, fn, jobs, key):
        from dask.distributed import as_completed as dask_completed

        futs = {}
        for j in jobs:  # no key: Dask makes a unique one (pure=False)
            kw = {"key": key(j)} if key is not None else {}
            futs[self.client.submit(_in_dask_worker, fn, j, pure=False, **kw)] = j
        try:
            for fut in dask_completed(list(futs)):
                yield futs[fut], fut.result()
        finally:
            self.client.cancel([f for f in futs if not f.done()])

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
        if self.client is not None:
            self.client.close()
            if self._cluster is not None:
                self._cluster.close()
            self.client = self._cluster = None

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


def _in_dask_worker(fn, job):
    single_thread()  # numba's thread count is per calling thread: set it in the task's thread
    return fn(job)


def run_cells(cells, executor: Executor | None = None):
    """Yield ``(cell, run_cell(cell))`` as cells finish (on ``executor``; default serial).
    Every result depends only on its cell: serial, pool and Dask runs are bit-identical."""
    executor = executor if executor is not None else Executor()
    yield from executor.map_unordered(run_cell, cells, key=_cell_key)


def _cell_key(cell: Cell) -> str:
    return f"cell-{cell.id}"  # a cell's result is a function of its id: one future per id


# ------------------------------------------------------------------------------------------------
# Dask
# ------------------------------------------------------------------------------------------------
#: what every node of a cluster must import (the jobs' functions live there)
JOB_MODULES = ("experiments.leaderboard.engine", "experiments.paper.cases")


def connect_dask(address=None, local=None, timeout: float = 3.0):
    """A dask.distributed Client (no cluster code of ours); ValueError if unreachable."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        what = f"--dask {address!r}" if address else f"--dask-local {local!r}"
        raise ValueError(f"{what} needs dask.distributed, which is not installed: pip install "
                         "'quad-att-env[dist]'") from None
    if local is not None:
        cluster = LocalCluster(n_workers=local, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        return Client(cluster)
    try:
        client = Client(address, timeout=f"{timeout}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ValueError(f"Dask scheduler {address!r} is unreachable within {timeout:g} s "
                         f"({type(exc).__name__}: {exc}); give a reachable "
                         f"tcp://host:port") from None
    try:
        check_cluster(client)
    except ValueError as exc:
        client.close()
        raise ValueError(f"Dask cluster {address!r}: {exc}") from None
    return client


def check_cluster(client) -> None:
    """The scheduler (which unpickles the task graph) and every worker must import the job
    modules (:data:`JOB_MODULES`) and the same quad_att_env version; else ValueError."""
    import quad_att_env

    modules = JOB_MODULES

    def probe():  # nested: cloudpickle ships it by value
        import importlib

        try:
            for m in modules:
                importlib.import_module(m)
            import quad_att_env as q
            return q.__version__
        except Exception as exc:  # reported, not raised: the check names the failing node
            return f"error: {type(exc).__name__}: {exc}"

    try:
        seen = {"scheduler": client.run_on_scheduler(probe), **client.run(probe)}
    except Exception as exc:
        raise ValueError(f"cannot probe the cluster ({type(exc).__name__}: {exc})") from None
    bad = {k: v for k, v in seen.items() if v != quad_att_env.__version__}
    if bad:
        raise ValueError(f"nodes {bad} do not run quad_att_env {quad_att_env.__version__} with "
                         f"{', '.join(modules)} importable; start the scheduler and workers "
                         f"from this checkout (or install it there)")
