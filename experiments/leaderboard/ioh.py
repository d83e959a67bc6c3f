"""The leaderboard's tasks as IOHexperimenter problems (optional extra ``ioh``).

:func:`task_problem` wraps one run of a task -- its training scenarios, the objective every
leaderboard optimizer of that run meets -- as a subclass of ``ioh.problem.RealSingleObjective``
(IOH's documented way to define a problem in Python), so any IOH-compatible algorithm can run
it and IOH's own loggers (``ioh.logger.Analyzer``) record it:

* variables: the 12 gains in the unit cube ``[0, 1]^12`` (``coordinates="unit"``, the
  leaderboard's search space, mapped by the task's ``Space``: geometric on the log-scaled
  gains) or the gains themselves within the task's bounds (``coordinates="gains"``);
* objective: the run's training cost (``tasks.Objective`` on ``train_scenarios(spec,
  plan_seed, run)``), minimised; the optimum is unknown (IOH's default: y = inf);
* meta data: name ``quadatt-<task>``, id :func:`function_id` (stable: from the task spec's
  hash, the same id the export writes), instance ``run + 1`` (runs differ by their training
  gusts, as IOH instances differ by their transformation);
* ``problem.heldout(x)``: the held-out cost of ``x`` (the task's held-out bank), the
  leaderboard's score; ``problem.run_info`` the scenarios and seeds, and
  :func:`attach_analyzer` an Analyzer that records them as experiment/run attributes.

The core task is the one kernel of every other path, so a gain vector costs here what it
costs on the leaderboard (tested).
"""
from __future__ import annotations

import json
from functools import lru_cache

import numpy as np

from . import specs

__all__ = ["task_problem", "attach_analyzer", "function_id"]

_EXTRA = "the IOH wrapper needs the ioh package: pip install 'quad-att-env[ioh]'"


def function_id(spec: specs.TaskSpec, heldout: bool = False) -> int:
    """Stable IOH function id of a task spec: 1..30000 from its hash (held-out scores of the
    export: the same + 30000), so ids agree across exports and with :func:`task_problem`."""
    base = 1 + int(spec.hash, 16) % 30000
    return base + 30000 if heldout else base


def task_attributes(spec: specs.TaskSpec) -> dict:
    """The spec as scalar IOH experiment attributes (ioh 0.4's Analyzer writes attribute
    strings into its JSON unescaped, so no JSON-with-quotes goes there)."""
    return {"task": spec.name, "task_hash": spec.hash, "horizon": spec.horizon,
            "train_gusts": spec.train_gusts, "train_inertia": spec.train_inertia,
            "heldout_gusts": spec.heldout_gusts, "heldout_inertia": spec.heldout_inertia}


def _ioh():
    try:
        import ioh
    except ImportError:
        raise ImportError(_EXTRA) from None
    return ioh


