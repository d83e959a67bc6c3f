"""The leaderboard report's structure: one TaskStats per task, checked on a hand-worked table;
the markdown and the figures only read it."""
from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest
from scipy import stats as ss

from experiments.leaderboard import analysis as A
from experiments.leaderboard import figures as F
from experiments.leaderboard import report as R
from experiments.leaderboard import stats as S
from experiments.leaderboard.specs import TASKS
from experiments.runtime.store import RunRow

# held-out costs per (optimizer, run); c's run 3 failed, d failed in every run
HELD = {"a": [1.0, 1.5, 1.0, 2.0], "b": [2.0, 1.0, 3.0, 2.5], "c": [3.0, 4.0, 2.0]}
FAILS = [("c", 3), ("d", 0), ("d", 1), ("d", 2), ("d", 3)]
PAPER = 1.2
BUDGET = 10
INF = np.inf


def _row(opt, run, held, spec, status="done"):
    fin = held / 2.0                     # final training cost: half the held-out one
    ok = status == "done"
    return RunRow(
        cell_id=f"{spec.name}/{opt}/{run}", task=spec.name, task_spec=spec.to_json(),
        optimizer=opt, run=run, status=status, budget=BUDGET, plan_seed=0,
        train_seeds=[2 * run], train_inertia=None,
        final_cost=fin if ok else None, heldout_cost=held if ok else None,
        history=[(1, 10 * fin), (5, 2 * fin), (BUDGET, fin)] if ok else None,
        heldout_curve=[(2, 3 * held), (BUDGET, held)] if ok else None,
        best_gains=[float(g) for g in (1 + 0.01 * run) * _paper_gains()] if ok else None,
        wall_s=1.0 + run, episodes_train=10, episodes_heldout=32,
        error=None if ok else "RuntimeError: boom")


def _paper_gains():
    import quad_att_env as qa

    return qa.make_task("paper-step").paper_gains()


@pytest.fixture(scope="module")
def spec():
    return TASKS["paper-step"].with_horizon(0.2)


@pytest.fixture(scope="module")
def rows(spec):
    out = [_row(o, r, h, spec) for o, hs in HELD.items() for r, h in enumerate(hs)]
    out += [_row(o, r, 0.0, spec, "failed") for o, r in FAILS]
    return sorted(out, key=lambda r: (r.optimizer, r.run))   # the store's order


@pytest.fixture(scope="module")
def st(rows, spec):
    (stats,) = R.stats_of(rows, {spec.name: PAPER})
    return stats


def test_failed_runs_rank_last_in_their_block_by_hand(st):
    # every block is complete: a failed run is a run, at +inf
    assert st.names == ("a", "b", "c", "d") and st.runs == (0, 1, 2, 3) and not st.incomplete
    np.testing.assert_array_equal(st.M, [[1, 2, 3, INF], [1.5, 1, 4, INF], [1, 3, 2, INF],
                                         [2, 2.5, INF, INF]])
    # ranks per block (1,2,3,4), (2,1,3,4), (1,3,2,4), (1,2,3.5,3.5): the crash of c in run 3
    # ranks below a and b and ties with d's
    np.testing.assert_allclose(st.ranks, [5 / 4, 2, 11.5 / 4, 15.5 / 4])
    # Friedman: 12 / (n k (k+1)) sum R_j^2 - 3 n (k+1) = 0.15 x 461.5 - 60 = 9.225, over the
    # tie correction 1 - (2^3 - 2) / (n k (k^2 - 1)) = 1 - 6 / 240; chi^2 with 3 dof
    chi2 = 9.225 / 0.975
    assert st.friedman == pytest.approx((chi2, ss.chi2.sf(chi2, 3)))
    # Iman-Davenport: (n - 1) chi^2 / (n (k - 1) - chi^2), F(3, 9)
    F = 3 * chi2 / (12 - chi2)
    assert (st.omnibus.F, st.omnibus.p_F) == pytest.approx((F, ss.f.sf(F, 3, 9)))
    assert st.omnibus.floor == pytest.approx(ss.chi2.sf(12, 3))   # same order in every block
    # Nemenyi: q_0.05(4, inf) / sqrt 2 = 2.569 (Demsar 2006), sqrt(k (k+1) / 6n) = sqrt(20/24)
    assert st.cd == pytest.approx(2.569 * np.sqrt(20 / 24), abs=2e-3)


