"""Statistics of the leaderboard (scipy.stats wherever it has the test).

Runs are paired: run ``r`` of every optimizer on a task saw the same training scenarios and
every run is scored on the same held-out bank, so comparisons use the (run x optimizer) table
of :func:`paired_table` (runs where every optimizer finished): ranks within a run, the Friedman
test, Nemenyi's critical difference (q from ``scipy.stats.studentized_range``) and paired
Wilcoxon signed-rank tests with Holm's correction and the matched-pairs rank-biserial effect.
"""
from __future__ import annotations

import warnings

import numpy as np
from scipy import stats as ss


def iqm(x) -> float:
    """Interquartile mean (mean of the middle 50 %, scipy's trim_mean at 25 %)."""
    return float(ss.trim_mean(np.asarray(x, dtype=float), 0.25))


def iqr(x) -> float:
    return float(ss.iqr(np.asarray(x, dtype=float)))


def iqm_ci(x, seed: int = 0, level: float = 0.95, n_resamples: int = 2000) -> tuple[float, float]:
    """Percentile bootstrap CI of the IQM (``scipy.stats.bootstrap``; nan below 2 runs)."""
    x = np.asarray(x, dtype=float)
    if x.size < 2 or np.all(x == x[0]):
        v = float(x[0]) if x.size and np.all(x == x[0]) else np.nan
        return v, v
    with warnings.catch_warnings():  # few distinct values: a degenerate (narrow) interval is fine
        warnings.simplefilter("ignore", ss.DegenerateDataWarning)
        res = ss.bootstrap((x,), lambda a, axis: ss.trim_mean(a, 0.25, axis=axis),
                           n_resamples=n_resamples, confidence_level=level, method="percentile",
                           vectorized=True, rng=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def holm(pvalues) -> np.ndarray:
    """Holm's step-down adjusted p-values (same order as given)."""
    p = np.asarray(pvalues, dtype=float)
    m = p.size
    order = np.argsort(p, kind="stable")
    adj = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adj = np.maximum.accumulate(adj)
    out = np.empty(m)
    out[order] = adj
    return out


def rank_biserial(a, b) -> float:
    """Matched-pairs rank-biserial correlation of ``d = a - b`` (Kerby 2014):
    (R+ - R-) / (R+ + R-) over the ranks of the nonzero |d|. -1: a below b in every pair."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d = d[d != 0]
    if d.size == 0:
        return 0.0
    r = ss.rankdata(np.abs(d))
    return float((r[d > 0].sum() - r[d < 0].sum()) / r.sum())


def prob_improvement(a, b) -> float:
    """P(a run of A ends below a run of B), ties counted half: Mann-Whitney U / (n m)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(ss.mannwhitneyu(b, a).statistic / (a.size * b.size))


def mean_ranks(M: np.ndarray) -> np.ndarray:
    """Mean rank of each column (1 = lowest cost) over the rows (runs), ties averaged."""
    return ss.rankdata(M, axis=1).mean(axis=0)


def friedman(M: np.ndarray) -> tuple[float, float] | None:
    """(statistic, p) of the Friedman test on a (runs, k) table; None if k < 3 or runs < 2."""
    if M.shape[1] < 3 or M.shape[0] < 2:
        return None
    if np.all(M == M[:, :1]):
        return 0.0, 1.0
    res = ss.friedmanchisquare(*M.T)
    return float(res.statistic), float(res.pvalue)


def nemenyi_cd(k: int, n: int, alpha: float = 0.05) -> float:
    """Nemenyi critical difference of mean ranks: q_alpha sqrt(k (k+1) / (6 n)),
    q_alpha = studentized range quantile (k groups, infinite df) / sqrt 2 (Demsar 2006)."""
    q = ss.studentized_range.ppf(1.0 - alpha, k, np.inf) / np.sqrt(2.0)
    return float(q * np.sqrt(k * (k + 1) / (6.0 * n)))


def cd_groups(names, ranks, cd: float) -> list[list[str]]:
    """Maximal groups of optimizers (in rank order) whose mean ranks differ by less than
    ``cd``: no significant difference inside a group (Demsar 2006). Singletons are dropped."""
    order = np.argsort(ranks, kind="stable")
    r = np.asarray(ranks, dtype=float)[order]
    groups: list[tuple[int, int]] = []
    for i in range(len(r)):
        j = i
        while j + 1 < len(r) and r[j + 1] - r[i] < cd:
            j += 1
        if j > i and not any(a <= i and j <= b for a, b in groups):
            groups.append((i, j))
    return [[names[order[t]] for t in range(a, b + 1)] for a, b in groups]


def wilcoxon_pairs(names, M: np.ndarray) -> list[dict]:
    """Paired Wilcoxon signed-rank test of every pair of columns, Holm-adjusted, with the
    matched-pairs rank-biserial effect (negative: the first optimizer is lower)."""
    rows = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            a, b = M[:, i], M[:, j]
            if np.all(a == b):
                stat, p = np.nan, 1.0
            else:
                res = ss.wilcoxon(a, b)
                stat, p = float(res.statistic), float(res.pvalue)
            rows.append({"a": names[i], "b": names[j], "statistic": stat, "p": p,
                         "rank_biserial": rank_biserial(a, b),
                         "median_diff": float(np.median(a - b))})
    if rows:
        for row, adj in zip(rows, holm([r["p"] for r in rows]), strict=True):
            row["p_holm"] = float(adj)
    return rows


def paired_table(rows: list[dict], key: str = "heldout_cost"):
    """(optimizer names, run indices, (runs, k) array) from done rows of ONE task, keeping the
    runs every optimizer finished."""
    names = sorted({r["optimizer"] for r in rows})
    by = {(r["optimizer"], r["run"]): r[key] for r in rows}
    runs = sorted({r["run"] for r in rows})
    runs = [k for k in runs if all((o, k) in by for o in names)]
    M = np.array([[by[(o, k)] for o in names] for k in runs], dtype=float).reshape(len(runs),
                                                                                  len(names))
    return names, runs, M


def best_so_far(history, grid) -> np.ndarray:
    """Best-so-far cost at each evaluation count of ``grid`` from the improvement history
    [(count, cost), ...] (nan before the first evaluation)."""
    h = np.asarray(history, dtype=float).reshape(-1, 2)
    idx = np.searchsorted(h[:, 0], np.asarray(grid, dtype=float), side="right") - 1
    return np.where(idx >= 0, h[np.clip(idx, 0, None), 1], np.nan)


def evals_to_target(history, target: float) -> int | None:
    """First evaluation count at which the best-so-far cost is <= target (None: never)."""
    for n, c in history:
        if c <= target:
            return int(n)
    return None


def ecdf_band(reached: np.ndarray, seed: int = 0, level: float = 0.95):
    """Share of (run, target) pairs reached vs evaluations, with a bootstrap band over runs.

    ``reached``: bool (runs, targets, grid). Returns (mean (grid,), low, high).
    """
    per_run = reached.mean(axis=1).astype(float)          # (runs, grid)
    mean = per_run.mean(axis=0)
    if per_run.shape[0] < 2:
        return mean, mean, mean
    with warnings.catch_warnings():  # grid points where every run agrees are degenerate
        warnings.simplefilter("ignore", ss.DegenerateDataWarning)
        res = ss.bootstrap((per_run,), np.mean, axis=0, n_resamples=1000, method="percentile",
                           confidence_level=level, vectorized=True,
                           rng=np.random.default_rng(seed))
    lo = np.where(np.isfinite(res.confidence_interval.low), res.confidence_interval.low, mean)
    hi = np.where(np.isfinite(res.confidence_interval.high), res.confidence_interval.high, mean)
    return mean, lo, hi
