"""Plans: the cells (task x optimizer x run, with their seeds) of ``quick``, ``default``, ``full``.

A plan is a fixed definition: its tasks, optimizers, runs and budget are written here (each
exclusion with its reason), never chosen by how fast a machine is. A cell's identity
(:attr:`Cell.id`) hashes everything that decides its result: the task spec, the optimizer name
and registered parameters, the budget, the training and held-out scenarios, the optimizer's
seed and the project version. A rerun builds the same plan and drops the cells the store
already holds (:func:`pending`).

Time. :func:`time_model` measures, once per process, what a cell costs on this machine in CPU
seconds: a short batch of episodes of each task in the kernel's lanes and a few episodes one at
a time (one numba thread, the kernel already loaded), and the ask + tell overhead of each
optimizer on a trivial objective. :attr:`Plan.estimate_s` schedules the jobs (cells, and the
lockstep groups of :mod:`.lockstep` as the sum of their cells, whose episodes run in lanes) on
the plan's workers with it (idle cores assumed); the estimate is printed
(with a warning when it exceeds the plan's target) and, at the end of a run, beside the measured
wall time. No measured constant lives in the code.
"""
from __future__ import annotations

import json
import os
import statistics
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from . import tasks as T

HELDOUT_SCORES = 9  # ~8 anytime points + the final score (fewer when the incumbent is unchanged)
PROBE_SMALL = 8          # episodes of the small timed kernel batch (the large one: LANES)
PROBE_REPEATS = 3        # timed batches per task (the median counts)
PROBE_SINGLE = 4         # one-episode calls per timed batch of the one-at-a-time probe
PROBE_EVALS = 64         # evaluations of an optimizer's timed probe run
PROBE_EVALS_GROWING = 256  # the same for an optimizer whose ask cost grows with its history
PROBE_WARMUP = 8         # evaluations of its uncounted warm-up run
PROBE_CAP_S = 2.0        # CPU seconds after which an optimizer's probe run stops asking


@dataclass(frozen=True)
class PlanConfig:
    name: str
    tasks: tuple[str, ...] | None        # None: every task
    optimizers: tuple[str, ...] | None   # None: every installed optimizer
    runs: int
    budget: int
    horizon: float | None                # None: the task's own (10 s)
    time_target_s: float | None          # on `workers` cores; None: no target
    label: str
    excluded: tuple[tuple[str, str], ...] = ()   # (task or optimizer, why it is not here)


#: The default plan's optimizers: one per family (the paper's three, the scale-free AFOA
#: reading, the two non-adaptive baselines, four classic black-box methods, the Nevergrad
#: peer); every other registered one is in DEFAULT_EXCLUDED with its reason (the Optuna peer
#: among them: its run alone costs what five others do, docs/leaderboard.md).
DEFAULT_OPTIMIZERS = ("foa", "afoa", "afoa-scaled", "iga", "random", "sobol", "cmaes", "de",
                      "one-plus-one-es", "nelder-mead", "ng:NGOpt")
DEFAULT_TASKS = ("paper-step", "paper-step-limited")
_FULL = "in the full plan"
_ABLATION = ("an FOA-grid ablation variant: it runs in the paper report's Case 1 and " + _FULL)
_SB3 = ("an SB3 baseline: one gradient update per asked batch makes its run 2-3x the others' "
        "(docs/leaderboard.md); " + _FULL)
DEFAULT_EXCLUDED = (
    ("paper-cosine", "Case 2's reference signal; " + _FULL),
    ("robust", "4 episodes per evaluation: with both step tasks it takes the plan past 30 min on "
               "2 cores (docs/leaderboard.md); " + _FULL),
    ("foa-direct", _ABLATION), ("afoa-direct", _ABLATION), ("afoa-direct-scaled", _ABLATION),
    ("foa-direct-shrink", _ABLATION),
    ("cmaes-ipop", "a restart variant of cmaes, which represents the family; " + _FULL),
    ("ng:TwoPointsDE", "Nevergrad's DE (de represents the family); " + _FULL),
    ("ng:PSO", "one Nevergrad peer (ng:NGOpt, its default) represents the library; " + _FULL),
    ("ppo", _SB3), ("sac", _SB3), ("td3", _SB3),
    ("optuna:tpe", "refits its Parzen estimators on every earlier trial at each ask: its run "
                   "costs several times the others' and with it the plan passes 30 min on "
                   "2 cores (docs/leaderboard.md); " + _FULL),
    ("optuna:gp", "refits a Gaussian process at every ask: its run takes 1.5x the median run "
                  "or more; " + _FULL),
)

