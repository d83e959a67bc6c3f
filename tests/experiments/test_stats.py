"""The leaderboard's statistics on hand-worked inputs: failures as +inf, what a family of
paired tests can reach with n blocks, intervals that are NaN when they cannot mean anything,
the stratified bootstrap, the omnibus F."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as ss

from experiments.leaderboard import stats as S

INF = math.inf


def test_iqm_ci_of_one_run_is_nan_and_of_identical_runs_a_point():
    assert all(math.isnan(v) for v in S.iqm_ci([0.3]))
    assert all(math.isnan(v) for v in S.iqm_ci([]))
    assert S.iqm_ci([0.3, 0.3, 0.3]) == (0.3, 0.3)
    lo, hi = S.iqm_ci([1.0, 2.0])
    assert 1.0 <= lo <= hi <= 2.0


def test_failures_are_the_worst_in_quantiles_iqm_and_intervals():
    x = [1.0, 2.0, 3.0, 4.0, INF]
    assert S.iqm(x) == pytest.approx(3.0)          # trim int(0.25 n) = 1 run a side: 2, 3, 4
    np.testing.assert_array_equal(S.quantiles(x, [0, 50, 75, 100]), [1.0, 3.0, 4.0, INF])
    assert S.quantiles([1.0, INF], [50])[0] == INF   # numpy would give nan
    assert S.iqr([1.0, 2.0, INF, INF]) == INF and math.isnan(S.iqr([INF, INF]))
    lo, hi = S.iqm_ci([1.0, 2.0, 3.0, INF, INF, INF], seed=0)
    assert lo < INF and hi == INF                   # half the runs failed: the top is open


def test_smallest_wilcoxon_p_and_family_floors():
    # exact two-sided: 2 / 2^n (scipy's exact distribution up to n = 50)
    for n in (1, 3, 5, 10, 15):
        assert S.min_wilcoxon_p(n) == pytest.approx(2.0 / 2 ** n)
    assert S.min_wilcoxon_p(0) == 1.0
    assert S.min_wilcoxon_p(60) == pytest.approx(ss.wilcoxon(np.arange(1.0, 61.0)).pvalue)
    # Case 1 as committed: 28 pairs on 10 runs bottom out at 0.055; against a control at 0.014
    assert S.family_floor(28, 10) == pytest.approx(28 * 2 / 1024)
    assert S.family_floor(7, 10) == pytest.approx(7 * 2 / 1024)
    # the default plan of 12 optimizers on 15 runs: all 66 pairs can reject
    assert S.family_floor(66, 15) == pytest.approx(66 * 2 / 2 ** 15) and 66 * 2 / 2 ** 15 < 0.05
    assert S.family_floor(3, 2) == 1.0 and S.family_floor(0, 10) == 1.0
    assert S.power_note(15, 12) is None
    assert S.power_note(3, 4).startswith("3 paired runs cannot reject at 0.05")


def test_paired_differences_tie_two_failures_and_rank_one_above_all():
    d = S.paired_diffs([1.0, INF, INF, 2.0], [2.0, INF, 1.0, INF])
    np.testing.assert_array_equal(d, [-1.0, 0.0, INF, -INF])
    w = S.wilcoxon_test([1.0, INF, INF, 2.0], [2.0, INF, 1.0, INF])
    assert w["n"] == 3                              # one block lost to two failures
    # the same ranks as the finite differences -1, +5, -5: R+ = 2.5, R- = 3.5 of 6
    assert w["rank_biserial"] == pytest.approx(-1 / 6)
    assert w["p"] == pytest.approx(ss.wilcoxon([-1.0, 5.0, -5.0]).pvalue)
    assert S.wilcoxon_test([INF, INF], [INF, INF]) == {
        "statistic": pytest.approx(np.nan, nan_ok=True), "p": 1.0, "rank_biserial": 0.0,
        "median_diff": 0.0, "n": 0}


def test_control_family_is_holm_over_k_minus_1():
    rng = np.random.default_rng(1)
    M = rng.random((9, 4)) + np.array([0.0, 0.5, 0.1, 1.0])
    rows = S.wilcoxon_control(["a", "b", "c", "d"], M, "a")
    assert [r["b"] for r in rows] == ["b", "c", "d"]
    raw = [ss.wilcoxon(M[:, 0], M[:, j]).pvalue for j in (1, 2, 3)]
    np.testing.assert_allclose([r["p"] for r in rows], raw)
    np.testing.assert_allclose([r["p_holm"] for r in rows], S.holm(raw))
    ref = S.wilcoxon_control(["a", "b"], M[:, :2], "paper", ref=np.full(9, 0.7))
    assert [r["b"] for r in ref] == ["a", "b"] and ref[0]["a"] == "paper"
    assert ref[0]["p"] == pytest.approx(ss.wilcoxon(0.7 - M[:, 0]).pvalue)


def test_paired_probability_of_improvement_and_its_interval():
    p, lo, hi = S.poi_ci([1, 2, 3, 4], [2, 1, 4, 5], seed=0)
    assert p == 0.75 and 0.0 <= lo <= 0.75 <= hi <= 1.0
    assert S.poi_ci([1, 2], [3, 4]) == (1.0, 1.0, 1.0)
    assert all(math.isnan(v) for v in S.poi_ci([1], [2])[1:])
    assert S.prob_improvement([INF, 1.0], [INF, 2.0]) == 0.75   # two failures tie


def test_omnibus_iman_davenport_and_friedman_floor():
    rng = np.random.default_rng(3)
    M = rng.random((12, 4)) + np.array([0.0, 0.3, 0.6, 0.9])
    chi2, p = S.friedman(M)
    F, pF = S.iman_davenport(chi2, 12, 4)
    assert F == pytest.approx(11 * chi2 / (12 * 3 - chi2))
    assert pF == pytest.approx(ss.f.sf(F, 3, 33))
    F, p = S.iman_davenport(36.0, 12, 4)          # the same order in every block
    assert F == INF and math.isnan(p)
    assert S.friedman_floor(12, 4) == pytest.approx(ss.chi2.sf(36.0, 3))
    Mf = M.copy()
    Mf[0, 0] = INF                                   # a failure is the block's last rank
    assert S.friedman(Mf) == pytest.approx(S.friedman(np.where(np.isinf(Mf), 99.0, Mf)))


def test_stratified_bootstrap_resamples_within_each_task():
    a, b = np.array([1.0, 1.1, 0.9, 1.05]), np.array([3.0, 3.2, 2.9])
    iqm, lo, hi = S.stratified_iqm_ci([a, b], seed=0)
    assert iqm == pytest.approx(S.iqm(np.r_[a, b])) and lo <= iqm <= hi
    assert (iqm, lo, hi) == S.stratified_iqm_ci([a, b], seed=0)
    # every resample keeps 4 runs of a and 3 of b: the pooled IQM never leaves [a's min,
    # b's max], and with both tasks pinned to one value the interval is that value
    assert a.min() <= lo and hi <= b.max()
    assert S.stratified_iqm_ci([np.ones(3), 2 * np.ones(4)])[1:] == pytest.approx(
        (S.iqm(np.r_[np.ones(3), 2 * np.ones(4)]),) * 2)
    assert all(math.isnan(v) for v in S.stratified_iqm_ci([a, b[:1]])[1:])


def test_block_table_puts_failures_in_and_leaves_missing_blocks_out():
    from experiments.runtime.store import RunRow

    def row(o, r, c, status="done"):
        return RunRow(f"{o}/{r}", optimizer=o, run=r, status=status, heldout_cost=c)

    rows = [row("a", 0, 1.0), row("b", 0, 0.0, "failed"), row("a", 1, 2.0), row("b", 1, 3.0),
            row("a", 2, 1.5)]
    names, runs, M, incomplete = S.block_table(rows)
    assert (names, runs, incomplete) == (["a", "b"], [0, 1], [(2, ("b",))])
    np.testing.assert_array_equal(M, [[1.0, INF], [2.0, 3.0]])
