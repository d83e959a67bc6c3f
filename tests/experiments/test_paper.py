"""`quadatt paper`: the verdict rules on synthetic inputs, and the quick report end to end."""
from __future__ import annotations

import os
import re
import sqlite3
import time

import numpy as np
import pytest

from experiments.cli import main
from experiments.paper import analysis as A
from experiments.paper import cases as C
from experiments.paper import report as R
from experiments.paper import verdict as V


# ------------------------------------------------------------------------------------------------
# numbers
# ------------------------------------------------------------------------------------------------
def test_tolerance_is_relative_or_half_a_printed_digit():
    assert V.half_unit("0.002") == pytest.approx(5e-4)
    assert V.half_unit("0.0056") == pytest.approx(5e-5)
    assert V.tolerance("0.002") == pytest.approx(5e-4)        # half a digit beats 10 %
    assert V.tolerance("0.0056", "rmse") == pytest.approx(5.6e-4)   # 10 % beats half a digit
    # ME: a tenth of the paper's spread between controllers (0.1005-0.1027), not 10 % (0.01)
    assert V.tolerance("0.1006", "me") == pytest.approx(2e-4)
    assert V.tolerance("98.5372%", "robustness") == pytest.approx(0.2)
    with pytest.raises(ValueError, match="unknown quantity 'rmsd'"):
        V.tolerance("0.1", "rmsd")
    for q, t in V.TOLERANCES.items():     # each tolerance says why
        assert len(t.why) > 30, q


def test_number_reproduced_within_tolerance():
    v = V.number_verdict("0.0056", [0.0058, 0.0059, 0.0060, 0.0061, 0.0062], quantity="rmse")
    assert v.verdict == V.REPRODUCED and v.ours.median == pytest.approx(0.0060)
    assert v.text() == "reproduced (within 0.00056 rad)"


def test_a_reproduced_verdict_never_comes_from_the_spread():
    v = V.number_verdict("0.3", [0.1, 0.2, 0.9, 1.0, 1.1])   # median 0.9, IQR [0.2, 1.0]
    assert v.ours.q25 <= 0.3 <= v.ours.q75 and abs(v.diff) > v.tol
    assert v.verdict == V.DIFFERS
    # a noisier sample with the same median is no closer
    wide = V.number_verdict("0.3", [0.001, 0.01, 0.9, 10.0, 100.0])
    assert wide.verdict == V.DIFFERS and wide.ours.median == 0.9
    # ME: 0.1 rad against the paper's 0.1006 is 0.0006 off, three tolerances
    assert V.number_verdict("0.1006", [0.1, 0.1, 0.1], quantity="me").verdict == V.DIFFERS
    assert V.number_verdict("0.1006", [0.1005, 0.1007], quantity="me").verdict == V.REPRODUCED


def test_number_differs_by_how_much():
    v = V.number_verdict("0.0056", [0.0099, 0.0100, 0.0101])
    assert v.verdict == V.DIFFERS
    assert v.ratio == pytest.approx(0.0100 / 0.0056)
    assert v.diff == pytest.approx(0.0044)
    assert "1.79x" in v.text() and "+0.0044" in v.text()


def test_percent_numbers_use_percentage_points():
    assert V.number_verdict("98.5372%", [98.4, 98.5, 98.6],
                            quantity="robustness").verdict == V.REPRODUCED
    v = V.number_verdict("98.5372%", [98.2, 98.1, 98.3], quantity="robustness")
    assert v.verdict == V.DIFFERS and v.text() == "differs by -0.34 pp"


def test_failed_seeds_are_counted_and_all_failed_is_a_verdict():
    s = V.summarize([1.0, 2.0, 3.0, 1e6], diverged=[False, False, False, True])
    assert (s.median, s.n, s.n_div) == (2.0, 3, 1)
    worst = V.summarize([1.0, 2.0, 3.0, 1e6], [False, False, False, True], failed_as=np.inf)
    assert (worst.median, worst.q75) == (2.5, np.inf)      # the failure is the worst value
    v = V.number_verdict("0.1", [0.1, 0.1], diverged=[True, True], failure="yaw, t 0.4 s")
    assert v.verdict == V.ALL_FAILED and v.ours.n == 0
    assert v.text() == "all failed (yaw, t 0.4 s)"


# ------------------------------------------------------------------------------------------------
# orderings
# ------------------------------------------------------------------------------------------------
def _pairs(shift, n=10, seed=0):
    rng = np.random.default_rng(seed)
    b = rng.uniform(1.0, 2.0, n)
    return b + shift + 1e-3 * rng.standard_normal(n), b


def test_ordering_holds_when_a_is_lower_on_every_pair():
    a, b = _pairs(-0.5)
    v = V.order_verdict(a, b, lower=True)
    assert v.verdict == V.HOLDS and v.p_holm < 0.01 and v.median_diff == pytest.approx(-0.5,
                                                                                       abs=0.01)
    assert V.order_verdict(a, b, lower=False).verdict == V.NOT_HOLDS