PLANS = {
    "quick": PlanConfig("quick", ("paper-step", "robust"), ("random", "cmaes", "afoa", "de"),
                        runs=3, budget=60, horizon=2.0, time_target_s=60.0,
                        label="QUICK plan (smoke test): 2 s horizons, budget 60, 3 runs, "
                              "4 optimizers; not comparable to the default plan"),
    "default": PlanConfig("default", DEFAULT_TASKS, DEFAULT_OPTIMIZERS, runs=15, budget=2000,
                          horizon=None, time_target_s=1800.0,
                          label="default plan: Case 1's step with and without torque limits, "
                                "10 s horizons, budget 2000 evaluations (G_s 20 x T_max 100), "
                                "15 paired runs",
                          excluded=DEFAULT_EXCLUDED),
    "full": PlanConfig("full", None, None, runs=15, budget=2000, horizon=None, time_target_s=None,
                       label="full plan: every task and every installed optimizer, budget 2000, "
                             "15 paired runs"),
}


@dataclass(frozen=True)
class Cell:
    """One run: ``optimizer`` on ``task`` with run index ``run`` (pure data, picklable)."""

    task: T.TaskSpec
    optimizer: str
    params: str              # JSON of the registered parameters
    run: int
    budget: int
    plan_seed: int
    optimizer_seed: int
    train: T.Scenarios
    heldout: T.Scenarios
    version: str

    @property
    def id(self) -> str:
        return T.digest({"task": self.task.hash, "optimizer": self.optimizer,
                         "params": self.params, "budget": self.budget,
                         "train": self.train.to_json(), "heldout": self.heldout.to_json(),
                         "optimizer_seed": self.optimizer_seed, "version": self.version})

    @property
    def episodes(self) -> tuple[int, int]:
        """(training episodes, at most this many held-out episodes) of the run."""
        return (self.budget * self.task.episodes_per_eval,
                HELDOUT_SCORES * self.heldout.n_episodes)


@dataclass
class Plan:
    name: str
    seed: int
    runs: int
    budget: int
    workers: int                 # the estimate's workers (the contents do not depend on it)
    tasks: list[T.TaskSpec]
    optimizers: list[str]
    cells: list[Cell]
    label: str
    excluded: list[str] = field(default_factory=list)  # "name: reason", from the definition
    skipped: list[str] = field(default_factory=list)   # not installed
    time_target_s: float | None = None

    def heldout(self, task: T.TaskSpec) -> T.Scenarios:
        return T.heldout_scenarios(task, self.seed)

    def command(self) -> str:
        """The ``quadatt leaderboard`` options that rebuild these cells (store and report
        paths are the user's): the plan's name and whatever differs from its definition."""
        import optimizers as opt_pkg

        cfg = PLANS[self.name]
        skipped = {m.split(": ")[0] for m in self.skipped}
        tasks = [t.name for t in self.tasks]
        opts = [o for o in (cfg.optimizers or opt_pkg.available()) if o not in skipped]
        parts = ["quadatt leaderboard", f"--plan {self.name}"]
        if tasks != list(cfg.tasks or T.TASKS):
            parts.append("--tasks " + ",".join(tasks))
        if self.optimizers != opts:
            parts.append("--optimizers " + ",".join(self.optimizers))
        parts += [f"--{k} {v}" for k, v, d in (("runs", self.runs, cfg.runs),
                                                ("budget", self.budget, cfg.budget),
                                                ("seed", self.seed, 0)) if v != d]
        return " ".join(parts)

    def time_model(self, log=None) -> TimeModel:
        return time_model(self.tasks, self.optimizers, log=log)

    @property
    def estimate_s(self) -> float:
        """Seconds on ``workers`` idle cores, from this machine's :func:`time_model`."""
        return estimate_wall(self.time_model().jobs_s(self.cells), self.workers)

    def over_target(self) -> bool:
        return self.time_target_s is not None and self.estimate_s > self.time_target_s

    def describe(self) -> list[str]:
        lines = [self.label,
                 f"plan {self.name!r}, seed {self.seed}: {len(self.tasks)} tasks x "
                 f"{len(self.optimizers)} optimizers x {self.runs} runs = {len(self.cells)} "
                 f"cells, budget {self.budget}; estimated {self.estimate_s / 60:.1f} min on "
                 f"{self.workers} worker(s)"
                 + (f" (target {self.time_target_s / 60:.0f} min)" if self.time_target_s else "")]
        if self.over_target():
            lines.append(f"warning: the estimate exceeds the plan's target of "
                         f"{self.time_target_s / 60:.0f} min on {self.workers} worker(s); the "
                         f"plan stays as defined")
        lines += [f"not in this plan: {m}" for m in self.excluded]
        lines += [f"not installed: {m}" for m in self.skipped]
        return lines

    def counts(self) -> list[tuple[str, str, int, float]]:
        """(task, optimizer, cells, estimated seconds of one run) in plan order."""
        model = self.time_model()
        out: dict[tuple[str, str], list] = {}
        for c in self.cells:
            row = out.setdefault((c.task.name, c.optimizer), [0, model.cell_s(c)])
            row[0] += 1
        return [(t, o, n, s) for (t, o), (n, s) in out.items()]


