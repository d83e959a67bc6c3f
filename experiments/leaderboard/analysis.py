"""The statistics of one leaderboard task, computed once into a frozen :class:`TaskStats`.

:func:`task_stats` is the only place that calls :mod:`.stats` for the report: the markdown,
summary.csv and every figure (:mod:`.figures`) read the value it returns and compute nothing
(the split of rliable's ``metrics`` and ``plot_utils``). Runs are paired (run ``r`` of every
optimizer saw the same training scenarios; every run is scored on the same held-out bank), so
the comparisons use the (run x optimizer) table of held-out costs of the runs every optimizer
finished (:func:`.stats.paired_table`).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from . import stats as S
from .tasks import TaskSpec


def _frozen(x, dtype=float) -> np.ndarray:
    a = np.array(x, dtype=dtype)
    a.setflags(write=False)
    return a


def targets_for(done, paper) -> list[tuple[str, float]]:
    """Targets stated in the report: paper held-out x (1, 0.1), best final x (10, 2)."""
    best = min(r["final_cost"] for r in done)
    t = []
    if paper is not None:
        t += [("paper x1", paper), ("paper x0.1", 0.1 * paper)]
    t += [("best x10", 10 * best), ("best x2", 2 * best)]
    return t


def eval_grid(budget: int, n: int = 60) -> np.ndarray:
    """Log-spaced evaluation counts 1..budget at which the best-so-far curves are read."""
    return np.unique(np.round(np.geomspace(1, budget, n)).astype(int))


@dataclass(frozen=True)
class PairTest:
    """Paired Wilcoxon signed-rank test of ``a`` vs ``b`` (:func:`.stats.wilcoxon_pairs`)."""

    a: str
    b: str
    statistic: float
    p: float
    p_holm: float           # Holm-adjusted over every pair of the task
    rank_biserial: float    # matched-pairs effect; negative: a lower than b
    median_diff: float      # median of a - b over the paired runs


@dataclass(frozen=True)
class Curves:
    """Anytime curves of one optimizer's done runs (rows: runs, in store order)."""

    best: np.ndarray        # (runs, grid) best-so-far training cost at ``TaskStats.grid``
    heldout_x: np.ndarray   # evaluation counts of the held-out checkpoints (first run's)
    heldout: np.ndarray     # (runs, checkpoints) held-out cost of the incumbent
    ecdf: tuple[np.ndarray, np.ndarray, np.ndarray]  # share of (run, target) reached, low, high


@dataclass(frozen=True)
class OptimizerStats:
    """One optimizer on one task: a summary.csv row, its targets, its gap, its curves.

    The value fields are None when the optimizer has no done run (only failed ones).
    """

    optimizer: str
    runs: int                        # done runs
    failed: int
    final: np.ndarray                # final training cost per done run
    heldout: np.ndarray              # held-out cost per done run
    median_final: float | None = None
    iqr_final: float | None = None
    median_heldout: float | None = None
    iqr_heldout: float | None = None
    iqm_heldout: float | None = None
    iqm_ci: tuple[float, float] | None = None    # 95% percentile bootstrap of the IQM
    mean_rank: float | None = None               # in the paired table (None: not in it)
    success_rate: float | None = None            # share of runs below the paper gains
    median_wall_s: float | None = None
    median_episodes: float | None = None
    to_target: tuple[tuple[float, float | None], ...] = ()  # per target: share, median evals
    gap: float | None = None                     # median over runs of held-out / final
    best_gains: tuple[float, ...] | None = None  # gains of the run with the lowest held-out
    curves: Curves | None = None


@dataclass(frozen=True)
class TaskStats:
    """Everything the report says about one task."""

    spec: TaskSpec
    paper: float | None                     # held-out cost of the paper's gains
    optimizers: tuple[OptimizerStats, ...]  # every optimizer with a row, by name
    names: tuple[str, ...]                  # columns of the paired table (done optimizers)
    runs: tuple[int, ...]                   # rows of the paired table (runs all finished)
    M: np.ndarray                           # (runs, names) held-out costs
    ranks: np.ndarray | None                # mean rank per column (None: no paired run)
    poi: np.ndarray                         # (k, k) P(row run < column run); nan diagonal
    friedman: tuple[float, float] | None    # (chi^2, p); None below 3 optimizers
    cd: float | None                        # Nemenyi CD; None below 2 runs or 2 optimizers
    groups: tuple[tuple[str, ...], ...]     # CD groups with no significant difference
    pairs: tuple[PairTest, ...]             # every pair, Holm over the task
    targets: tuple[tuple[str, float], ...]  # (label, cost) of the evaluations-to-target table
    grid: np.ndarray | None                 # evaluation counts of the best-so-far curves

    @property
    def task(self) -> str:
        return self.spec.name

    @property
    def compared(self) -> bool:
        """At least 2 paired runs and 2 optimizers: the tests were run."""
        return self.cd is not None

    @property
    def done(self) -> tuple[OptimizerStats, ...]:
        return tuple(o for o in self.optimizers if o.runs)


