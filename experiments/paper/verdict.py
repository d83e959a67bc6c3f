"""Verdicts of `quadatt paper`: is a number of the paper reproduced, does an ordering hold?

Pure functions on arrays of per-seed (or per-run) values, so the rules are tested on synthetic
inputs (``tests/experiments/test_paper.py``).

Numbers. :func:`number_verdict` calls the paper's value *reproduced* when it lies within the
tolerance of our median or inside our spread (the interquartile range over seeds or runs);
otherwise it *differs*, by ``ours / paper`` and ``ours - paper``. The tolerance is the larger
of a relative one (:data:`REL_TOL`, 10 %) and half a unit of the last digit the paper prints
(``0.002`` read off Fig. 3 allows +-0.0005); for percentages (robustness) it is
:data:`ABS_TOL_PP` percentage points instead of the relative part. A quantity that diverged on
every seed is *diverged*.

Orderings. :func:`order_verdict` tests "A is lower than B" (or higher) on paired samples with
the leaderboard's paired Wilcoxon signed-rank test and Holm's correction over the claim's
family (``experiments/leaderboard/stats.py``): *holds* when the adjusted p is below
:data:`ALPHA` in the claimed direction, *does not hold* when it is below ALPHA in the other
direction, *undecided* otherwise (the difference is inside the seed spread; with 3 seeds the
smallest two-sided p is 0.25, so a quick report is always undecided).

Trends. :func:`trend_verdict` tests "y decreases with x" with Spearman's rank correlation
(``scipy.stats.spearmanr``): *holds* when p < ALPHA and rho < 0, *does not hold* when p < ALPHA
and rho > 0, *undecided* otherwise.

Every rule returns a frozen value (:class:`NumberVerdict`, :class:`OrderVerdict`,
:class:`TrendVerdict`) whose ``verdict`` is one of the words below.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import stats as ss

from experiments.leaderboard import stats as S

REL_TOL = 0.10
ABS_TOL_PP = 0.5
ALPHA = 0.05
#: Finite stand-in for a diverged run in paired tests (worse than any finite metric).
DIVERGED_VALUE = 1e9

REPRODUCED, DIFFERS, DIVERGED = "reproduced", "differs", "diverged"
HOLDS, NOT_HOLDS, UNDECIDED = "holds", "does not hold", "undecided"
#: the outcome of a number (:func:`number_verdict`)
NumberWord = Literal["reproduced", "differs", "diverged"]
#: the outcome of an ordering or a trend (:func:`order_family`, :func:`combine`, ...)
OrderWord = Literal["holds", "does not hold", "undecided"]


@dataclass(frozen=True)
class Summary:
    """Median and spread (interquartile range) of finite values; ``n_div`` diverged."""

    median: float
    q25: float
    q75: float
    n: int
    n_div: int = 0

    def fmt(self, f: str = ".4g", scale: float = 1.0) -> str:
        if self.n == 0:
            return f"diverged ({self.n_div}/{self.n_div})"
        s = (f"{self.median * scale:{f}} [{self.q25 * scale:{f}}, {self.q75 * scale:{f}}]")
        return s + (f" ({self.n_div} of {self.n + self.n_div} failed)" if self.n_div else "")


def summarize(values, diverged=None) -> Summary:
    x = np.asarray(values, dtype=float).ravel()
    d = np.zeros(x.shape, bool) if diverged is None else np.asarray(diverged, bool).ravel()
    ok = x[~d & np.isfinite(x)]
    n_div = int((d | ~np.isfinite(x)).sum())
    if ok.size == 0:
        return Summary(math.nan, math.nan, math.nan, 0, n_div)
    q25, med, q75 = np.percentile(ok, [25, 50, 75])
    return Summary(float(med), float(q25), float(q75), int(ok.size), n_div)


def half_unit(printed: str) -> float:
    """Half a unit of the last printed digit: ``'0.0056'`` -> 5e-5, ``'98.5372'`` -> 5e-5."""
    s = printed.strip().rstrip("%")
    if "." not in s:
        return 0.5
    return 0.5 * 10.0 ** -len(s.split(".")[1])


def tolerance(printed: str, percent: bool = False) -> float:
    """The tolerance of a printed number (see the module docstring)."""
    v = abs(float(printed.strip().rstrip("%")))
    part = ABS_TOL_PP if percent else REL_TOL * v
    return max(part, half_unit(printed))


@dataclass(frozen=True)
class NumberVerdict:
    verdict: NumberWord
    paper: float
    ours: Summary
    tol: float
    ratio: float        # ours / paper (median)
    diff: float         # ours - paper (median)

    def text(self, percent: bool = False) -> str:
        if self.verdict == DIVERGED:
            return "diverged"
        if self.verdict == REPRODUCED:
            how = "within tolerance" if abs(self.diff) <= self.tol else "inside our spread"
            return f"reproduced ({how})"
        if percent:
            return f"differs by {self.diff:+.2f} pp"
        return f"differs: {self.ratio:.3g}x the paper ({self.diff:+.3g})"


def number_verdict(paper: str, values, diverged=None, percent: bool = False) -> NumberVerdict:
    """Is the printed number ``paper`` (a string, to know its digits) reproduced by ``values``?"""
    p = float(paper.strip().rstrip("%"))
    s = summarize(values, diverged)
    tol = tolerance(paper, percent)
    if s.n == 0:
        return NumberVerdict(DIVERGED, p, s, tol, math.nan, math.nan)
    diff = s.median - p
    ratio = s.median / p if p != 0 else math.inf
    ok = abs(diff) <= tol or (s.q25 <= p <= s.q75)
    return NumberVerdict(REPRODUCED if ok else DIFFERS, p, s, tol, ratio, diff)


@dataclass(frozen=True)
class OrderVerdict:
    verdict: OrderWord
    p_holm: float
    median_diff: float   # median of a - b over the pairs
    n: int

    def text(self) -> str:
        return f"{self.verdict} (median diff {self.median_diff:+.3g}, Holm p {self.p_holm:.2g})"

    def reversed(self) -> OrderVerdict:
        """The verdict on the opposite claim ("b < a" for "a < b"), same test."""
        flip = {HOLDS: NOT_HOLDS, NOT_HOLDS: HOLDS}
        return OrderVerdict(flip.get(self.verdict, self.verdict), self.p_holm,
                            -self.median_diff, self.n)


def paired_p(a, b) -> tuple[float, float]:
    """(two-sided Wilcoxon p, median of a - b) via the leaderboard's :func:`wilcoxon_pairs`."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    row = S.wilcoxon_pairs(["a", "b"], np.stack([a, b], axis=1))[0]
    return float(row["p"]), float(row["median_diff"])