def test_families_against_a_control_and_their_floors_by_hand(st):
    best, paper, allp = st.families
    assert [f.control for f in st.families] == ["a", "paper gains", None]   # no random here
    # 4 blocks: the smallest two-sided exact p is 2 / 2^4; Holm x 3 (vs a), x 4 (vs the
    # paper's gains, a constant in every block), x 6 (all pairs: not tested)
    assert (best.size, best.floor, best.can_reject) == (3, 0.375, False)
    assert (paper.size, paper.floor) == (4, 0.5)
    assert (allp.size, allp.floor, allp.tests) == (6, 0.75, ()) and st.pairs == ()
    t = {w.b: w for w in best.tests}
    # a - d = -inf in every block, a - c = (-2, -2.5, -1, -inf): one sign, p = 2 / 16
    assert (t["d"].p, t["d"].rank_biserial, t["d"].median_diff) == (0.125, -1.0, -INF)
    assert (t["c"].p, t["c"].rank_biserial, t["c"].n) == (0.125, -1.0, 4)
    # a - b = (-1, 0.5, -2, -0.5): ranks of |d| 3, 1.5, 4, 1.5; (R+ - R-) / 10 = (1.5 - 8.5) / 10
    assert t["b"].rank_biserial == pytest.approx(-0.7)
    assert t["b"].p == pytest.approx(ss.wilcoxon([-1, 0.5, -2, -0.5]).pvalue)
    assert t["c"].p_holm == t["d"].p_holm == pytest.approx(0.375)
    assert t["b"].p_holm == pytest.approx(max(0.375, t["b"].p))
    # paired P(a < b): blocks 0, 2, 3 of 4; bootstrap interval around it
    assert t["b"].poi == 0.75 and t["b"].poi_ci[0] <= 0.75 <= t["b"].poi_ci[1]
    # two failures tie: P(c < d) = (3 + 0.5) / 4; the matrix is the same paired share
    assert st.poi[2, 3] == pytest.approx(0.875) and st.poi[0, 1] == 0.75
    assert st.poi[1, 0] == 0.25 and np.isnan(st.poi[0, 0])
    # the paper's gains (1.2 in every block) against a = (1, 1.5, 1, 2): mixed signs
    assert {w.b for w in paper.tests} == {"a", "b", "c", "d"}


def test_optimizer_summaries_count_failures_as_the_worst(st):
    by = {o.optimizer: o for o in st.optimizers}
    assert list(by) == ["a", "b", "c", "d"]
    a = by["a"]
    assert (a.runs, a.failed, a.median_heldout, a.iqr_heldout) == (4, 0, 1.25, 0.625)
    assert a.iqm_heldout == 1.25                     # mean of the middle two of 1, 1, 1.5, 2
    assert a.success_rate == 0.5 and a.mean_rank == pytest.approx(5 / 4)
    assert a.gap == 2.0 and a.median_wall_s == 2.5 and a.median_episodes == 42
    assert a.best_gains == pytest.approx(tuple(_paper_gains()))   # run 0 (first of two at 1.0)
    c = by["c"]                                      # 3, 4, 2 and a failure (+inf)
    assert (c.runs, c.failed, c.fail_share, c.mean_rank) == (3, 1, 0.25, pytest.approx(2.875))
    assert (c.median_heldout, c.iqm_heldout, c.iqr_heldout) == (3.5, 3.5, INF)
    assert c.done_medians == (1.5, 3.0)              # the done runs alone (gap table)
    d = by["d"]                                      # only failed runs: the worst everywhere
    assert (d.runs, d.failed, d.median_heldout, d.iqm_heldout, d.success_rate) == (
        0, 4, INF, INF, 0.0)
    assert d.mean_rank == pytest.approx(3.875) and d.curves is None
    # targets: paper x1, x0.1, best final (0.5) x10, x2
    assert st.targets == (("paper x1", 1.2), ("paper x0.1", pytest.approx(0.12)),
                          ("best x10", 5.0), ("best x2", 1.0))
    # a's finals 0.5, 0.75, 0.5, 1.0 with histories (1, 10f), (5, 2f), (10, f): paper x1 and
    # best x2 are reached at 5, 10, 5, 10 evaluations, paper x0.1 never, best x10 at 1, 5, 1, 5
    assert a.to_target == ((1.0, 7.5), (0.0, None), (1.0, 3.0), (1.0, 7.5))


