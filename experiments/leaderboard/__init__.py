"""The leaderboard pipeline (issue 12): plan -> engine -> store -> stats -> report.

``tasks`` (task specs, scenario banks, objectives), ``plan`` (cells and the quick / default /
full plans, the time model), ``engine`` (what a worker does; the :class:`Executor`: serial,
process pool, Dask; workers return results), the store (SQLite, the one writer and the only
SQL: :mod:`experiments.runtime.store`), ``pipeline`` (:func:`run` and :func:`collect`, the
coordinator as a library), ``stats`` (scipy.stats, paired), ``report`` (CSV, markdown,
figures), ``agents`` (``evaluate-agent``), ``cli`` (the two subcommands, thin).
A rerun is the same plan minus the cells the store holds.
"""
from experiments.runtime.store import Store

from .engine import Executor
from .pipeline import Results, collect, ensure_refs, run
from .plan import build_plan

__all__ = ["Executor", "Results", "Store", "build_plan", "collect", "ensure_refs", "run"]
