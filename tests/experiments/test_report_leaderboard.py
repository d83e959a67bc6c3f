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
from experiments.leaderboard.tasks import TASKS

# held-out costs per (optimizer, run); c's run 3 failed, d has only failed runs
HELD = {"a": [1.0, 1.5, 1.0, 2.0], "b": [2.0, 1.0, 3.0, 2.5], "c": [3.0, 4.0, 2.0]}
PAPER = 1.2
BUDGET = 10


def _row(opt, run, held, spec, status="done"):
    fin = held / 2.0                     # final training cost: half the held-out one
    ok = status == "done"
    return {"task": spec.name, "task_spec": spec.to_json(), "optimizer": opt,
            "run": run, "status": status, "budget": BUDGET, "plan_seed": 0,
            "train_seeds": [2 * run], "train_inertia": None,
            "final_cost": fin if ok else None, "heldout_cost": held if ok else None,
            "history": [(1, 10 * fin), (5, 2 * fin), (BUDGET, fin)] if ok else None,
            "heldout_curve": [(2, 3 * held), (BUDGET, held)] if ok else None,
            "best_gains": [float(g) for g in (1 + 0.01 * run) * _paper_gains()] if ok else None,
            "wall_s": 1.0 + run, "episodes_train": 10, "episodes_heldout": 32,
            "error": None if ok else "RuntimeError: boom"}


def _paper_gains():
    import quad_att_env as qa

    return qa.make_task("paper-step").paper_gains()


@pytest.fixture(scope="module")
def spec():
    return TASKS["paper-step"].with_horizon(0.2)


@pytest.fixture(scope="module")
def rows(spec):
    out = [_row(o, r, h, spec) for o, hs in HELD.items() for r, h in enumerate(hs)]
    out += [_row("c", 3, 0.0, spec, "failed"), _row("d", 0, 0.0, spec, "failed"),
            _row("d", 1, 0.0, spec, "failed")]
    return sorted(out, key=lambda r: (r["optimizer"], r["run"]))   # the store's order


@pytest.fixture(scope="module")
def st(rows, spec):
    (stats,) = R.stats_of(rows, {spec.name: PAPER})
    return stats


def test_paired_table_ranks_and_tests_by_hand(st):
    assert st.names == ("a", "b", "c") and st.runs == (0, 1, 2)   # run 3: c failed
    np.testing.assert_array_equal(st.M, [[1, 2, 3], [1.5, 1, 4], [1, 3, 2]])
    # ranks per run (1,2,3), (2,1,3), (1,3,2)
    np.testing.assert_allclose(st.ranks, [4 / 3, 2, 8 / 3])
    # Friedman: 12 / (n k (k+1)) sum R_j^2 - 3 n (k+1) = 116 / 3 - 36, chi^2 with 2 dof
    assert st.friedman == pytest.approx((8 / 3, np.exp(-4 / 3)))
    # Nemenyi: q_0.05(3, inf) / sqrt 2 = 2.343 (Demsar 2006), sqrt(k (k+1) / 6n) = sqrt(2/3)
    assert st.cd == pytest.approx(2.343 * np.sqrt(2 / 3), abs=2e-3)
    assert st.groups == (("a", "b", "c"),)           # ranks span 4/3 < CD
    pairs = {(w.a, w.b): w for w in st.pairs}
    ab, ac, bc = pairs["a", "b"], pairs["a", "c"], pairs["b", "c"]
    # a - b = (-1, 0.5, -2): R+ = 1, R- = 5 of 6; exact two-sided P(R+ <= 1) = 2 x 2/8
    assert (ab.p, ab.rank_biserial, ab.median_diff) == pytest.approx((0.5, -2 / 3, -1.0))
    assert (ac.p, ac.rank_biserial, ac.median_diff) == pytest.approx((0.25, -1.0, -2.0))
    assert bc.p == pytest.approx(ss.wilcoxon(HELD["b"][:3], HELD["c"]).pvalue)
    # Holm: 3 x 0.25, then max(0.75, 2 x 0.5), then max(1, p_bc)
    assert (ac.p_holm, ab.p_holm, bc.p_holm) == pytest.approx((0.75, 1.0, 1.0))
    # P(a < b): 9 pairs, a=1 beats 2 and 3 and ties 1 (x2 runs), a=1.5 beats 2 and 3
    assert st.poi[0, 1] == pytest.approx(7 / 9)
    assert st.poi[1, 0] == pytest.approx(2 / 9) and np.isnan(st.poi[0, 0])