def test_curves_are_read_at_the_grid(st):
    np.testing.assert_array_equal(st.grid, np.arange(1, BUDGET + 1))
    a = st.optimizers[0].curves
    np.testing.assert_array_equal(a.best[0], [5.0] * 4 + [1.0] * 5 + [0.5])
    np.testing.assert_array_equal(a.heldout_x, [2, BUDGET])
    np.testing.assert_array_equal(a.heldout[:, -1], HELD["a"])
    m, lo, hi = a.ecdf                              # 4 targets x 4 runs, at 1 / 5 / 10 evals
    # 1 eval: only best x10 = 5, by runs 0 and 2 (10 f = 5): 2 of 16 (run, target) pairs;
    # 5 evals (2f = 1, 1.5, 1, 2): 3 + 1 + 3 + 1; 10 evals: 3 targets of 4 in every run
    assert (m[0], m[4], m[9]) == pytest.approx((2 / 16, 8 / 16, 12 / 16))
    assert np.all(lo <= m) and np.all(m <= hi)


def test_a_missing_cell_makes_its_block_incomplete_not_a_failure(rows, spec):
    part = [r for r in rows if not (r.optimizer == "d" and r.run == 2)]
    st = A.task_stats(spec, part, PAPER)
    assert st.runs == (0, 1, 3) and st.incomplete == ((2, ("d",)),)
    by = {o.optimizer: o for o in st.optimizers}
    assert (by["d"].failed, by["a"].runs) == (3, 4)   # a's run 2 is still in its summary
    md = R.markdown([st], ["h"], [], [])
    assert "Incomplete blocks, left out: run 2 (no row for d)." in md


def _strict_rows(spec, runs, k=4):
    """Optimizers o0 < o1 < ... in every run (ties nowhere)."""
    return [_row(f"o{j}", r, 1.0 + j + 0.01 * r, spec) for j in range(k) for r in range(runs)]


def test_holm_against_a_control_rejects_where_all_pairs_cannot(spec):
    # 7 blocks: smallest two-sided exact p = 2 / 2^7 = 0.0156. Against the control (3 tests)
    # Holm gives 3 x 0.0156 = 0.047 < 0.05 for all three; all 6 pairs: 6 x 0.0156 = 0.094
    st = A.task_stats(spec, _strict_rows(spec, 7), None)
    best, allp = st.families
    assert best.control == "o0" and best.can_reject and not allp.can_reject
    assert [w.p_holm for w in best.tests] == pytest.approx([3 * 2 / 128] * 3)
    assert all(w.p_holm < 0.05 for w in best.tests) and allp.tests == ()
    assert allp.floor == pytest.approx(6 * 2 / 128)
    # with 8 blocks all pairs can reject too (6 x 2 / 256 = 0.047) and are tested
    st8 = A.task_stats(spec, _strict_rows(spec, 8), None)
    assert st8.all_pairs.can_reject and len(st8.pairs) == 6
    assert all(w.p_holm < 0.05 for w in st8.pairs)


def test_a_plan_that_cannot_reject_says_so(spec):
    st = A.task_stats(spec, _strict_rows(spec, 3), None)
    md = R.markdown([st], ["h"], [], [])
    assert ("**paper-step: 3 paired runs cannot reject at 0.05** (Holm over 3 comparisons "
            "with a control: smallest reachable p 0.75)") in md
    assert "Holm over 6 comparisons cannot reject with 3 blocks: not tested" in md
    assert "smallest reachable p Holm 0.75" in md
    assert "paired runs cannot reject" not in R.markdown(
        [A.task_stats(spec, _strict_rows(spec, 7), None)], ["h"], [], [])