def order_family(pairs, lower: bool | list[bool] = True) -> list[OrderVerdict]:
    """Verdicts of claims "a < b" (``lower``) or "a > b" for each (a, b) of ``pairs``, with
    Holm's correction over the family."""
    lows = [lower] * len(pairs) if isinstance(lower, bool) else list(lower)
    raw = [paired_p(a, b) for a, b in pairs]
    adj = S.holm([p for p, _ in raw]) if raw else []
    out = []
    for (_p, md), pa, low, (a, _) in zip(raw, adj, lows, pairs, strict=True):
        sign = -1.0 if low else 1.0            # claimed sign of a - b
        if pa < ALPHA and md * sign > 0:
            v = HOLDS
        elif pa < ALPHA and md * sign < 0:
            v = NOT_HOLDS
        else:
            v = UNDECIDED
        out.append(OrderVerdict(v, float(pa), md, int(np.asarray(a).size)))
    return out


def order_verdict(a, b, lower: bool = True) -> OrderVerdict:
    """One claim "a < b" (``lower``) or "a > b" on paired samples (a family of one)."""
    return order_family([(a, b)], lower)[0]


def combine(verdicts) -> OrderWord:
    """A claim made of several orderings: holds if all hold, does not hold if any fails."""
    vs = [v.verdict if hasattr(v, "verdict") else v for v in verdicts]
    if vs and all(v == HOLDS for v in vs):
        return HOLDS
    if any(v == NOT_HOLDS for v in vs):
        return NOT_HOLDS
    return UNDECIDED


def with_divergence(values, diverged, worse_high: bool = True) -> np.ndarray:
    """Per-seed values with diverged seeds replaced by a value worse than any finite one."""
    x = np.asarray(values, dtype=float).copy()
    d = np.asarray(diverged, bool) | ~np.isfinite(x)
    x[d] = DIVERGED_VALUE if worse_high else -DIVERGED_VALUE
    return x


def crossings(grid, a, b) -> list[float]:
    """Points of a log-spaced ``grid`` where ``a - b`` changes sign (log-linear interpolation)."""
    g = np.log10(np.asarray(grid, float))
    d = np.asarray(a, float) - np.asarray(b, float)
    out = []
    for i in range(len(d) - 1):
        if not (np.isfinite(d[i]) and np.isfinite(d[i + 1])):
            continue
        if d[i] == 0.0:
            out.append(float(10 ** g[i]))
        elif d[i] * d[i + 1] < 0:
            t = d[i] / (d[i] - d[i + 1])
            out.append(float(10 ** (g[i] + t * (g[i + 1] - g[i]))))
    return out


def interval_claim(grid, per_point: list[OrderVerdict], lo: float, hi: float) -> OrderWord:
    """"X is stronger on [lo, hi]": holds if the ordering holds at every grid point inside,
    does not hold if it fails significantly at any, undecided otherwise (or no grid point)."""
    inside = [v for x, v in zip(grid, per_point, strict=True) if lo * (1 - 1e-9) <= x
              <= hi * (1 + 1e-9)]
    if not inside:
        return UNDECIDED
    return combine(inside)


@dataclass(frozen=True)
class TrendVerdict:
    verdict: OrderWord
    rho: float           # Spearman's rank correlation (0 when undefined)
    p: float


def trend_verdict(x, y) -> TrendVerdict:
    """"y decreases as x grows" by Spearman's rho (see the module docstring)."""
    rho, p = ss.spearmanr(x, y)
    if not np.isfinite(rho):
        return TrendVerdict(UNDECIDED, 0.0, 1.0)
    v = HOLDS if (p < ALPHA and rho < 0) else NOT_HOLDS if (p < ALPHA and rho > 0) \
        else UNDECIDED
    return TrendVerdict(v, float(rho), float(p))