# ------------------------------------------------------------------------------------------------
def _comparison(names, M) -> dict:
    """Ranks, P(improvement) and, with 2 runs and 2 optimizers, the tests of a paired table."""
    k, n = len(names), M.shape[0]
    poi = np.full((k, k), np.nan)
    if n:
        for i in range(k):
            for j in range(k):
                if i != j:
                    poi[i, j] = S.prob_improvement(M[:, i], M[:, j])
    out = {"ranks": _frozen(S.mean_ranks(M)) if M.size else None, "poi": _frozen(poi),
           "friedman": None, "cd": None, "groups": (), "pairs": ()}
    if n >= 2 and k >= 2:
        cd = S.nemenyi_cd(k, n)
        out.update(friedman=S.friedman(M), cd=cd,
                   groups=tuple(tuple(g) for g in S.cd_groups(names, out["ranks"], cd)),
                   pairs=tuple(PairTest(**w) for w in S.wilcoxon_pairs(names, M)))
    return out


def _curves(d, grid, targets) -> Curves:
    best = np.array([S.best_so_far(r["history"], grid) for r in d])        # (runs, grid)
    reached = best[:, None, :] <= np.array([v for _, v in targets])[None, :, None]
    m, lo, hi = S.ecdf_band(reached, seed=0)
    return Curves(best=_frozen(best),
                  heldout_x=_frozen([p[0] for p in d[0]["heldout_curve"]], None),
                  heldout=_frozen([[p[1] for p in r["heldout_curve"]] for r in d]),
                  ecdf=(_frozen(m), _frozen(lo), _frozen(hi)))


def _to_target(d, targets) -> tuple[tuple[float, float | None], ...]:
    out = []
    for _, v in targets:
        hits = [e for e in (S.evals_to_target(r["history"], v) for r in d) if e is not None]
        out.append((len(hits) / len(d), float(np.median(hits)) if hits else None))
    return tuple(out)


def optimizer_stats(opt, d, failed, paper, rank, grid, targets) -> OptimizerStats:
    """Summary, targets, gap and curves of one optimizer's done rows ``d`` (may be empty)."""
    fin = _frozen([r["final_cost"] for r in d])
    held = _frozen([r["heldout_cost"] for r in d])
    if not d:
        return OptimizerStats(opt, 0, failed, fin, held)
    best = min(d, key=lambda r: r["heldout_cost"])
    return OptimizerStats(
        opt, len(d), failed, fin, held,
        median_final=float(np.median(fin)), iqr_final=S.iqr(fin),
        median_heldout=float(np.median(held)), iqr_heldout=S.iqr(held),
        iqm_heldout=S.iqm(held), iqm_ci=S.iqm_ci(held, seed=0), mean_rank=rank,
        success_rate=None if paper is None else float(np.mean(held < paper)),
        median_wall_s=float(np.median([r["wall_s"] for r in d])),
        median_episodes=float(np.median([r["episodes_train"] + r["episodes_heldout"]
                                         for r in d])),
        to_target=_to_target(d, targets), gap=float(np.median(held / fin)),
        best_gains=tuple(float(g) for g in best["best_gains"]),
        curves=_curves(d, grid, targets))


def task_stats(spec: TaskSpec, done_rows, paper_ref: float | None,
               failed: Mapping[str, int] | None = None) -> TaskStats:
    """The statistics of one task from its done rows (store order: optimizer, run).

    ``paper_ref``: the paper gains' held-out cost (None: unknown). ``failed``: failed runs per
    optimizer; an optimizer named there without a done run gets an empty summary row.
    """
    done = list(done_rows)
    failed = dict(failed or {})
    names, runs, M = S.paired_table(done) if done else ([], [], np.zeros((0, 0)))
    cmp = _comparison(names, M)
    ranks = dict(zip(names, cmp["ranks"], strict=True)) if cmp["ranks"] is not None else {}
    targets = tuple(targets_for(done, paper_ref)) if done else ()
    grid = eval_grid(max(r["budget"] for r in done)) if done else None
    opts = tuple(
        optimizer_stats(o, [r for r in done if r["optimizer"] == o], failed.get(o, 0),
                        paper_ref, float(ranks[o]) if o in ranks else None, grid, targets)
        for o in sorted(set(failed) | {r["optimizer"] for r in done}))
    return TaskStats(spec=spec, paper=paper_ref, optimizers=opts, names=tuple(names),
                     runs=tuple(runs), M=_frozen(M), targets=targets,
                     grid=None if grid is None else _frozen(grid, None), **cmp)