def test_post_hoc_tables_say_when_the_omnibus_test_did_not_reject(spec):
    # 8 blocks: o0 below o1 in every block; o2 first in the even blocks, last in the odd ones.
    # Mean ranks 1.5, 2.5, 2: Friedman chi^2 = 12 n / (k (k + 1)) sum (R_j - 2)^2 = 4,
    # p = exp(-2) = 0.135; Iman-Davenport F = 7 x 4 / (16 - 4) = 2.33 on (2, 14): no rejection.
    # o0 vs o1 is one sign on 8 blocks (p = 2 / 256): Holm over 2 gives 0.0156 < 0.05 anyway.
    held = {"o0": [1.0 + 0.01 * r for r in range(8)], "o1": [2.0 + 0.01 * r for r in range(8)],
            "o2": [0.5 if r % 2 == 0 else 3.0 for r in range(8)]}
    rows = [_row(o, r, h, spec) for o, hs in held.items() for r, h in enumerate(hs)]
    st = A.task_stats(spec, rows, None)
    om = st.omnibus
    assert (om.chi2, om.p) == (pytest.approx(4.0), pytest.approx(np.exp(-2.0)))
    assert om.F == pytest.approx(7 * 4 / 12) and om.p_F == pytest.approx(
        ss.f.sf(7 * 4 / 12, 2, 14)) and not om.rejects
    best = st.families[0]
    assert best.control == "o0"
    assert {w.b: w.p_holm for w in best.tests}["o1"] == pytest.approx(2 * 2 / 256)
    md = R.markdown([st], ["h"], [], [])
    note = "The omnibus test did not reject: these post-hoc tests are shown, not read."
    assert md.count(note) == len(st.families) == 2          # best-control and all-pairs tables
    assert "does not reject at 0.05" in md
    rejecting = R.markdown([A.task_stats(spec, _strict_rows(spec, 8), None)], ["h"], [], [])
    assert note not in rejecting and "rejects at 0.05" in rejecting


def test_tasks_together_rank_over_task_run_blocks(spec):
    other = TASKS["paper-cosine"].with_horizon(0.2)
    a = A.task_stats(spec, _strict_rows(spec, 4), 2.0)
    b = A.task_stats(other, [_row(f"o{j}", r, 1.0 + (3 - j) + 0.01 * r, other)
                             for j in range(4) for r in range(4)], 4.0)   # reversed order
    ov = A.overall_stats([a, b])
    assert ov.blocks == 8 and ov.names == ("o0", "o1", "o2", "o3")
    np.testing.assert_allclose(ov.ranks, [2.5] * 4)                     # 1 and 4, 2 and 3
    assert ov.best_family.size == 3 and ov.best_family.floor == pytest.approx(3 * 2 / 256)
    # the tests read the score log10(cost / task median): o0 - o1 is log10(1.0x / 2.0x) on
    # task a, log10(4.0x / 3.0x) on task b (4 blocks each); the median of the 8 differences is
    # the mean of a's largest (run 3) and b's smallest (run 3)
    t01 = next(w for w in ov.best_family.tests if {w.a, w.b} == {"o0", "o1"})
    assert t01.median_diff == pytest.approx((np.log10(1.03 / 2.03) + np.log10(4.03 / 3.03)) / 2)
    assert ov.cd == pytest.approx(S.nemenyi_cd(4, 8))
    # aggregate IQM of the score: both tasks' 16 costs have the median (2.03 + 3.0) / 2
    assert np.median(a.M) == np.median(b.M) == pytest.approx(2.515)
    iqm, lo, hi = ov.aggregate["o0"]
    assert iqm == pytest.approx(S.iqm(np.log10(np.r_[a.M[:, 0], b.M[:, 0]] / 2.515)))
    assert lo <= iqm <= hi
    assert A.overall_stats([a]) is None


def test_task_stats_is_frozen(st):
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.cd = 0.0
    for arr in (st.M, st.poi, st.ranks, st.optimizers[0].heldout, st.optimizers[0].curves.best):
        with pytest.raises(ValueError):
            arr[0] = 0.0


def test_summary_rows_are_the_csv_of_the_stats(rows, spec, st):
    summary = R.summarize(rows, {spec.name: PAPER})
    assert [s["optimizer"] for s in summary] == ["a", "b", "c", "d"]
    a = summary[0]
    assert set(a) == set(R.SUMMARY_FIELDS)
    assert (a["median_heldout"], a["iqm_ci_low"], a["iqm_ci_high"]) == (
        1.25, *st.optimizers[0].iqm_ci)
    assert summary[3]["median_heldout"] == INF and summary[3]["failed"] == 4
    assert summary[2]["fail_share"] == 0.25


