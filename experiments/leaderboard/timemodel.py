"""The time model: what a cell costs on this machine, measured here, once per process.

:func:`time_model` measures in CPU seconds a short batch of episodes of each task in the
kernel's lanes and a few episodes one at a time (one numba thread, the kernel already loaded),
and the ask + tell overhead of each optimizer on a trivial objective. :func:`estimate`
schedules a plan's jobs (cells, and the lockstep groups of :mod:`.lockstep` as the sum of their
cells, whose episodes run in lanes) on the plan's workers with it (idle cores assumed); the
estimate is printed (with a warning when it exceeds the plan's target) and, at the end of a
run, beside the measured wall time. No measured constant lives in the code.
"""
from __future__ import annotations

import os
import statistics
import sys
import time
from dataclasses import dataclass

import numpy as np

from . import lockstep
from .plan import HELDOUT_SCORES, Cell, Plan
from .specs import TaskSpec

PROBE_SMALL = 8          # episodes of the small timed kernel batch (the large one: LANES)
PROBE_REPEATS = 3        # timed batches per task (the median counts)
PROBE_SINGLE = 4         # one-episode calls per timed batch of the one-at-a-time probe
PROBE_EVALS = 64         # evaluations of an optimizer's timed probe run
PROBE_EVALS_GROWING = 256  # the same for an optimizer whose ask cost grows with its history
PROBE_WARMUP = 8         # evaluations of its uncounted warm-up run
PROBE_CAP_S = 2.0        # CPU seconds after which an optimizer's probe run stops asking