# ------------------------------------------------------------------------------------------------
def installed_optimizers(names=None) -> tuple[list[str], list[str]]:
    """(names whose dependencies import, ``name: reason`` of the others), of ``names``
    (default: every available optimizer)."""
    import optimizers

    ok, missing = [], []
    for name in optimizers.available() if names is None else names:
        try:
            optimizers.make(name, dim=2, budget=1, seed=0).close()
            ok.append(name)
        except ImportError as exc:
            missing.append(f"{name}: {exc}")
        except Exception:  # installed but broken: its runs are stored as failed, with the error
            ok.append(name)
    return ok, missing


def optimizer_params(name: str) -> str:
    """The optimizer's identity in the cell hash (``optimizers.identity``: factory and
    defaults; a plug-in's module, attribute, distribution version and file hash too)."""
    import optimizers

    return json.dumps(optimizers.identity(name), sort_keys=True, default=repr)


# ------------------------------------------------------------------------------------------------
# the time model: measured here, once per process
# ------------------------------------------------------------------------------------------------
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

    def lane_s(self, task: T.TaskSpec, episodes: int | None = None) -> float:
        """Seconds per episode in a lanes call of ``episodes`` episodes (None: a large call),
        which runs as groups of at most LANES."""
        if self.call_s is None or episodes is None:
            return self.episode_s[task.hash]
        from quad_att_env.kernel import LANES

        groups = -(-max(1, episodes) // LANES)
        return self.episode_s[task.hash] + self.call_s[task.hash] * groups / max(1, episodes)

    def run_s(self, task: T.TaskSpec, optimizer: str, budget: int, lanes: bool = True,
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

        from . import lockstep as L

        ask = L.ask_episodes(cell.optimizer, cell.task)
        lanes = ask >= LANES_MIN or (self.lockstep and L.grouped(cell))
        return self.run_s(cell.task, cell.optimizer, cell.budget, lanes, ask * together)

    def job_s(self, job) -> float:
        """Seconds of one Executor job: a cell, or a lockstep group (its cells' sum, each
        priced with the group's asks sharing a call)."""
        from . import lockstep as L

        if isinstance(job, L.Group):
            return sum(self.cell_s(c, len(job.cells)) for c in job.cells)
        return self.cell_s(job)

    def jobs_s(self, cells) -> list[float]:
        """Seconds of each Executor job the cells run as."""
        from . import lockstep as L

        return [self.job_s(j) for j in (L.jobs(cells) if self.lockstep else cells)]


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


def make_cells(tasks, opt_names, runs, budget, seed) -> list[Cell]:
    import quad_att_env

    cells = []
    for spec in tasks:
        heldout = T.heldout_scenarios(spec, seed)
        train = [T.train_scenarios(spec, seed, r) for r in range(runs)]
        T.check_disjoint(train, heldout)
        for name in opt_names:
            params = optimizer_params(name)
            for r in range(runs):
                cells.append(Cell(spec, name, params, r, budget, seed,
                                  T.optimizer_seed(spec, seed, r), train[r], heldout,
                                  quad_att_env.__version__))
    return cells


def check_args(name, tasks, optimizers, runs, budget, workers) -> PlanConfig:
    """The definition of plan ``name``, or ValueError naming the bad argument and what is
    allowed (cheap: the CLI calls it before the kernel loads)."""
    import optimizers as opt_pkg

    if name not in PLANS:
        raise ValueError(f"unknown plan {name!r}; allowed: {list(PLANS)}")
    for k, v in (("runs", runs), ("budget", budget), ("workers", workers)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise ValueError(f"{k} must be an integer >= 1, got {v!r}")
    for t in tasks or ():
        T.get_spec(t)
    for o in optimizers or ():
        try:
            opt_pkg.spec(o)  # registered, an installed plug-in, ng:<Name> or module:attr
        except ValueError as exc:   # it names the value and the registered names
            raise ValueError(f"{exc}; Nevergrad's optimizers as ng:<Name>") from None
    return PLANS[name]


def _optimizers(cfg: PlanConfig, optimizers) -> tuple[list[str], list[str]]:
    """(the plan's optimizers that can run here, ``name: reason`` of those that cannot); only
    the optimizers the plan names are built to find out (not every registered one)."""
    import optimizers as opt_pkg

    if optimizers:
        installed, missing = installed_optimizers(optimizers)
        bad = [o for o in optimizers if o not in installed]
        if bad:
            raise ValueError(f"optimizer(s) {bad} cannot run here (missing dependency): "
                             f"{missing}; registered: {opt_pkg.available()}")
        return list(dict.fromkeys(optimizers)), []
    wanted = cfg.optimizers or opt_pkg.available()
    unknown = [o for o in wanted if o not in opt_pkg.available()]
    installed, missing = installed_optimizers([o for o in wanted if o not in unknown])
    return ([o for o in wanted if o in installed],
            missing + [f"{o}: not registered" for o in unknown])


def build_plan(name: str = "default", *, tasks=None, optimizers=None, runs=None, budget=None,
               seed: int = 0, workers: int = 2) -> Plan:
    """The cells of plan ``name`` (a fixed definition: nothing here depends on the machine);
    explicit ``tasks``/``optimizers`` replace the plan's, ``runs``/``budget`` override its.
    ``workers`` only sets the cores the printed estimate assumes."""
    cfg = check_args(name, tasks, optimizers, runs, budget, workers)
    runs = runs or cfg.runs
    budget = budget or cfg.budget
    opt_names, skipped = _optimizers(cfg, optimizers)
    task_names = list(dict.fromkeys(tasks)) if tasks else list(cfg.tasks or T.TASKS)
    specs = [T.get_spec(t) for t in task_names]
    if cfg.horizon is not None:
        specs = [s.with_horizon(cfg.horizon) for s in specs]
    # the definition's exclusions, where its own lists are used (explicit lists replace them)
    excluded = [f"{n}: {why}" for n, why in cfg.excluded
                if not (tasks if n in T.TASKS else optimizers)]
    cells = make_cells(specs, opt_names, runs, budget, seed)
    return Plan(name, seed, runs, budget, workers, specs, opt_names, cells, cfg.label,
                excluded, skipped, cfg.time_target_s)


def pending(cells, done_ids: set[str], seconds=None) -> list[Cell]:
    """The plan minus the finished cells, longest first by ``seconds(cell)`` (default: the
    episodes it simulates), so the slow ones do not start last."""
    if seconds is None:
        def seconds(c):
            return sum(c.episodes) * c.task.horizon
    return sorted((c for c in cells if c.id not in done_ids), key=lambda c: -seconds(c))
