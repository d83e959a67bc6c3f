"""Lockstep: several cells of one task in one process, their asks priced in one kernel call.

The kernel runs a batch of episodes in SIMD lanes (``quad_att_env.kernel``, LANES_MIN .. LANES
episodes at a time); below LANES_MIN it runs them one at a time, at about twice the cost per
episode. A sequential optimizer (Nelder-Mead, the (1+1)-ES: one point per ask) never fills a
lane group on its own, so its runs are grouped: :func:`jobs` turns the cells to run into jobs,
a :class:`Group` for the cells the rule below picks and the plain :class:`.plan.Cell` for the
others, and :func:`run_group` steps a group's runs together. Each round every unfinished run
is asked (:meth:`.cell.CellRun.ask`), the union of the points goes to one kernel call
(:func:`.specs.evaluate_together`: each episode with its own run's training seeds, so common
random numbers and every stored number are those of :func:`.cell.run_cell`), and the costs
are split back and told to each run. Held-out scoring, evaluation counts and history are the
per-cell code (:class:`.cell.CellRun`); a run whose optimizer raises is a ``failed`` result
with its traceback and the others go on.

The rule (docs/leaderboard.md, "Time"), fixed and free of timings: a cell is grouped when its
task has no inertia variants (one core configuration: its episodes can share a kernel call),
its optimizer's natural batch (``batch_size`` at the cell's dimension) times the task's
episodes per evaluation is below :data:`SMALL_ASK` episodes, and its optimizer is not a
plug-in (code we do not ship may hang or kill its worker: it runs alone). The cells of one task and
optimizer go in groups of at most :data:`GROUP_MAX`, in the order given.

A group is one Executor job: it is timed, rerun after a worker death and given up as one. Its
time limit is the sum of its cells' limits. A group the executor gives up on (its worker died
``attempts`` times, it timed out or ran out of memory) is rerun cell by cell, so a run that
kills or hangs its worker fails alone, with its own reason, as it would ungrouped. A group's
rows are stored when its job returns, one transaction per cell.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from experiments.runtime.coordinator import Resubmit, Stage, results
from experiments.runtime.executor import Executor, as_limit

from . import cell
from .plan import Cell
from .specs import Objective, digest, evaluate_together

#: a cell whose asks hold fewer episodes than this is grouped: the kernel's lanes need
#: LANES_MIN (4) to run at all and are near their best per-episode cost from 8 on
#: (docs/leaderboard.md, "Time")
SMALL_ASK = 8
#: at most this many cells in a group (16 one-point asks: 16 lanes a round)
GROUP_MAX = 16


@dataclass(frozen=True)
class Group:
    """Cells of one task stepped together in one process (an Executor job)."""

    cells: tuple[Cell, ...]

    @property
    def key(self) -> str:
        return "group-" + digest([c.id for c in self.cells])


def ask_episodes(optimizer: str, task) -> int:
    """Episodes in one natural ask of ``optimizer`` on ``task`` (a TaskSpec): its
    ``batch_size`` at the task's dimension (budget 2000, seed 0: the batch does not depend on
    them for any registered optimizer) times the task's episodes per evaluation; 0 when the
    optimizer cannot be built here (its cells run alone and fail with their error)."""
    return _batch(optimizer) * task.episodes_per_eval


@lru_cache(maxsize=None)
def _batch(optimizer: str) -> int:
    """The optimizer's ``batch_size`` at the tasks' dimension (built once per name); 0 when
    it cannot be built."""
    import optimizers

    try:
        dim = _dim()
        opt = optimizers.make(optimizer, dim=dim, budget=2000, seed=0)
        try:
            k = int(opt.batch_size)
        finally:
            opt.close()
    except Exception:  # a broken optimizer is not grouped: its own cell reports the error
        return 0
    return k


def _dim() -> int:
    """The gain dimension of the leaderboard's controller (``Objective.controller``)."""
    from quad_att_env.params import gain_layout

    return len(gain_layout(Objective.controller).names)


