"""Plans: the cells (task x optimizer x run, with their seeds) of ``quick``, ``default``, ``full``.

A cell's identity (:attr:`Cell.id`) hashes everything that decides its result: the task spec,
the optimizer name and registered parameters, the budget, the training and held-out scenarios,
the optimizer's seed and the project version. A rerun builds the same plan and drops the cells
the store already holds (:func:`pending`).

Time targets. Each plan has a wall-time target on ``workers`` cores; :func:`build_plan`
estimates every cell from the measured cost of one episode (:data:`EPISODE_S`, 10 s horizon)
plus a per-evaluation overhead of slow optimizers (:data:`OVERHEAD_S`), and, if the plan does
not fit, first moves too-slow optimizers and then the last tasks (in :data:`tasks.TASKS`
priority order) to ``full``, never cutting runs or budget. Every move is written in
``Plan.moved`` (printed and put in leaderboard.md).
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

import numpy as np

from . import tasks as T

#: Seconds of one 10 s episode (RK4 at 1 ms) on one core of this 2-core machine, measured with
#: ``quadatt tune`` style runs at budget 2000 (10.5-11.8 s per 2000 episodes, 2026-12-16).
EPISODE_S = 0.0055
#: Extra seconds per evaluation of optimizers whose own update dominates (SB3 gradient steps);
#: measured at budget 300 on 2 s episodes (see docs/leaderboard.md). Other names are probed
#: (:func:`probe_overhead`) when a plan with a time target is built.
OVERHEAD_S = {"ppo": 0.010, "sac": 0.008, "td3": 0.008}
PROBE_EVALS = 64
PROBE_WARMUP = 8  # evaluations of the uncounted warm-up run of a probe
#: An optimizer whose run takes more than this many times the plan's median run is "too slow".
SLOW_FACTOR = 1.5
HELDOUT_SCORES = 9  # ~8 anytime points + the final score (fewer when the incumbent is unchanged)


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


PLANS = {
    "quick": PlanConfig("quick", ("paper-step", "robust"), ("random", "cmaes", "afoa", "de"),
                        runs=3, budget=60, horizon=2.0, time_target_s=60.0,
                        label="QUICK plan (smoke test): 2 s horizons, budget 60, 3 runs, "
                              "4 optimizers; not comparable to the default plan"),
    "default": PlanConfig("default", None, None, runs=10, budget=2000, horizon=None,
                          time_target_s=1800.0,
                          label="default plan: 10 s horizons (as printed), budget 2000 "
                                "evaluations (G_s 20 x T_max 100), 10 paired runs"),
    "full": PlanConfig("full", None, None, runs=10, budget=2000, horizon=None, time_target_s=None,
                       label="full plan: every task and every installed optimizer, budget 2000, "
                             "10 paired runs"),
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
    est_s: float

    @property
    def id(self) -> str:
        return T.digest({"task": self.task.hash, "optimizer": self.optimizer,
                         "params": self.params, "budget": self.budget,
                         "train": self.train.to_json(), "heldout": self.heldout.to_json(),
                         "optimizer_seed": self.optimizer_seed, "version": self.version})


@dataclass
class Plan:
    name: str
    seed: int
    runs: int
    budget: int
    workers: int
    tasks: list[T.TaskSpec]
    optimizers: list[str]
    cells: list[Cell]
    label: str
    moved: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)   # not installed
    time_target_s: float | None = None

    @property
    def estimate_s(self) -> float:
        return estimate_wall(self.cells, self.workers)

    def heldout(self, task: T.TaskSpec) -> T.Scenarios:
        return T.heldout_scenarios(task, self.seed)

    def describe(self) -> list[str]:
        lines = [self.label,
                 f"plan {self.name!r}, seed {self.seed}: {len(self.tasks)} tasks x "
                 f"{len(self.optimizers)} optimizers x {self.runs} runs = {len(self.cells)} "
                 f"cells, budget {self.budget}; estimated {self.estimate_s / 60:.1f} min on "
                 f"{self.workers} worker(s)"
                 + (f" (target {self.time_target_s / 60:.0f} min)" if self.time_target_s else "")]
        lines += [f"moved to full: {m}" for m in self.moved]
        lines += [f"not installed: {m}" for m in self.skipped]
        return lines


# ------------------------------------------------------------------------------------------------
def installed_optimizers() -> tuple[list[str], list[str]]:
    """(names whose dependencies import, ``name: reason`` of the others)."""
    import optimizers

    ok, missing = [], []
    for name in optimizers.available():
        try:
            optimizers.make(name, dim=2, budget=1, seed=0).close()
            ok.append(name)
        except ImportError as exc:
            missing.append(f"{name}: {exc}")
        except Exception:  # installed but broken: its runs are stored as failed, with the error
            ok.append(name)
    return ok, missing


def optimizer_params(name: str) -> str:
    from optimizers import registry

    s = registry.spec(name)
    f = s.factory
    return json.dumps({"factory": f"{f.__module__}.{getattr(f, '__qualname__', repr(f))}",
                       "defaults": s.defaults}, sort_keys=True, default=repr)


_PROBED: dict[str, float] = {}


def probe_overhead(name: str, dim: int = 12) -> float:
    """Seconds per evaluation of the optimizer's own ask + tell, from a short run on a
    trivial objective (so a new, slow peer such as a model-based search is moved to ``full``
    like the RL baselines). Cached per process; the table :data:`OVERHEAD_S` wins.

    A first, tiny run pays the one-off costs (lazy imports such as pycma's, first-call set-up)
    and is not counted; the measured run is timed in process CPU time, so other load on a
    shared machine does not make a fast optimizer look slow."""
    import optimizers

    if name in OVERHEAD_S:
        return OVERHEAD_S[name]
    if name not in _PROBED:
        try:
            for budget in (PROBE_WARMUP, PROBE_EVALS):   # warm-up, then the measured run
                rng = np.random.default_rng(0)
                opt = optimizers.make(name, dim=dim, budget=budget, seed=0)
                t0 = time.process_time()
                try:
                    while not opt.stop():
                        U = opt.ask()
                        opt.tell(U, rng.random(U.shape[0]))
                finally:
                    opt.close()
            _PROBED[name] = (time.process_time() - t0) / PROBE_EVALS
        except Exception:  # a broken optimizer fails in its runs, with its error stored
            _PROBED[name] = 0.0
    return _PROBED[name]


def estimate_run(task: T.TaskSpec, optimizer: str, budget: int, probe: bool = False) -> float:
    """Estimated seconds of one run on one core (training + held-out scoring)."""
    ep = EPISODE_S * task.horizon / 10.0
    heldout_eps = HELDOUT_SCORES * task.heldout_gusts * max(1, task.heldout_inertia)
    over = probe_overhead(optimizer) if probe else OVERHEAD_S.get(optimizer,
                                                                  _PROBED.get(optimizer, 0.0))
    return budget * (task.episodes_per_eval * ep + over) + heldout_eps * ep


def estimate_wall(cells, workers: int) -> float:
    """Longest-first greedy schedule of the cells on ``workers`` cores (seconds)."""
    loads = [0.0] * max(1, workers)
    for c in sorted(cells, key=lambda c: -c.est_s):
        i = loads.index(min(loads))
        loads[i] += c.est_s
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
            est = estimate_run(spec, name, budget)
            for r in range(runs):
                cells.append(Cell(spec, name, params, r, budget, seed,
                                  T.optimizer_seed(spec, seed, r), train[r], heldout,
                                  quad_att_env.__version__, est))
    return cells


def build_plan(name: str = "default", *, tasks=None, optimizers=None, runs=None, budget=None,
               seed: int = 0, workers: int = 2) -> Plan:
    """The cells of plan ``name``; explicit ``tasks``/``optimizers`` are taken as given (no
    moves), ``runs``/``budget`` override the plan's."""
    import optimizers as opt_pkg

    if name not in PLANS:
        raise ValueError(f"unknown plan {name!r}; allowed: {list(PLANS)}")
    cfg = PLANS[name]
    for k, v in (("runs", runs), ("budget", budget), ("workers", workers)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise ValueError(f"{k} must be an integer >= 1, got {v!r}")
    for t in tasks or ():
        T.get_spec(t)
    for o in optimizers or ():
        if o not in opt_pkg.available():
            raise ValueError(f"unknown optimizer {o!r}; allowed: {opt_pkg.available()}")
    runs = runs or cfg.runs
    budget = budget or cfg.budget
    installed, missing = installed_optimizers()
    skipped = []
    if optimizers:
        bad = [o for o in optimizers if o not in installed]
        if bad:
            raise ValueError(f"optimizer(s) {bad} cannot run here (missing dependency): "
                             f"{missing}; allowed: {installed}")
        opt_names = list(dict.fromkeys(optimizers))
    else:
        wanted = cfg.optimizers or opt_pkg.available()
        opt_names = [o for o in wanted if o in installed]
        skipped = [m for m in missing if m.split(":")[0] in wanted]
    task_names = list(dict.fromkeys(tasks)) if tasks else list(cfg.tasks or T.TASKS)
    specs = [T.get_spec(t) for t in task_names]
    if cfg.horizon is not None:
        specs = [s.with_horizon(cfg.horizon) for s in specs]
    moved: list[str] = []
    target = cfg.time_target_s

    def wall(sp, on):
        return estimate_wall([_Est(estimate_run(s, o, budget, probe=True)) for s in sp
                              for o in on for _ in range(runs)], workers)

    if target is not None and not optimizers and wall(specs, opt_names) > target:
        per = {o: sum(estimate_run(s, o, budget, probe=True) for s in specs) for o in opt_names}
        med = sorted(per.values())[len(per) // 2]
        for o in [o for o in opt_names if per[o] > SLOW_FACTOR * med]:
            opt_names.remove(o)
            moved.append(f"optimizer {o} (a run takes ~{per[o] / len(specs):.0f} s, "
                         f"> {SLOW_FACTOR}x the median {med / len(specs):.0f} s)")
    if target is not None and not tasks:
        while len(specs) > 1 and wall(specs, opt_names) > target:
            s = specs.pop()
            with_it = wall(specs + [s], opt_names) / 60
            moved.append(f"task {s.name} (the plan would take {with_it:.0f} min with it on "
                         f"{workers} workers, target {target / 60:.0f} min; runs stay at {runs}, "
                         f"budget at {budget})")
    cells = make_cells(specs, opt_names, runs, budget, seed)
    return Plan(name, seed, runs, budget, workers, specs, opt_names, cells, cfg.label,
                moved, skipped, target)


@dataclass(frozen=True)
class _Est:
    est_s: float


def pending(cells, done_ids: set[str]) -> list[Cell]:
    """The plan minus the finished cells, longest first (RL and multi-scenario tasks)."""
    return sorted((c for c in cells if c.id not in done_ids), key=lambda c: -c.est_s)
