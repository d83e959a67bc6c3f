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
    assert V.tolerance("0.0056") == pytest.approx(5.6e-4)     # 10 % beats half a digit
    assert V.tolerance("98.5372%", percent=True) == pytest.approx(0.5)


def test_number_reproduced_within_tolerance():
    v = V.number_verdict("0.0056", [0.0058, 0.0059, 0.0060, 0.0061, 0.0062])
    assert v.verdict == V.REPRODUCED and v.ours.median == pytest.approx(0.0060)
    assert "within tolerance" in v.text()


def test_number_reproduced_inside_the_spread_only():
    v = V.number_verdict("0.3", [0.1, 0.2, 0.9, 1.0, 1.1])   # median 0.9, IQR [0.2, 1.0]
    assert abs(v.diff) > v.tol and v.verdict == V.REPRODUCED
    assert "inside our spread" in v.text()


def test_number_differs_by_how_much():
    v = V.number_verdict("0.0056", [0.0099, 0.0100, 0.0101])
    assert v.verdict == V.DIFFERS
    assert v.ratio == pytest.approx(0.0100 / 0.0056)
    assert v.diff == pytest.approx(0.0044)
    assert "1.79x" in v.text() and "+0.0044" in v.text()


def test_percent_numbers_use_percentage_points():
    assert V.number_verdict("98.5372%", [98.2, 98.1, 98.3]).verdict == V.REPRODUCED
    v = V.number_verdict("98.5372%", [97.0, 96.9, 97.1], percent=True)
    assert v.verdict == V.DIFFERS and v.text(percent=True) == "differs by -1.54 pp"


def test_diverged_seeds_are_excluded_and_all_diverged_is_a_verdict():
    s = V.summarize([1.0, 2.0, 3.0, 1e6], diverged=[False, False, False, True])
    assert (s.median, s.n, s.n_div) == (2.0, 3, 1)
    v = V.number_verdict("0.1", [0.1, 0.1], diverged=[True, True])
    assert v.verdict == V.DIVERGED and v.ours.n == 0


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
    assert V.order_verdict(a, b).verdict == V.UNDECIDED
    a3, b3 = _pairs(-0.5, n=3)                                   # 3 seeds: p >= 0.25
    assert V.order_verdict(a3, b3).verdict == V.UNDECIDED


def test_holm_over_the_family_can_undecide_a_single_pass():
    a, b = _pairs(-0.5, n=6)          # exact two-sided p = 2 / 64 = 0.03125 alone
    assert V.order_verdict(a, b).verdict == V.HOLDS
    fam = V.order_family([(a, b), (a, b)], lower=True)   # Holm: 2 x 0.03125 > 0.05
    assert [f.verdict for f in fam] == [V.UNDECIDED, V.UNDECIDED]


def test_combine_and_interval_claims():
    h, n, u = (V.OrderVerdict(x, 0.01, 0.0, 10) for x in (V.HOLDS, V.NOT_HOLDS, V.UNDECIDED))
    assert V.combine([h, h]) == V.HOLDS
    assert V.combine([h, u]) == V.UNDECIDED
    assert V.combine([h, n, u]) == V.NOT_HOLDS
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
    assert an.numbers[("robustness", "ladrc")].verdict == V.DIFFERS   # 97 vs 99.1 %
    an2 = A.analyse_case3(_case3_payload((0.0067, 0.0181, 0.0022)), s)   # LADRC best
    cl2 = {c.id: c for c in an2.claims}
    assert cl2["t3-order-rmse"].verdict == V.NOT_HOLDS
    assert cl2["t3-ratio-ladrc"].verdict == V.DIFFERS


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
            assert re.search(r"\| (reproduced|differs|diverged)", rows[0]), rows[0]
    for claim in ("66.67%", "81.16%", "0.002", "0.014", "0.005", "slightly weaker"):
        assert claim in text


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