@lru_cache(maxsize=1)
def _problem_class():
    ioh = _ioh()

    class TaskProblem(ioh.problem.RealSingleObjective):
        """One run of a leaderboard task as an IOH problem; see the module docstring."""

        def __init__(self, spec, plan_seed, run, coordinates):
            self.spec, self.plan_seed, self.run = spec, plan_seed, run
            self.coordinates = coordinates
            self.train_scenarios = specs.train_scenarios(spec, plan_seed, run)
            self.objective = specs.Objective(spec, self.train_scenarios)
            self._heldout = None
            sp = self.objective.space
            lo, hi = ((np.zeros(sp.dim), np.ones(sp.dim)) if coordinates == "unit"
                      else (sp.lower, sp.upper))
            bounds = ioh.iohcpp.RealBounds(list(map(float, lo)), list(map(float, hi)))
            super().__init__(f"quadatt-{spec.name}", sp.dim, run + 1, True, bounds)
            # ioh 0.4.2's constructor keeps only the first entry of each bound: set them again
            self.bounds.lb = np.array(lo, dtype=float)
            self.bounds.ub = np.array(hi, dtype=float)
            self.set_id(function_id(spec))

        def gains(self, x) -> np.ndarray:
            """The gain vector(s) of ``x`` (this problem's coordinates)."""
            x = np.asarray(x, dtype=float)
            return self.objective.from_unit(x) if self.coordinates == "unit" else x

        def evaluate(self, x):
            return float(self.objective(self.gains(np.asarray(x, dtype=float)[None]))[0])

        def heldout(self, x) -> float:
            """Held-out cost of ``x`` on the task's held-out bank (the leaderboard's score)."""
            if self._heldout is None:
                self._heldout = specs.Objective(self.spec, specs.heldout_scenarios(self.spec,
                                                                           self.plan_seed))
            return float(self._heldout(self.gains(np.asarray(x, dtype=float)[None]))[0])

        @property
        def run_info(self) -> dict:
            sc = self.train_scenarios
            return {"task": self.spec.name, "task_hash": self.spec.hash,
                    "task_spec": json.dumps(self.spec.to_json(), sort_keys=True),
                    "plan_seed": self.plan_seed, "run": self.run,
                    "coordinates": self.coordinates, "train_seeds": list(sc.gusts),
                    "train_inertia": None if sc.inertia is None else [list(v) for v in
                                                                      sc.inertia]}

    return TaskProblem


def task_problem(task: str | specs.TaskSpec, run: int = 0, plan_seed: int = 0, *,
                 horizon: float | None = None, coordinates: str = "unit"):
    """Run ``run`` of the leaderboard task ``task`` (a name of :data:`tasks.TASKS` or a
    :class:`~.tasks.TaskSpec`) as an ``ioh.problem.RealSingleObjective``; ``horizon`` overrides
    the task's (the quick plan's 2 s, say). ValueError for bad input."""
    spec = specs.get_spec(task) if isinstance(task, str) else task
    if not isinstance(spec, specs.TaskSpec):
        raise ValueError(f"task must be a task name {list(specs.TASKS)} or a TaskSpec, got "
                         f"{task!r}")
    if isinstance(run, bool) or not isinstance(run, (int, np.integer)) or run < 0:
        raise ValueError(f"run must be an int >= 0, got {run!r}")
    if coordinates not in ("unit", "gains"):
        raise ValueError(f"coordinates must be 'unit' or 'gains', got {coordinates!r}")
    if horizon is not None:
        if not (isinstance(horizon, (int, float)) and horizon > 0):
            raise ValueError(f"horizon must be a number > 0 (seconds), got {horizon!r}")
        spec = spec.with_horizon(horizon)
    return _problem_class()(spec, int(plan_seed), int(run), coordinates)


def attach_analyzer(problem, root: str, algorithm_name: str, *, folder_name: str = "ioh_data",
                    algorithm_info: str = ""):
    """An ``ioh.logger.Analyzer`` writing to ``root/folder_name``, attached to ``problem``,
    with the task spec (:func:`task_attributes`) and the run's scenarios as experiment
    attributes (the training gust seeds space-separated, the inertia scales as ``"a b c; ..."``,
    plain strings that readers do not evaluate into lists) and the run index
    and plan seed as run attributes; one Analyzer per problem (the scenarios are the run's).
    Close it (``logger.close()``) after ``problem.reset()``."""
    ioh = _ioh()
    log = ioh.logger.Analyzer(root=str(root), folder_name=folder_name,
                              algorithm_name=algorithm_name, algorithm_info=algorithm_info)
    info = problem.run_info
    for k, v in {**task_attributes(problem.spec), "coordinates": info["coordinates"],
                 "train_seeds": " ".join(map(str, info["train_seeds"])),
                 "train_inertia_scales": "none" if info["train_inertia"] is None else "; ".join(
                     " ".join(map(repr, v)) for v in info["train_inertia"])}.items():
        log.add_experiment_attribute(k, str(v))
    log.add_run_attributes(problem, ["run", "plan_seed"])
    problem.attach_logger(log)
    return log
