"""The ``plan`` rows of ``quadatt bench``: ``quadatt leaderboard --plan quick`` cold and warm.

Each run is a fresh process (``python -m experiments.cli leaderboard --plan quick`` with a new
store and report directory) whose output :func:`experiments.bench.watch.watch` timestamps
line by line. *Cold*: an empty ``NUMBA_CACHE_DIR``, i.e. a fresh install's first run, compile
included. *Warm*: the next run on the cache the cold run left. The runs alternate cold, warm,
cold, warm (``PAIRS_QUICK`` pairs with ``--quick``, else ``PAIRS``), each pair on its own cache,
and the rows are medians over the pairs (static rows: measured their own way, in fresh
processes):

* wall time of the cold run (limit 60 s on 2 cores); baseline: the warm run's; ratio cold/warm;
* seconds to the cold run's first output (limit 2 s);
* the cold run's longest silence, the start and the end counted as output (limit 15 s);
* the warm run's longest silence (limit 15 s);
* CPU seconds of the cold run's processes (no limit: a figure other load does not inflate);
  baseline: the warm run's; ratio cold/warm.

A run that fails (non-zero exit) makes the set-up raise: the rows are not made of it.
"""
from __future__ import annotations

import functools
import statistics
import sys
import tempfile

from .timer import Case, Static
from .watch import watch

COLD_LIMIT_S = 60.0
FIRST_OUTPUT_LIMIT_S = 2.0
SILENCE_LIMIT_S = 15.0
PAIRS = 3
PAIRS_QUICK = 1
TIMEOUT_S = 900.0  # a hung run fails the set-up instead of the bench


def quick_plan_run(cache_dir: str, work_dir: str, extra=()):
    """One ``quadatt leaderboard --plan quick`` (then ``extra``) in a fresh process on numba
    cache ``cache_dir``, its store and report in ``work_dir`` (a :class:`~.watch.Watched`)."""
    cmd = [sys.executable, "-m", "experiments.cli", "leaderboard", "--plan", "quick",
           "--store", f"{work_dir}/lb.db", "--out", f"{work_dir}/report", *extra]
    got = watch(cmd, env={"NUMBA_CACHE_DIR": cache_dir}, timeout=TIMEOUT_S)
    if got.returncode != 0:
        tail = "\n".join(line for _, line in got.lines[-5:])
        raise RuntimeError(f"{' '.join(cmd)} exited with {got.returncode}:\n{tail}")
    return got


def plan_cases(quick: bool = False, run=quick_plan_run) -> list[Case]:
    """The rows of the module docstring (``run(cache_dir, work_dir)``: one run, replaced by the
    tests)."""
    pairs = PAIRS_QUICK if quick else PAIRS

    @functools.cache
    def runs() -> dict[str, list]:
        """The cold and warm runs, alternating, measured once for every row (the first row's
        set-up runs them)."""
        got = {"cold": [], "warm": []}
        for _ in range(pairs):
            with tempfile.TemporaryDirectory(prefix="quadatt-bench-") as tmp:
                for side in ("cold", "warm"):
                    got[side].append(run(f"{tmp}/numba", f"{tmp}/{side}"))
        return got

    def median(side, attr):
        return statistics.median(getattr(w, attr) for w in runs()[side])

    def cold_vs_warm(attr):
        """``attr`` of the cold runs; baseline: the warm runs'; ratio: the pairs' cold/warm."""
        def setup():
            got = runs()
            ratio = statistics.median(getattr(c, attr) / getattr(w, attr)
                                      for c, w in zip(got["cold"], got["warm"]))
            return Static(median("cold", attr), median("warm", attr), ratio)
        return setup

    def figure(side, attr):
        return lambda: Static(median(side, attr))

    return [
        Case("plan_quick_cold", "quick plan, cold (empty numba cache), wall time; baseline: warm",
             "s", cold_vs_warm("wall_s"), kind="static", limit=COLD_LIMIT_S),
        Case("plan_quick_first_output", "quick plan, cold: first output after", "s",
             figure("cold", "first_s"), kind="static", limit=FIRST_OUTPUT_LIMIT_S),
        Case("plan_quick_cold_silence", "quick plan, cold: longest silence", "s",
             figure("cold", "silence_s"), kind="static", limit=SILENCE_LIMIT_S),
        Case("plan_quick_warm_silence", "quick plan, warm: longest silence", "s",
             figure("warm", "silence_s"), kind="static", limit=SILENCE_LIMIT_S),
        Case("plan_quick_cold_cpu", "quick plan, cold: CPU time of its processes; baseline: "
             "warm", "s", cold_vs_warm("cpu_s"), kind="static"),
    ]