def test_ordering_does_not_hold_when_a_is_higher():
    a, b = _pairs(+0.5)
    assert V.order_verdict(a, b, lower=True).verdict == V.NOT_HOLDS


def test_ordering_undecided_inside_the_spread():
    rng = np.random.default_rng(3)
    b = rng.uniform(1.0, 2.0, 10)
    a = b + np.array([1, -1] * 5) * rng.uniform(0.1, 0.2, 10)   # no consistent sign
    v = V.order_verdict(a, b)
    assert v.verdict == V.UNDECIDED and v.floor == pytest.approx(2 / 1024)


def test_a_sample_that_cannot_decide_is_underpowered_not_undecided():
    a3, b3 = _pairs(-0.5, n=3)                                   # 3 seeds: p >= 0.25
    v = V.order_verdict(a3, b3)
    assert v.verdict == V.UNDERPOWERED and v.floor == 0.25
    assert v.text() == "underpowered (3 pairs: smallest p 0.25)"
    a, b = _pairs(-0.5, n=6)          # exact two-sided p = 2 / 64 = 0.03125 alone
    assert V.order_verdict(a, b).verdict == V.HOLDS
    fam = V.order_family([(a, b), (a, b)], lower=True)   # Holm: 2 x 0.03125 > 0.05
    assert [f.verdict for f in fam] == [V.UNDERPOWERED, V.UNDERPOWERED]
    assert fam[0].floor == pytest.approx(0.0625)
    # failed on both sides in 8 of 10 pairs: 2 informative pairs left, smallest p 0.5
    a, b = _pairs(-0.5, n=10)
    a[:8] = b[:8] = np.inf
    v = V.order_verdict(a, b)
    assert (v.verdict, v.n, v.informative, v.floor) == (V.UNDERPOWERED, 10, 2, 0.5)


def test_failures_are_the_worst_and_all_failed_is_its_own_word():
    a, b = _pairs(-0.5, n=10)
    b[:] = V.with_failures(b, np.ones(10, bool))     # b failed everywhere: a is lower
    assert V.order_verdict(a, b).verdict == V.HOLDS
    both = V.order_verdict(np.full(10, np.inf), np.full(10, np.inf))
    assert both.verdict == V.ALL_FAILED and both.text() == "all failed (10 of 10 pairs)"
    # robustness (higher is better): a failure is -inf
    np.testing.assert_array_equal(V.with_failures([1.0, 2.0], [True, False], worse_high=False),
                                  [-np.inf, 2.0])


def test_combine_and_interval_claims():
    h, n, u = (V.OrderVerdict(x, 0.01, 0.0, 10) for x in (V.HOLDS, V.NOT_HOLDS, V.UNDECIDED))
    w, f = (V.OrderVerdict(x, 1.0, 0.0, 3) for x in (V.UNDERPOWERED, V.ALL_FAILED))
    assert V.combine([h, h]) == V.HOLDS
    assert V.combine([h, u]) == V.UNDECIDED
    assert V.combine([h, n, u]) == V.NOT_HOLDS
    assert V.combine([h, w]) == V.UNDERPOWERED and V.combine([u, w]) == V.UNDERPOWERED
    assert V.combine([f, f]) == V.ALL_FAILED and V.combine([h, f]) == V.ALL_FAILED
    assert V.combine([f, w]) == V.UNDERPOWERED
    assert V.combine([h, V.HOLDS_IN_PART]) == V.HOLDS_IN_PART
    grid = [0.01, 0.1, 1, 10, 100]
    assert V.interval_claim(grid, [h, h, h, n, n], 0.01, 1) == V.HOLDS
    assert V.interval_claim(grid, [h, h, h, n, n], 1, 100) == V.NOT_HOLDS
    assert V.interval_claim(grid, [h, h, h, n, n], 2, 5) == V.UNDECIDED   # no grid point


def test_crossing_amplitude_log_interpolated():
    grid = [0.01, 0.1, 1.0, 10.0, 100.0]
    assert V.crossings(grid, [1, 1, 0.5, -0.5, -1], [0] * 5) == [pytest.approx(10 ** 0.5)]
    assert V.crossings(grid, [1, 2, 3, 4, 5], [0] * 5) == []


def _case3_payload(rmse, n=10, seed=0):
    rng = np.random.default_rng(seed)
    out = {}
    for c, r in zip(C.CONTROLLERS, rmse, strict=True):
        out[c] = [{"diverged": False, "rmse": r * (1 + 0.01 * rng.standard_normal()),
                   "me": 0.1, "mean_e": 1e-4, "robustness": 97.0 + rng.standard_normal() * 0.01,
                   "robustness_ps": 96.5, "peak_u": [1.0, 1.0, 1.0]} for _ in range(n)]
    return {"seeds": list(range(n)), "controllers": out}


