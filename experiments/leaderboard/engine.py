"""Run cells: serially in-process, on a local process pool or on a Dask cluster.

:func:`run_cell` is the whole job of a worker: build the cell's objective, run the optimizer to
its budget (one ``evaluate`` call per asked batch and inertia variant), score the incumbent on
the held-out bank at the anytime checkpoints and at the end, and RETURN a plain dict. Workers
never write; the coordinator (:mod:`.store`) does. A run that raises returns a ``failed``
result with the traceback. :func:`execute` yields results as cells finish, in any order; every
result depends only on its cell, so serial, pool and Dask runs are bit-identical.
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
def execute(cells, workers: int = 1, client=None):
    """Yield ``run_cell`` results as cells finish.

    ``client``: a ``dask.distributed.Client`` (cells become futures, one numba thread each);
    else ``workers == 1`` runs in this process and ``workers > 1`` on a process pool whose
    initializer sets one numba thread per worker.
    """
    cells = list(cells)
    if client is not None:
        from dask.distributed import as_completed as dask_completed

        futs = [client.submit(_dask_task, c, key=f"cell-{c.id}", pure=False) for c in cells]
        try:
            for fut in dask_completed(futs):
                yield fut.result()
        finally:
            client.cancel([f for f in futs if not f.done()])
        return
    if workers == 1:
        for c in cells:
            yield run_cell(c)
        return
    import multiprocessing as mp

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                             initializer=single_thread) as pool:
        futs = [pool.submit(run_cell, c) for c in cells]
        try:
            for fut in as_completed(futs):
                yield fut.result()
        finally:
            for f in futs:
                f.cancel()


def _dask_task(cell: Cell) -> dict:
    single_thread()  # numba's thread count is per calling thread: set it in the task's thread
    return run_cell(cell)