@lru_cache(maxsize=None)
def plugin(optimizer: str) -> bool:
    """A plug-in (``module:attr`` or an entry point): code we do not ship, which may hang or
    kill its worker, so it runs alone (one cell per job) and fails alone."""
    import optimizers

    try:
        return optimizers.spec(optimizer).plugin is not None
    except Exception:  # unknown here: its own cell reports it
        return True


def grouped(c: Cell) -> bool:
    """The rule: no inertia variants, fewer than SMALL_ASK episodes per ask, not a plug-in."""
    return (c.train.inertia is None and 0 < ask_episodes(c.optimizer, c.task) < SMALL_ASK
            and not plugin(c.optimizer))


def jobs(cells) -> list:
    """The Executor jobs for ``cells``: a :class:`Group` per task and optimizer (at most
    GROUP_MAX cells, in the order given) for the grouped cells, the others as they are; a
    group sits where its first cell was."""
    out, open_ = [], {}
    for c in cells:
        if not grouped(c):
            out.append(c)
            continue
        k = (c.task.hash, c.optimizer)
        if k not in open_ or len(out[open_[k]]) >= GROUP_MAX:
            open_[k] = len(out)
            out.append([])
        out[open_[k]].append(c)
    return [Group(tuple(j)) if isinstance(j, list) and len(j) > 1
            else (j[0] if isinstance(j, list) else j) for j in out]


# ------------------------------------------------------------------------------------------------
# one group
# ------------------------------------------------------------------------------------------------
def run_group(group: Group) -> list[dict]:
    """Run a group's cells in lockstep; one result per cell, in order (never raises).

    ``started``: the group's start; ``ended``: when the cell's run ended; ``wall_s``: the
    cell's share of the group's time (its own asks, tells and held-out scoring, plus the
    kernel calls in proportion to its episodes)."""
    outs = [cell.cell_header(c) for c in group.cells]
    runs: dict[int, cell.CellRun] = {}
    spent = [0.0] * len(group.cells)
    for i, c in enumerate(group.cells):
        t0 = time.perf_counter()
        try:
            runs[i] = cell.CellRun(c)
        except Exception as exc:
            _end(outs[i], cell.failure(exc), time.perf_counter() - t0)
        spent[i] += time.perf_counter() - t0
    try:
        while runs:
            _round(runs, outs, spent)
    finally:
        for r in runs.values():
            r.close()
    return outs


def _round(runs: dict, outs: list, spent: list) -> None:
    """One lockstep round: ask every run, price the union of the asks in one kernel call,
    tell each run its costs; a run that ends or raises leaves ``runs``."""
    asked = {}
    for i, r in list(runs.items()):
        t0 = time.perf_counter()
        try:
            U = r.ask()
            if U is None:
                _finish(runs, outs, i, {**r.result(), "status": "done", "error": None},
                        spent, t0)
            else:
                asked[i] = (U, r.train.from_unit(U))
        except Exception as exc:
            _finish(runs, outs, i, cell.failure(exc), spent, t0)
        spent[i] += time.perf_counter() - t0
    if not asked:
        return
    t0 = time.perf_counter()
    try:
        costs = evaluate_together([runs[i].train for i in asked], [g for _, g in asked.values()])
    except Exception:  # the layout refused a batch: price them one by one, as run_cell does
        costs = [_alone(runs, outs, i, g, spent) for i, (_, g) in asked.items()]
    share = (time.perf_counter() - t0) / sum(len(U) for U, _ in asked.values())
    for (i, (U, _)), c in zip(asked.items(), costs, strict=True):
        spent[i] += share * len(U)
        if c is None:
            continue
        t1 = time.perf_counter()
        try:
            runs[i].tell(U, c)
        except Exception as exc:
            _finish(runs, outs, i, cell.failure(exc), spent, t1)
        spent[i] += time.perf_counter() - t1


def _alone(runs, outs, i, gains, spent) -> np.ndarray | None:
    t0 = time.perf_counter()
    try:
        return runs[i].train(gains)
    except Exception as exc:
        _finish(runs, outs, i, cell.failure(exc), spent, t0)
        return None