def test_optimizer_summaries_targets_and_gaps_by_hand(st):
    by = {o.optimizer: o for o in st.optimizers}
    assert list(by) == ["a", "b", "c", "d"]
    a = by["a"]
    assert (a.runs, a.failed, a.median_heldout, a.iqr_heldout) == (4, 0, 1.25, 0.625)
    assert a.iqm_heldout == 1.25                     # mean of the middle two of 1, 1, 1.5, 2
    assert a.success_rate == 0.5 and a.mean_rank == pytest.approx(4 / 3)
    assert a.gap == 2.0 and a.median_wall_s == 2.5 and a.median_episodes == 42
    assert a.best_gains == pytest.approx(tuple(_paper_gains()))   # run 0 (first of two at 1.0)
    assert (by["c"].runs, by["c"].failed, by["c"].mean_rank) == (3, 1, pytest.approx(8 / 3))
    d = by["d"]                                      # only failed runs: an empty summary row
    assert (d.runs, d.failed, d.median_heldout, d.mean_rank, d.curves) == (0, 2, None, None,
                                                                          None)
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


def test_task_stats_of_done_rows_alone(rows, spec, st):
    done = [r for r in rows if r["status"] == "done"]
    alone = A.task_stats(spec, done, PAPER)          # no failed counts: done optimizers only
    assert [o.optimizer for o in alone.optimizers] == ["a", "b", "c"]
    assert alone.cd == st.cd and alone.pairs == st.pairs and alone.targets == st.targets
    assert [o.failed for o in alone.optimizers] == [0, 0, 0]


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
    assert summary[3]["median_heldout"] is None and summary[3]["failed"] == 2


@pytest.fixture
def no_statistics(monkeypatch):
    """Every statistic of stats.py raises: what still runs only formats."""
    def boom(*a, **k):
        raise AssertionError("a formatter computed a statistic")
    for name in ("paired_table", "mean_ranks", "friedman", "nemenyi_cd", "cd_groups",
                 "wilcoxon_pairs", "prob_improvement", "iqm", "iqm_ci", "iqr", "best_so_far",
                 "evals_to_target", "ecdf_band"):
        monkeypatch.setattr(S, name, boom)


def test_markdown_only_formats_the_stats(rows, st, no_statistics):
    with pytest.raises(AssertionError, match="computed a statistic"):   # the fixture bites
        A.task_stats(st.spec, [r for r in rows if r["status"] == "done"], PAPER)
    md = R.markdown([st], ["header"], [], list(F.FIGURES))
    lines = md.splitlines()
    table = [ln.split("|")[1].strip() for ln in lines if ln.startswith("| ")
             and ln.split("|")[1].strip() in ("a", "b", "c", "d", "random")]
    assert table[:4] == ["a", "b", "c", "d"]        # summary by median held-out, n/a last
    assert "Friedman chi^2 = 2.667, p = 0.264" in md
    assert "| a | - | 0.78 | " in md                 # P(a < b) = 7/9
    assert "groups with no significant difference: {a, b, c}." in md
    assert "| a | 100% / 8 | 0% / n/a | 100% / 3 | 100% / 8 |" in md   # 7.5 -> '8'
    assert "| d | 0 | 2 | n/a |" in md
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
    md = (tmp_path / "leaderboard.md").read_text()
    assert "### comparison" not in md and "## figures" not in md