@pytest.fixture
def no_statistics(monkeypatch):
    """Every statistic of stats.py raises: what still runs only formats."""
    def boom(*a, **k):
        raise AssertionError("a formatter computed a statistic")
    for name in ("block_table", "mean_ranks", "friedman", "iman_davenport", "nemenyi_cd",
                 "cd_groups", "wilcoxon_pairs", "wilcoxon_control", "wilcoxon_test",
                 "family_floor", "friedman_floor", "prob_improvement", "poi_ci", "iqm", "iqm_ci",
                 "stratified_iqm_ci", "iqr", "quantiles", "best_so_far", "evals_to_target",
                 "ecdf_band"):
        monkeypatch.setattr(S, name, boom)


def test_markdown_only_formats_the_stats(rows, st, no_statistics):
    with pytest.raises(AssertionError, match="computed a statistic"):   # the fixture bites
        A.task_stats(st.spec, rows, PAPER)
    md = R.markdown([st], ["header"], [], list(F.FIGURES))
    lines = md.splitlines()
    table = [ln.split("|")[1].strip() for ln in lines if ln.startswith("| ")
             and ln.split("|")[1].strip() in ("a", "b", "c", "d", "random")]
    assert table[:4] == ["a", "b", "c", "d"]        # summary by median held-out, failed last
    assert "Friedman chi^2 = 9.462, p = 0.0237; Iman-Davenport F(3, 9) = 11.18" in md
    assert "| a | - | 0.75 | 1.00 | 1.00 |" in md   # paired P(a < b), P(a < c), P(a < d)
    assert "| c | 3 | 1 (25%) | 1.75 | inf | 3.5 | inf | 3.5 [2, inf] |" in md
    assert "| d | 0 | 4 (100%) | inf | n/a | inf | n/a | inf [inf, inf] | 3.88 | 0% |" in md
    assert "#### against the best by mean rank (a): Holm over 3 comparisons" in md
    assert "| a | d | -inf | 0.125 | 0.375 | -1.00 | 1.00 [1.00, 1.00] |" in md
    assert "| a | 100% / 8 | 0% / n/a | 100% / 3 | 100% / 8 |" in md   # 7.5 -> '8'
    assert "**paper-step: 4 paired runs cannot reject at 0.05**" in md
    for name, f in F.FIGURES.items():
        assert f"- `{name}`: {f.caption}" in md