def _finish(runs, outs, i, fields: dict, spent, t0: float) -> None:
    """End run i with ``fields`` (its result, or the failure taken in the caller's handler);
    an optimizer whose close raises fails its run instead, as in run_cell. ``wall_s``: the
    run's time so far, up to now from ``t0``."""
    try:
        runs.pop(i).close()
    except Exception as exc:
        fields = cell.failure(exc)
    _end(outs[i], fields, spent[i] + time.perf_counter() - t0)


def _end(out: dict, fields: dict, spent: float) -> None:
    out.update(fields)
    out["ended"] = cell.now()
    out["wall_s"] = spent


# ------------------------------------------------------------------------------------------------
# cells as the coordinator's jobs
# ------------------------------------------------------------------------------------------------
def run_job(job) -> list[dict] | dict:
    """A worker's job of :func:`jobs`: :func:`run_group` or :func:`.cell.run_cell`."""
    return run_group(job) if isinstance(job, Group) else cell.run_cell(job)


def job_key(job) -> str:
    return job.key if isinstance(job, Group) else cell.cell_key(job)


def cell_stage(pending, time_limit=None, lockstep: bool = True, seconds=None) -> Stage:
    """The coordinator's stage for leaderboard cells: ``pending(store) -> cells`` (the cells
    to run), shaped into jobs (:func:`jobs` when ``lockstep``, else one cell a job), longest
    first by ``seconds(job)`` (a cell or a group, e.g.
    :meth:`.timemodel.TimeModel.job_s`) when given; ``time_limit``: seconds, ``cell ->
    seconds`` or None (a group's limit is the sum of its cells'); a cell the executor gives
    up on is a :func:`.cell.failed_cell` result, a group given up on is rerun cell by cell;
    each result is committed by ``store.put_result`` with this process's provenance."""
    limit = as_limit(time_limit)

    def shaped(store):
        todo = jobs(pending(store)) if lockstep else list(pending(store))
        if seconds is not None:
            todo.sort(key=lambda j: -seconds(j))
        return todo

    return Stage("cells", run_job, shaped, _put_result(), unpack=_unpack,
                 key=job_key, limit=lambda job: _job_limit(limit, job),
                 on_fault=_on_fault, size=lambda j: len(j.cells) if isinstance(j, Group) else 1)


def _put_result():
    """``store.put_result`` with this coordinator's provenance (read at the first commit)."""
    prov = {}

    def put(store, c, result) -> None:
        if not prov:
            from experiments.runtime.provenance import provenance

            prov.update(provenance())
        store.put_result(c, result, prov)

    return put


def _job_limit(limit, job):
    if not isinstance(job, Group):
        return limit(job)
    each = [limit(c) for c in job.cells]
    return None if any(s is None for s in each) else sum(each)


def _on_fault(job, fault):
    if isinstance(job, Group):
        return Resubmit(job.cells, f"a group of {len(job.cells)} cells was given up "
                                   f"({fault.reason('group')}): its cells rerun one by one")
    return cell.failed_cell(job, fault)


def _unpack(job, result):
    if isinstance(job, Group):
        return list(zip(job.cells, result, strict=True))
    return [(job, result)]


def run_cells(cells, executor: Executor | None = None, time_limit=None, lockstep: bool = True,
              seconds=None):
    """Yield ``(cell, result)`` as cells finish on ``executor`` (default: serially here),
    storing nothing: the result of :func:`.cell.run_cell`, or a ``failed`` result whose error
    names the fault (a cell whose worker died ``executor.attempts`` times, timed out after
    ``time_limit(cell)`` seconds, or ran out of memory). Every result depends only on its
    cell: serial, pool and Dask runs are bit-identical. ``lockstep``: the cells with small
    asks run in groups, with the same results (see :func:`cell_stage`)."""
    cells = list(cells)
    stage = cell_stage(lambda store: cells, time_limit, lockstep, seconds)
    yield from results(stage, stage.pending(None), executor or Executor())