def test_case3_analysis_orders_and_ratios_on_synthetic_results():
    s = C.settings(C.get_config(True))[0]
    an = A.analyse_case3(_case3_payload((0.0056, 0.0084, 0.0069)), s)
    cl = {c.id: c for c in an.claims}
    assert cl["t3-order-rmse"].verdict == V.HOLDS
    assert cl["t3-ratio-smc-leso"].verdict == V.REPRODUCED          # 66.7 %
    assert cl["t3-ratio-ladrc"].verdict == V.REPRODUCED             # 81.2 %
    assert an.numbers[("rmse", "ladrc")].verdict == V.REPRODUCED
    assert an.numbers[("robustness", "ladrc")].verdict == V.DIFFERS   # 96.5 vs 99.1 %
    an2 = A.analyse_case3(_case3_payload((0.0067, 0.0181, 0.0022)), s)   # LADRC best
    cl2 = {c.id: c for c in an2.claims}
    assert cl2["t3-order-rmse"].verdict == V.NOT_HOLDS
    assert cl2["t3-ratio-ladrc"].verdict == V.DIFFERS


def test_a_lost_run_names_the_channel_that_lost_control():
    import quad_att_env as qa

    # the assumed limits: the unsigned yaw gust of eq. (7) (2.1 N m at x10) against 0.30 N m
    # of yaw authority; roll would track
    lim = next(x for x in C.settings(C.get_config(True)) if x.key == "paper-limit")
    res = qa.make_task("paper-cosine", controller="ladrc", **lim.overrides()).simulate(
        qa.paper_gains("ladrc"), seed=0)
    rec = C._episode_record(res, "roll")
    assert rec["diverged"] and rec["channel"] == "yaw" and 0.0 < rec["t_div"] < 1.0
    rp = next(x for x in C.settings(C.get_config(True)) if x.key == "rp-limit")
    ok = qa.make_task("paper-cosine", controller="ladrc", **rp.overrides()).simulate(
        qa.paper_gains("ladrc"), seed=0)
    assert C.lost_channel(ok) is None and C._episode_record(ok, "roll")["channel"] is None


# ------------------------------------------------------------------------------------------------
# the quick report end to end
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    t0 = time.perf_counter()
    rc = main(["paper", "--quick", "--out", str(out), "--store", str(out / "p.db")])
    return out, rc, time.perf_counter() - t0


def test_quick_runs_end_to_end_under_two_minutes(quick):
    out, rc, wall = quick
    assert rc == 0
    assert wall < 120.0, wall
    names = set(os.listdir(out))
    assert {"REPORT.md", "claims.csv", "case3.csv", "case2.csv", "case1_runs.csv",
            "fig3_iteration.png", "fig8_robustness.png", "fig9-10_case3.png"} <= names
    assert sum(os.path.getsize(out / f) for f in names if f != "p.db") < 2_000_000
    with sqlite3.connect(out / "p.db") as db:
        n_runs = db.execute("SELECT COUNT(*) FROM runs WHERE status='done'").fetchone()[0]
    paper, ours = C.case1_optimizers()
    assert n_runs == 2 * len(paper + ours)     # quick: 2 runs of every AFOA/FOA reading + IGA


def test_every_table3_number_appears_with_a_verdict(quick):
    text = (quick[0] / "REPORT.md").read_text()
    assert "QUICK" in text.splitlines()[0]
    for m, printed in R.TABLE3.items():
        for c, p in zip(C.CONTROLLERS, printed, strict=True):
            rows = [ln for ln in text.splitlines()
                    if ln.startswith(f"| Table 3 {R.METRIC_LABEL[m]}, {c} | {p} |")]
            assert len(rows) == 1, (m, c)
            assert re.search(r"\| (reproduced|differs|all failed)", rows[0]), rows[0]
    for claim in ("66.67%", "81.16%", "0.002", "0.014", "0.005", "only slightly"):
        assert claim in text
    # 2 runs and 3 seeds decide nothing, and the report says so in its own word
    assert "underpowered (smallest p 1)" in text and "| undecided |" not in text


def test_report_only_rebuilds_the_same_report_without_running(quick, capsys):
    out = quick[0]
    before = (out / "REPORT.md").read_text()
    with sqlite3.connect(out / "p.db") as db:
        n0 = db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        e0 = db.execute("SELECT COUNT(*) FROM paper_evals").fetchone()[0]
    assert main(["paper", "--quick", "--out", str(out), "--store", str(out / "p.db"),
                 "--report-only"]) == 0
    assert "to run" not in capsys.readouterr().out
    assert (out / "REPORT.md").read_text() == before
    with sqlite3.connect(out / "p.db") as db:
        assert db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == n0
        assert db.execute("SELECT COUNT(*) FROM paper_evals").fetchone()[0] == e0


@pytest.mark.parametrize("argv,msg", [(["--runs", "0"], "argument --runs: must be"),
                                      (["--workers", "0"], "argument --workers: must be"),
                                      (["--seed", "-1"], "argument --seed: must be")])
def test_bad_arguments_exit_2_with_the_value(tmp_path, capsys, argv, msg):
    assert main(["paper", "--quick", "--out", str(tmp_path)] + argv) == 2
    err = capsys.readouterr().err
    assert msg in err and argv[1] in err
