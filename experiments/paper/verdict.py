"""Verdicts of `quadatt paper`: is a number of the paper reproduced, does an ordering or a
trend hold, and could the test have decided at all?

Pure functions on arrays of per-seed (or per-run) values, so the rules are tested on synthetic
inputs (``tests/experiments/test_paper.py``).

Numbers. :func:`number_verdict` calls the paper's value *reproduced* when it lies within the
tolerance of our median, and only then (the interquartile range is shown, never used: a noisier
sample would reproduce more easily); otherwise it *differs*, by ``ours / paper`` and
``ours - paper``. The tolerance is per quantity (:data:`TOLERANCES`, each with its reason):
the larger of a relative part, an absolute part and half a unit of the last digit the paper
prints. A quantity that failed on every seed is *all failed*.

Orderings. :func:`order_family` tests "A is lower than B" (or higher) on paired samples with the
leaderboard's paired Wilcoxon signed-rank test (failures at +-inf, the worst: two failures tie)
and Holm's correction over the claim's family (``experiments/leaderboard/stats.py``): *holds*
when the adjusted p is below :data:`ALPHA` in the claimed direction, *does not hold* when it is
below ALPHA the other way. Otherwise the claim is *underpowered* when no outcome could have
reached ALPHA with this many informative pairs and this family size (its *floor*: with 3 seeds
the smallest two-sided p is 0.25), *all failed* when every run of both sides failed, and
*undecided* only when the test could have decided and did not.

Trends. :func:`trend_verdict` tests "y decreases as x grows" per seed: each seed's Spearman rho
of y over x (``scipy.stats.spearmanr``), then a Wilcoxon signed-rank test of the rhos across
seeds (the amplitudes of one seed are not independent replicates, so the seeds are the sample).
A significant decrease *holds*; when the curve then stops moving (every seed's change over the
last grid points within :data:`FLAT_TOL`), it *holds in part*, up to where the flat tail starts.

Every rule returns a frozen value whose ``verdict`` is one of the words below; the *decided*
words (:data:`DECIDED`) are those a sensitivity setting can change a verdict to.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import stats as ss

from experiments.leaderboard import stats

ALPHA = stats.ALPHA

REPRODUCED, DIFFERS, ALL_FAILED = "reproduced", "differs", "all failed"
HOLDS, NOT_HOLDS, UNDECIDED, UNDERPOWERED = "holds", "does not hold", "undecided", "underpowered"
HOLDS_IN_PART = "holds in part"
#: the outcome of a number (:func:`number_verdict`)
NumberWord = Literal["reproduced", "differs", "all failed"]
#: the outcome of an ordering or a trend (:func:`order_family`, :func:`combine`, ...)
OrderWord = Literal["holds", "holds in part", "does not hold", "undecided", "underpowered",
                    "all failed"]
#: outcomes that decide: a setting changes a verdict only by reaching another one of these
DECIDED = frozenset({REPRODUCED, DIFFERS, HOLDS, HOLDS_IN_PART, NOT_HOLDS})


@dataclass(frozen=True)
class Summary:
    """Median and spread (interquartile range) of finite values; ``n_div`` failed."""

    median: float
    q25: float
    q75: float
    n: int
    n_div: int = 0

    def fmt(self, f: str = ".4g", scale: float = 1.0) -> str:
        if self.n == 0:
            return f"all failed ({self.n_div}/{self.n_div})"
        s = (f"{self.median * scale:{f}} [{self.q25 * scale:{f}}, {self.q75 * scale:{f}}]")
        return s + (f" ({self.n_div} of {self.n + self.n_div} failed)" if self.n_div else "")


def summarize(values, diverged=None, failed_as: float | None = None) -> Summary:
    """Median and IQR of the finite values, failures counted in ``n_div``. ``failed_as``
    (e.g. +inf for a cost): failures enter the quantiles at that value (the worst), as the
    leaderboard counts them; None: the quantiles are of the finished seeds alone (a Table 3
    metric has no value for a run that stopped early)."""
    x = np.asarray(values, dtype=float).ravel()
    d = np.zeros(x.shape, bool) if diverged is None else np.asarray(diverged, bool).ravel()
    bad = d | ~np.isfinite(x)
    ok = x[~bad]
    n_div = int(bad.sum())
    if ok.size == 0:
        return Summary(math.nan, math.nan, math.nan, 0, n_div)
    pool = ok if failed_as is None else np.r_[ok, np.full(n_div, failed_as)]
    q25, med, q75 = stats.quantiles(pool, [25, 50, 75])
    return Summary(float(med), float(q25), float(q75), int(ok.size), n_div)


# ================================================================================================
# numbers
# ================================================================================================
@dataclass(frozen=True)
class Tolerance:
    """How close our median must be to a printed number: max(rel |paper|, abs, half a unit of
    its last printed digit), and why this much."""

    rel: float
    abs: float
    unit: str           # printed after the tolerance ("" for a cost)
    why: str

    def of(self, printed: str) -> float:
        v = abs(float(printed.strip().rstrip("%")))
        return max(self.rel * v, self.abs, half_unit(printed))


#: per quantity: the tolerance and its reason (printed under the report's verdict rules)
TOLERANCES = {
    "cost": Tolerance(0.10, 0.0, "", "Fig. 3's minima are printed with one or two significant "
                      "digits (0.002, 0.014, 0.005): half a unit of the last digit, at least "
                      "10 %"),
    "ratio": Tolerance(0.10, 0.0, " pp", "ratios printed to 3-4 digits (14.3 %, 40 %, 66.67 %, "
                       "81.16 %): 10 %"),
    "rmse": Tolerance(0.10, 0.0, " rad", "the paper's three roll RMSEs differ from each other "
                      "by 23-50 % (0.0056, 0.0069, 0.0084): 10 % keeps them apart"),
    "mean_e": Tolerance(0.10, 0.0, " rad", "printed with one or two significant digits "
                        "(0.0002, 0.0011, 0.0007): half a unit of the last digit, at least "
                        "10 %"),
    "me": Tolerance(0.0, 0.0002, " rad", "ME is set by eq. (52)'s 0.1 rad jump at t = 5 s (any "
                    "controller holding 0 before it has ME >= 0.1 rad); the paper's three MEs "
                    "span 0.0022 rad, so the tolerance is a tenth of that spread (10 % would "
                    "be 0.01 rad, five times the spread)"),
    "robustness": Tolerance(0.0, 0.2, " pp", "percentage points; the paper's three values span "
                            "2.1 pp (96.99-99.10 %): a tenth of that"),
}
#: a curve whose every seed moves by less than this over its tail is flat (robustness, pp): the
#: tolerance at which two robustness numbers count as the same
FLAT_TOL = TOLERANCES["robustness"].abs


def half_unit(printed: str) -> float:
    """Half a unit of the last printed digit: ``'0.0056'`` -> 5e-5, ``'98.5372'`` -> 5e-5."""
    s = printed.strip().rstrip("%")
    if "." not in s:
        return 0.5
    return 0.5 * 10.0 ** -len(s.split(".")[1])


def tolerance(printed: str, quantity: str = "cost") -> float:
    """The tolerance of a printed number of ``quantity`` (:data:`TOLERANCES`)."""
    if quantity not in TOLERANCES:
        raise ValueError(f"unknown quantity {quantity!r}; allowed: {sorted(TOLERANCES)}")
    return TOLERANCES[quantity].of(printed)


@dataclass(frozen=True)
class NumberVerdict:
    verdict: NumberWord
    paper: float
    ours: Summary
    tol: float
    ratio: float        # ours / paper (median)
    diff: float         # ours - paper (median)
    quantity: str = "cost"
    failure: str = ""   # what failed (channel, time) when every seed failed

    def text(self) -> str:
        if self.verdict == ALL_FAILED:
            return ALL_FAILED + (f" ({self.failure})" if self.failure else "")
        if self.verdict == REPRODUCED:
            return f"reproduced (within {self.tol:.2g}{TOLERANCES[self.quantity].unit})"
        if self.quantity == "robustness":
            return f"differs by {self.diff:+.2f} pp"
        return f"differs: {self.ratio:.3g}x the paper ({self.diff:+.3g})"


def number_verdict(paper: str, values, diverged=None, quantity: str = "cost",
                   failure: str = "") -> NumberVerdict:
    """Is the printed number ``paper`` (a string, to know its digits) reproduced by ``values``
    (failed seeds excluded and counted)? Only our median decides, never our spread."""
    p = float(paper.strip().rstrip("%"))
    s = summarize(values, diverged)
    tol = tolerance(paper, quantity)
    if s.n == 0:
        return NumberVerdict(ALL_FAILED, p, s, tol, math.nan, math.nan, quantity, failure)
    diff = s.median - p
    ratio = s.median / p if p != 0 else math.inf
    return NumberVerdict(REPRODUCED if abs(diff) <= tol else DIFFERS, p, s, tol, ratio, diff,
                         quantity)


# ================================================================================================
# orderings
# ================================================================================================
@dataclass(frozen=True)
class OrderVerdict:
    verdict: OrderWord
    p_holm: float
    median_diff: float   # median of a - b over the pairs
    n: int               # pairs
    n_eff: int = -1      # pairs not lost to two failures (-1: n)
    floor: float = 0.0   # the smallest Holm-adjusted p this family allowed

    def text(self) -> str:
        if self.verdict == UNDERPOWERED:
            return f"underpowered ({self.informative} pairs: smallest p {self.floor:.2g})"
        if self.verdict == ALL_FAILED:
            return f"all failed ({self.n} of {self.n} pairs)"
        return (f"{self.verdict} (median diff {self.median_diff:+.3g}, Holm p {self.p_holm:.2g}, "
                f"smallest reachable {self.floor:.2g})")

    @property
    def informative(self) -> int:
        return self.n if self.n_eff < 0 else self.n_eff

    def reversed(self) -> OrderVerdict:
        """The verdict on the opposite claim ("b < a" for "a < b"), same test."""
        flip = {HOLDS: NOT_HOLDS, NOT_HOLDS: HOLDS}
        return OrderVerdict(flip.get(self.verdict, self.verdict), self.p_holm,
                            -self.median_diff, self.n, self.n_eff, self.floor)


def paired_test(a, b) -> dict:
    """The leaderboard's paired Wilcoxon test (:func:`~experiments.leaderboard.stats.
    wilcoxon_test`: p, median of a - b, n informative pairs)."""
    return stats.wilcoxon_test(np.asarray(a, float), np.asarray(b, float))


def _word(pa: float, md: float, low: bool, n_eff: int, floor: float) -> OrderWord:
    sign = -1.0 if low else 1.0            # claimed sign of a - b
    if n_eff == 0:
        return ALL_FAILED
    if pa < ALPHA and md * sign > 0:
        return HOLDS
    if pa < ALPHA and md * sign < 0:
        return NOT_HOLDS
    return UNDERPOWERED if floor >= ALPHA else UNDECIDED


def order_family(pairs, lower: bool | list[bool] = True) -> list[OrderVerdict]:
    """Verdicts of claims "a < b" (``lower``) or "a > b" for each (a, b) of ``pairs``, with
    Holm's correction over the family. Failed seeds are +inf (or -inf where higher is better:
    :func:`with_failures`) in ``a`` and ``b``."""
    lows = [lower] * len(pairs) if isinstance(lower, bool) else list(lower)
    raw = [paired_test(a, b) for a, b in pairs]
    adj = stats.holm([w["p"] for w in raw]) if raw else []
    m = len(raw)
    n_max = max((w["n"] for w in raw), default=0)
    out = []
    for w, pa, low, (a, _) in zip(raw, adj, lows, pairs, strict=True):
        # the smallest adjusted p this test could reach: Holm multiplies the family's smallest
        # raw p by m, and no p goes below its own test's smallest
        floor = max(stats.family_floor(m, n_max), stats.min_wilcoxon_p(w["n"]))
        out.append(OrderVerdict(_word(pa, w["median_diff"], low, w["n"], floor), float(pa),
                                w["median_diff"], int(np.asarray(a).size), w["n"], floor))
    return out


def order_verdict(a, b, lower: bool = True) -> OrderVerdict:
    """One claim "a < b" (``lower``) or "a > b" on paired samples (a family of one)."""
    return order_family([(a, b)], lower)[0]


def combine(verdicts) -> OrderWord:
    """A claim made of several orderings: holds if all hold (in part if some hold in part),
    does not hold if any fails; otherwise all failed if every open part failed everywhere,
    underpowered if any open part could not decide at its size, undecided else."""
    vs = [v.verdict if hasattr(v, "verdict") else v for v in verdicts]
    if vs and all(v == HOLDS for v in vs):
        return HOLDS
    if vs and all(v in (HOLDS, HOLDS_IN_PART) for v in vs):
        return HOLDS_IN_PART
    if any(v == NOT_HOLDS for v in vs):
        return NOT_HOLDS
    open_ = [v for v in vs if v != HOLDS]
    if open_ and all(v == ALL_FAILED for v in open_):
        return ALL_FAILED
    if any(v in (UNDERPOWERED, ALL_FAILED) for v in open_):
        return UNDERPOWERED
    return UNDECIDED


def with_failures(values, failed, worse_high: bool = True) -> np.ndarray:
    """Per-seed values with failed seeds at +inf (``worse_high``: lower is better) or -inf."""
    x = np.asarray(values, dtype=float).copy()
    d = np.asarray(failed, bool) | ~np.isfinite(x)
    x[d] = math.inf if worse_high else -math.inf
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
    """"X is stronger on [lo, hi]": the orderings at the grid points inside, combined
    (:func:`combine`); undecided without a grid point inside."""
    inside = [v for x, v in zip(grid, per_point, strict=True) if lo * (1 - 1e-9) <= x
              <= hi * (1 + 1e-9)]
    if not inside:
        return UNDECIDED
    return combine(inside)


# ================================================================================================
# trends
# ================================================================================================
@dataclass(frozen=True)
class TrendVerdict:
    verdict: OrderWord
    rho: float            # median over seeds of each seed's Spearman rho (0 when undefined)
    p: float              # Wilcoxon signed-rank test of the seeds' rhos against 0
    n: int = 0            # seeds
    floor: float = 0.0    # the smallest p with this many seeds
    flat_from: float | None = None   # where the flat tail starts (None: no flat tail)

    def text(self) -> str:
        s = (f"median per-seed rho {self.rho:+.2f} over {self.n} seeds, p {self.p:.2g} "
             f"(smallest reachable {self.floor:.2g})")
        if self.verdict == UNDERPOWERED:
            s += "; underpowered"
        if self.flat_from is not None:
            s += f"; flat from {self.flat_from:.3g}"
        return s


def _seed_rhos(x, Y) -> np.ndarray:
    """Spearman rho of each column of Y (A, S) over x (A,); 0 for a constant column."""
    out = []
    for s in range(Y.shape[1]):
        y = ss.rankdata(Y[:, s])                         # +-inf (failures) rank at the ends
        out.append(0.0 if np.all(y == y[0]) else float(ss.spearmanr(x, y).statistic))
    return np.array(out)


def flat_tail(x, Y, tol: float = FLAT_TOL, min_points: int = 3) -> float | None:
    """The first x of the longest tail (>= ``min_points`` grid points) over which every seed
    moves by at most ``tol`` (max - min of its values); None if there is none."""
    start = None
    for j in range(len(x) - min_points, -1, -1):
        T = Y[j:]
        if not np.all(np.isfinite(T)) or np.any(T.max(axis=0) - T.min(axis=0) > tol):
            break
        start = j
    return None if start is None else float(x[start])


def trend_verdict(x, Y, tol: float = FLAT_TOL) -> TrendVerdict:
    """"y decreases as x grows", per seed (see the module docstring). ``Y``: (len(x), seeds),
    failures at -inf where higher is better."""
    Y = np.asarray(Y, dtype=float).reshape(len(x), -1)
    rhos = _seed_rhos(np.asarray(x, float), Y)
    n = rhos.size
    floor = stats.min_wilcoxon_p(int(np.sum(rhos != 0)))
    p = 1.0 if np.all(rhos == 0) else float(ss.wilcoxon(rhos).pvalue)
    med = float(np.median(rhos))
    flat = flat_tail(x, Y, tol)
    if flat is not None and flat <= float(x[0]):
        v = NOT_HOLDS                      # flat everywhere: no decrease beyond the tolerance
    elif p < ALPHA and med < 0:
        v = HOLDS if flat is None else HOLDS_IN_PART
    elif p < ALPHA and med > 0:
        v = NOT_HOLDS
    else:
        v = UNDERPOWERED if floor >= ALPHA else UNDECIDED
    return TrendVerdict(v, med, p, n, floor, flat)