@dataclass(frozen=True)
class TimeModel:
    """Seconds of one episode per task (by spec hash) in the kernel's lanes (``episode_s``, plus
    ``call_s / B`` in a call of B episodes: a call's fixed share, default 0) and one at a time
    (``single_s``; default: as in lanes), and of one evaluation's ask + tell per optimizer
    (``overhead_s``: seconds, or ``(a, b)`` for ``a + b n`` seconds after ``n`` evaluations
    when its ask cost grows), measured on this machine by :func:`time_model`.

    A cell's episodes cost ``single_s`` when its asks hold fewer than the kernel's LANES_MIN
    episodes and it is not grouped (:mod:`.lockstep`, on unless ``lockstep`` is False; a
    group's cells share their rounds' kernel calls, so a call holds the group's asks), else
    the lanes' cost at its ask's size; held-out scoring (32 or more episodes a call) runs in
    lanes."""

    episode_s: dict[str, float]
    overhead_s: dict[str, float | tuple[float, float]]
    single_s: dict[str, float] | None = None
    lockstep: bool = True
    call_s: dict[str, float] | None = None

    def lane_s(self, task: TaskSpec, episodes: int | None = None) -> float:
        """Seconds per episode in a lanes call of ``episodes`` episodes (None: a large call),
        which runs as groups of at most LANES."""
        if self.call_s is None or episodes is None:
            return self.episode_s[task.hash]
        from quad_att_env.kernel import LANES

        groups = -(-max(1, episodes) // LANES)
        return self.episode_s[task.hash] + self.call_s[task.hash] * groups / max(1, episodes)

    def run_s(self, task: TaskSpec, optimizer: str, budget: int, lanes: bool = True,
              ask: int | None = None) -> float:
        """One run's seconds; ``ask``: episodes per kernel call of its training (None:
        large calls)."""
        train = self.lane_s(task, ask) if lanes or self.single_s is None \
            else self.single_s[task.hash]
        per_call = task.heldout_gusts * max(1, task.heldout_inertia)
        heldout = HELDOUT_SCORES * per_call * self.lane_s(task, per_call)
        a, b = _pair(self.overhead_s[optimizer])
        return budget * task.episodes_per_eval * train + a * budget + b * budget ** 2 / 2 \
            + heldout

    def cell_s(self, cell: Cell, together: int = 1) -> float:
        """A cell's seconds; ``together``: cells of its lockstep group (their asks share a
        call)."""
        from quad_att_env.kernel import LANES_MIN

        ask = lockstep.ask_episodes(cell.optimizer, cell.task)
        lanes = ask >= LANES_MIN or (self.lockstep and lockstep.grouped(cell))
        return self.run_s(cell.task, cell.optimizer, cell.budget, lanes, ask * together)

    def job_s(self, job) -> float:
        """Seconds of one Executor job: a cell, or a lockstep group (its cells' sum, each
        priced with the group's asks sharing a call)."""
        if isinstance(job, lockstep.Group):
            return sum(self.cell_s(c, len(job.cells)) for c in job.cells)
        return self.cell_s(job)

    def jobs_s(self, cells) -> list[float]:
        """Seconds of each Executor job the cells run as."""
        return [self.job_s(j) for j in (lockstep.jobs(cells) if self.lockstep else cells)]


_EPISODE_S: dict[str, float] = {}
_CALL_S: dict[str, float] = {}
_SINGLE_S: dict[str, float] = {}
_OVERHEAD_S: dict[str, float] = {}


def _pair(overhead) -> tuple[float, float]:
    """An optimizer's overhead as ``(a, b)`` (:func:`probe_overhead`); a number is ``(a, 0)``."""
    return (float(overhead), 0.0) if np.isscalar(overhead) else tuple(overhead)


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def time_model(tasks, optimizers, log=None) -> TimeModel:
    """The :class:`TimeModel` of these tasks and optimizers; what is not measured yet in this
    process is measured now (about a second per task and at most ~2 s per optimizer), and
    ``log`` (default: stderr) says what it does."""
    log = _stderr if log is None else log
    todo = [s for s in tasks if s.hash not in _EPISODE_S]
    if todo:
        _probe_kernel(todo, log)
    for name in optimizers:
        if name not in _OVERHEAD_S:
            _OVERHEAD_S[name] = probe_overhead(name)
    return TimeModel({s.hash: _EPISODE_S[s.hash] for s in tasks},
                     {o: _OVERHEAD_S[o] for o in optimizers},
                     {s.hash: _SINGLE_S[s.hash] for s in tasks},
                     call_s={s.hash: _CALL_S[s.hash] for s in tasks})


def _probe_kernel(specs, log) -> None:
    """Seconds per episode of each spec in lanes, as ``c + K / B`` in a call of B episodes:
    the medians of :data:`PROBE_REPEATS` batches of :data:`PROBE_SMALL` and of LANES episodes
    of the paper's gains on one numba thread (a lane group's per-step work is partly shared by
    its lanes: measured here, 3.2 ms an episode at 8 a call, 2.1 ms at 64), in the thread's
    CPU time (what a worker's core spends; neither other jobs on a shared machine nor this
    process's other threads count)."""
    import quad_att_env
    from quad_att_env.kernel import LANES

    first = not _EPISODE_S
    if first:
        log("time model: loading the kernel (from the numba cache; with no valid cache it "
            "compiles first), then timing a short batch of episodes per task")
    t0 = time.perf_counter()
    for spec in specs:
        ov = dict(spec.overrides)
        task = quad_att_env.make_task(spec.base, seeds=tuple(range(LANES)), **ov)
        g = task.paper_gains()[None]
        task.evaluate(g, seeds=task.seeds[:PROBE_SMALL], parallel=False)  # load or compile
        if first:
            log(f"time model: kernel ready in {time.perf_counter() - t0:.1f} s")
            first = False
        small, full = (_median_cpu(task, g, task.seeds[:n], PROBE_REPEATS) / n
                       for n in (PROBE_SMALL, LANES))
        call = max(0.0, (small - full) / (1 / PROBE_SMALL - 1 / LANES))
        _EPISODE_S[spec.hash], _CALL_S[spec.hash] = full - call / LANES, call
        _SINGLE_S[spec.hash] = _median_cpu(task, g, task.seeds[:1], PROBE_REPEATS * PROBE_SINGLE)
        log(f"time model: {spec.name} ({spec.horizon:g} s horizon): "
            f"{full * 1e3:.2f} ms of CPU per episode in lanes ({small * 1e3:.2f} at "
            f"{PROBE_SMALL} a call), {_SINGLE_S[spec.hash] * 1e3:.2f} ms one at a time (load "
            f"average {os.getloadavg()[0]:.1f} now; the estimate assumes idle cores)")


def _median_cpu(task, g, seeds, repeats: int) -> float:
    """Median thread CPU seconds of ``repeats`` calls evaluating ``g`` on ``seeds``."""
    times = []
    for _ in range(repeats):
        t1 = time.thread_time()
        task.evaluate(g, seeds=seeds, parallel=False)
        times.append(time.thread_time() - t1)
    return statistics.median(times)


def probe_overhead(name: str, dim: int = 12) -> float | tuple[float, float]:
    """Seconds per evaluation of the optimizer's own ask + tell, from a short run on a trivial
    objective; for an optimizer whose ``ask_cost_grows``, ``(a, b)``: ``a + b n`` seconds for
    the evaluation after ``n`` earlier ones (a run of budget B costs ``a B + b B^2 / 2``).

    A first, tiny run pays the one-off costs (lazy imports such as pycma's, first-call set-up)
    and is not counted; the measured run (:data:`PROBE_EVALS` evaluations, or
    :data:`PROBE_EVALS_GROWING` for a growing one) is timed in process CPU time (every thread:
    SB3's learner runs on one), so other load on a shared machine does not make a fast
    optimizer look slow, and it stops asking after :data:`PROBE_CAP_S` CPU seconds. The growth
    is the line through the cost per evaluation in the run's second and last quarters: TPE
    refits on every earlier trial, so its ask cost is affine in the history (measured here at
    dim 12: the line from a 256-evaluation probe predicted 40.8 s for a 2000-evaluation run
    that took 41.3 s; a power law through the same two points predicted 25.7 s)."""
    try:
        grows = _timed_run(name, dim, PROBE_WARMUP)[1]       # warm-up, not counted
        marks = _timed_run(name, dim, PROBE_EVALS_GROWING if grows else PROBE_EVALS)[0]
        return _growth(marks) if grows else (marks[-1][1] - marks[0][1]) / max(1, marks[-1][0])
    except Exception:  # a broken optimizer fails in its runs, with its error stored
        return 0.0


def _timed_run(name: str, dim: int, budget: int) -> tuple[list[tuple[int, float]], bool]:
    """(evaluations, CPU time) after each tell of a run on uniform noise, and whether the
    optimizer's ``ask_cost_grows``; the run stops after :data:`PROBE_CAP_S` CPU seconds."""
    import optimizers

    rng = np.random.default_rng(0)
    opt = optimizers.make(name, dim=dim, budget=budget, seed=0)
    marks = [(0, time.process_time())]
    try:
        while not opt.stop() and time.process_time() - marks[0][1] < PROBE_CAP_S:
            U = opt.ask()
            opt.tell(U, rng.random(U.shape[0]))
            marks.append((opt.n_evals, time.process_time()))
    finally:
        opt.close()
    return marks, bool(getattr(opt, "ask_cost_grows", False))


def _growth(marks) -> tuple[float, float]:
    """``(a, b)`` of :func:`probe_overhead` from a run's (evaluations, CPU time) marks: the line
    ``a + b n`` through the cost per evaluation in the run's second and last quarters (``b``
    >= 0; ``a`` >= 0, else the line through the origin and the last quarter)."""
    n_end = marks[-1][0]
    mean = (marks[-1][1] - marks[0][1]) / max(1, n_end)

    def per_eval(lo, hi):      # seconds per evaluation between lo and hi evaluations
        (n0, t0), (n1, t1) = (next(m for m in marks if m[0] >= x) for x in (lo, hi))
        return (t1 - t0) / max(1, n1 - n0), (n0 + n1) / 2

    if n_end < 16:
        return (mean, 0.0)
    (c1, x1), (c2, x2) = per_eval(n_end // 4, n_end // 2), per_eval(3 * n_end // 4, n_end)
    if x2 <= x1 or c2 <= c1:
        return (mean, 0.0)
    b = (c2 - c1) / (x2 - x1)
    a = c1 - b * x1
    return (a, b) if a >= 0 else (0.0, c2 / x2)


def estimate_wall(seconds, workers: int) -> float:
    """Longest-first greedy schedule of runs of these ``seconds`` on ``workers`` cores."""
    loads = [0.0] * max(1, workers)
    for s in sorted(seconds, reverse=True):
        i = loads.index(min(loads))
        loads[i] += s
    return max(loads)


def plan_model(plan: Plan, log=None) -> TimeModel:
    """The time model of a plan's tasks and optimizers (measured now where not yet)."""
    return time_model(plan.tasks, plan.optimizers, log=log)


def estimate(plan: Plan, model: TimeModel, cells=None) -> float:
    """Seconds on the plan's ``workers`` idle cores for ``cells`` (default: all of them)."""
    return estimate_wall(model.jobs_s(plan.cells if cells is None else cells), plan.workers)


def counts(plan: Plan, model: TimeModel) -> list[tuple[str, str, int, float]]:
    """(task, optimizer, cells, estimated seconds of one run) in plan order."""
    out: dict[tuple[str, str], list] = {}
    for c in plan.cells:
        row = out.setdefault((c.task.name, c.optimizer), [0, model.cell_s(c)])
        row[0] += 1
    return [(t, o, n, s) for (t, o), (n, s) in out.items()]
