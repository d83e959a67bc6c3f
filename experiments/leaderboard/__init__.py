"""The leaderboard: plan -> cells run by the runtime's coordinator -> store -> stats -> report.

``tasks`` (task specs, scenario banks, objectives), ``plan`` (cells and the quick / default /
full plans: data), ``timemodel`` (what a cell costs here, measured), ``cell`` (what a worker
does with one cell), ``lockstep`` (cells shaped into jobs: groups of one-point asks), ``pipeline``
(:func:`run` and :func:`collect`: the plan as the coordinator's stages), ``stats``
(scipy.stats, paired), ``analysis`` and ``report`` (computed once, written as CSV, markdown,
figures), ``agents`` (``evaluate-agent``), ``cli`` (the two subcommands, thin). Where jobs run
and how results are kept is :mod:`experiments.runtime` (executor, coordinator, store). A rerun
is the same plan minus the cells the store holds.
"""
from experiments.runtime.executor import Executor
from experiments.runtime.store import Store

from .pipeline import Results, collect, ensure_refs, run
from .plan import build_plan

__all__ = ["Executor", "Results", "Store", "build_plan", "collect", "ensure_refs", "run"]