def test_every_registered_figure_is_written_from_the_stats(st, tmp_path, no_statistics):
    names = F.write_figures([st], str(tmp_path), {st.task: 0})
    assert names == list(F.FIGURES) and len(names) == 7
    for n in names:
        with open(tmp_path / n, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n", n
        assert os.path.getsize(tmp_path / n) > 5000, n


def test_no_done_run_no_figures_and_no_tests(spec, tmp_path):
    rows = [_row("a", 0, 0.0, spec, "failed")]
    (st,) = R.stats_of(rows, {})
    assert st.done == () and not st.compared and st.targets == () and st.grid is None
    assert F.write_figures([st], str(tmp_path), {spec.name: 0}) == []
    res = R.write_report(rows, {}, str(tmp_path), ["h"], with_figures=False)
    assert res["figures"] == [] and res["summary"][0]["failed"] == 1
    assert res["summary"][0]["median_heldout"] == INF
    md = (tmp_path / "leaderboard.md").read_text()
    assert "### comparison" not in md and "## figures" not in md


# ------------------------------------------------------------------------------------------------
# policies beside tuned gains
# ------------------------------------------------------------------------------------------------
def _policy(pid, mode, cost, bank="B", status="done", task="paper-step", **kw):
    row = {"policy_id": pid, "agent": f"pol:{pid}", "mode": mode, "task": task,
           "heldout_hash": bank, "heldout_cost": cost, "heldout_episodes": 32, "status": status,
           "timesteps": 0, "train_steps": 0, "train_episodes": 0}
    if status == "done":
        row |= {"heldout_median": 0.9 * cost, "heldout_q25": 0.8 * cost,
                "heldout_q75": 1.2 * cost, "lost_share": 1 / 32,
                "peak_torque": [1.5, 0.25, 0.125]}
    return row | kw


def _policy_store(tmp_path):
    """A hand-built store's policies (through the store, as the pipeline reads them)."""
    from experiments.runtime.store import Store

    pols = [_policy("res", "residual", 1.1, base_heldout_cost=1.3, base_heldout_median=1.15,
                    base_lost_share=2 / 32, wilcoxon_p=0.0031, wins=27),
            _policy("gains", "gains", 5.0),
            _policy("other", "torque", 0.5, bank="X"),               # another bank: unranked
            _policy("bad", "gains", None, status="failed", error="RuntimeError: boom\n..."),
            _policy("alone", "residual", 2.0, bank="R", task="robust", base_heldout_cost=1.0,
                    base_heldout_median=0.9, base_lost_share=0.0, wilcoxon_p=0.5, wins=3),
            _policy("tie", "residual", 1.0, bank="R", task="robust", base_heldout_cost=1.0,
                    base_heldout_median=0.9, base_lost_share=0.0, wilcoxon_p=None, wins=0)]
    with Store(str(tmp_path / "s.db")) as st:
        for p in pols:
            st.put_policy(p)
        return st.policies()


def _table(md, task):
    """{entry: cells} of the policies' table of ``task`` (and the entries in order)."""
    lines = md.split(f"### {task}", 1)[1].split("\n\n", 2)[1].splitlines()[2:]
    cells = [[c.strip() for c in ln.strip("|").split("|")] for ln in lines]
    return {c[1]: c for c in cells}, [c[1] for c in cells]


def test_policies_and_tuned_gains_share_one_ranked_table_per_task(rows, spec, tmp_path):
    """Ranks over every entry scored on the task's bank by held-out cost (tuned gains: the
    median of their runs' incumbents, failed runs +inf): by hand, pol:res 1.1 < paper 1.2 <
    a 1.25 < base gains 1.3 < b 2.25 < c 3.5 < pol:gains 5.0; d (every run failed), a policy
    on another bank and a failed policy are listed without a rank."""
    runs = [dataclasses.replace(r, heldout_hash="B") for r in rows]
    R.write_report(runs, {spec.name: PAPER, "robust": 0.7}, str(tmp_path), ["h"],
                   _policy_store(tmp_path), with_figures=False)
    md = (tmp_path / "leaderboard.md").read_text()
    assert R.POLICY_CAPTION in md and "### paper-step (held-out bank B)" in md
    t, order = _table(md, "paper-step")
    base = A.BASE_ENTRY
    assert order[:7] == ["pol:res", "paper gains", "a", base, "b", "c", "pol:gains"]
    assert [t[n][0] for n in order] == ["1", "2", "3", "4", "5", "6", "7", "-", "-", "-"]
    assert set(order[7:]) == {"d", "pol:other", "pol:bad"}
    # tuned gains: median [q25, q75] over runs; no per-episode results stored for them
    assert t["a"][2:] == ["tuned gains", "1.25 [1, 1.625]", "n/a", "n/a", "n/a", "-", ""]
    assert t["b"][3] == "2.25 [1.75, 2.625]" and t["c"][3] == "3.5 [2.75, inf]"
    assert t["d"][3:] == ["inf [inf, inf]", "n/a", "n/a", "n/a", "-", "every run failed"]
    assert t["paper gains"][2:4] == ["reference", "1.2"]
    # the residual policy: its episodes' distribution and its paired test vs its base gains
    assert t["pol:res"][2:] == ["policy (residual)", "1.1", "0.99 [0.88, 1.32]", "3% (1/32)",
                                "1.5 / 0.25 / 0.125", "p = 0.0031, wins 27/32", ""]
    assert t[base][2:] == ["base gains", "1.3", "1.15", "6% (2/32)", "n/a", "-", ""]
    assert t["pol:gains"][7] == "-"                      # no paired test outside residual mode
    assert t["pol:other"][8] == "held-out bank X, not the task's"
    assert t["pol:bad"][3] == "n/a" and t["pol:bad"][8] == "failed: RuntimeError: boom"
    # a task with policies but no runs: its policies ranked on their own bank, with the paper;
    # a zero-like residual that ties its base gains shares their rank
    r, order = _table(md, "robust")
    assert order == ["paper gains", "pol:tie", base, "pol:alone"]   # 0.7 < 1.0 = 1.0 < 2.0
    assert [r[n][0] for n in order] == ["1", "2", "2", "4"]
    assert r["pol:tie"][7] == "p = n/a, wins 0/32" and r["pol:alone"][7] == "p = 0.5, wins 3/32"
