"""The paper report's structure: claim analyses on synthetic results with known verdicts,
sensitivity flips, and writers that only format (run with every test disabled) and return
what they wrote. A small synthetic store stands in for `quadatt paper` (no optimizer runs)."""
from __future__ import annotations

import csv
import dataclasses
import os
from types import SimpleNamespace

import numpy as np
import pytest

from experiments.leaderboard import stats as S
from experiments.leaderboard.specs import TASKS
from experiments.paper import analysis as A
from experiments.paper import cases as C
from experiments.paper import claims as CL
from experiments.paper import figures as F
from experiments.paper import report as R
from experiments.paper import verdict as V
from experiments.runtime.store import RunRow, Store

AMPS = [0.01, 0.1, 1.0, 10.0, 100.0]
RUNS = 8
CFG = C.get_config(True, RUNS)


# ------------------------------------------------------------------------------------------------
# synthetic results
# ------------------------------------------------------------------------------------------------
def case2_payload(n=10, diverged=()):
    """LESO robustness 90 - 5 log10(a) + 0.1 s on seed s; ESO 1 + 0.01 s points above it for
    a <= 1 and as much below for a >= 10 (paired by seed). ``diverged``: (observer, amp, seed)."""
    obs = {"leso": [], "eso": []}
    for a in AMPS:
        base = [90 - 5 * np.log10(a) + 0.1 * s for s in range(n)]
        sign = 1.0 if a <= 1 else -1.0
        for o, vals in (("leso", base), ("eso", [b + sign * (1 + 0.01 * s)
                                                 for s, b in enumerate(base)])):
            obs[o].append([{"robustness": v, "robustness_ps": v - 0.5,
                            "diverged": (o, a, s) in diverged} for s, v in enumerate(vals)])
    return {"seeds": list(range(n)), "amplitudes": AMPS, "observers": obs}


def case3_payload(rmse=(0.0056, 0.0084, 0.0069), n=10):
    rng = np.random.default_rng(0)
    out = {c: [{"diverged": False, "rmse": r * (1 + 0.01 * rng.standard_normal()), "me": 0.1,
                "mean_e": 1e-4, "robustness": 97.0 + 0.01 * rng.standard_normal(),
                "robustness_ps": 96.5, "peak_u": [1.0 + 0.1 * k, 1.0, 1.0]}
               for k in range(n)] for c, r in zip(C.CONTROLLERS, rmse, strict=True)}
    return {"seeds": list(range(n)), "controllers": out}


FINAL = {"afoa": 0.006, "foa": 0.042, "iga": 0.015}   # sums; / 3 = Fig. 3's 0.002, 0.014, 0.005


def case1_rows(spec, runs=RUNS):
    gains = [float(g) for g in _paper_gains()]
    rows = []
    for o, f in FINAL.items():
        for r in range(runs):
            c = f * (1 + 0.01 * r)
            rows.append(RunRow(cell_id=f"{o}-{r}", task=spec.name, optimizer=o, run=r,
                               status="done", budget=CFG.budget, evaluations=CFG.budget,
                               final_cost=c, heldout_cost=1.1 * c, wall_s=1.0,
                               history=[(1, 10 * c), (CFG.budget, c)], train_seeds=[2 * r],
                               best_gains=[g * (1 + 0.001 * r) for g in gains],
                               optimizer_seed=r, started="2026-01-01T00:00:00",
                               ended=f"2026-01-01T00:0{r}:30"))
    return rows


def _paper_gains():
    import quad_att_env as qa

    return qa.paper_gains("nftsmc-leso")


# ------------------------------------------------------------------------------------------------
# claim analyses
# ------------------------------------------------------------------------------------------------
def test_case1_claims_and_normalisations_by_hand():
    rows = case1_rows(TASKS["paper-step"])
    train = {r: 0.006 for r in range(RUNS)}
    cl = {c.id: c for c in A.analyse_case1(rows, train, form="mean").claims}
    # channel mean: AFOA's median 0.002 x 1.035, within half a printed digit (0.0005)
    assert cl["fig3-afoa"].verdict == V.REPRODUCED
    assert cl["fig3-afoa"].verdict_text == "reproduced (within 0.0005)"
    assert cl["fig3-ratio-foa"].ours == "14.3%" and cl["fig3-ratio-iga"].ours == "40%"
    # AFOA below FOA and IGA on all 8 runs: exact p = 2 / 2^8 each, Holm x 2 = 0.0156
    assert cl["fig3-superior"].verdict == V.HOLDS
    assert "Holm p 0.016, smallest reachable 0.016" in cl["fig3-superior"].ours
    six = {c.id: c for c in A.analyse_case1(rows, train, runs=set(range(6))).claims}
    assert six["fig3-superior"].verdict == V.UNDERPOWERED    # Holm: 2 x 2 / 64 > 0.05
    assert six["fig3-superior"].note == "smallest p 0.062"
    rel = {c.id: c for c in A.analyse_case1(rows, train, form="relative").claims}
    assert rel["fig3-afoa"].ours.startswith("1.035 ")          # cost / Table 2's 0.006
    assert rel["fig3-afoa"].verdict == V.DIFFERS
    sums = A.analyse_case1(rows, train, form="sum")
    np.testing.assert_allclose(sums.values["afoa"], 0.006 * (1 + 0.01 * np.arange(RUNS)))
    assert sums.claims[0].readings == ("#18", "#23", "#24", "#26", "#27")   # AFOA's step law
    assert {c.id: c.readings for c in sums.claims}["fig3-foa"] == ("#18", "#23", "#26")


def test_the_scale_free_afoa_is_judged_beside_the_printed_one():
    # afoa-scaled: FOA's cost x (1 +- 0.001), the sign alternating over the 8 runs (no
    # direction: undecided, though 8 runs could decide: Holm floor 2 x 2 / 256); above IGA in
    # every run (does not hold). "superior to both" then does not hold.
    rows = case1_rows(TASKS["paper-step"])
    scaled = [dataclasses.replace(r, optimizer="afoa-scaled", cell_id="s" + r.cell_id,
                                  final_cost=r.final_cost * (1 + 0.001 * (-1) ** r.run))
              for r in rows if r.optimizer == "foa"]
    train = {r: 0.006 for r in range(RUNS)}
    cl = {c.id: c for c in A.analyse_case1(rows + scaled, train).claims}
    sup = cl["fig3-superior-scaled"]
    assert sup.claim.startswith("AFOA, scale-free reading (afoa-scaled, ours) is superior to "
                                "FOA and IGA (paired Wilcoxon + Holm on 8 runs)")
    assert sup.verdict == V.NOT_HOLDS
    assert sup.ours.startswith("vs FOA: undecided (") and "; vs IGA: does not hold (" in sup.ours
    assert "smallest reachable 0.016" in sup.ours
    assert sup.readings == cl["fig3-superior"].readings == ("#18", "#23", "#24", "#26", "#27")
    # the printed AFOA is judged on its own runs, as without the scale-free rows
    alone = {c.id: c for c in A.analyse_case1(rows, train).claims}
    assert cl["fig3-superior"] == alone["fig3-superior"] and cl["fig3-superior"].verdict == V.HOLDS
    assert "fig3-superior-scaled" not in alone
    # IGA is named as our reconstruction wherever a claim names it
    assert cl["fig3-iga"].claim == "minimum cost of IGA (our reconstruction) (Fig. 3)"
    assert "IGA: our reconstruction" in cl["fig3-ratio-iga"].claim


def test_case2_claims_orders_crossing_and_trend():
    s = C.settings(CFG)[0]
    an = A.analyse_case2(case2_payload(), s)
    cl = {c.id: c for c in an.claims}
    # every amplitude: one sign on 10 seeds, exact p = 2 / 1024, Holm over 5 amplitudes
    assert [v.verdict for v in an.per] == [V.HOLDS] * 3 + [V.NOT_HOLDS] * 2
    assert all(v.p_holm == pytest.approx(5 * 2 / 1024) for v in an.per)
    assert cl["fig8-eso-low"].verdict == V.HOLDS and cl["fig8-leso-high"].verdict == V.HOLDS
    assert cl["fig8-decrease"].verdict == V.HOLDS
    # medians differ by -+1.045 at 1 and 10: the curves cross half way in log10
    assert an.cross == (pytest.approx(10 ** 0.5),)
    # per sample (the printed eq. (51), 0.5 below the continuous form in this payload)
    assert an.leso[0].median == pytest.approx(99.95) and an.eso[0].median == pytest.approx(
        100.995)
    assert (an.n_failed, an.first_failed) == (0, None)
    assert cl["fig8-eso-low"].readings == ("#3", "#4", "#17", "#21", "#22", "#26")
    assert [t.verdict for t in an.trends] == [V.HOLDS, V.HOLDS]       # rho -1 on every seed
    assert an.trends[0].p == pytest.approx(2 / 1024) and an.trends[0].flat_from is None
    bad = A.analyse_case2(case2_payload(diverged={("eso", 100.0, 3), ("leso", 10.0, 0)}), s)
    assert (bad.n_failed, bad.first_failed) == (2, 10.0)
    assert bad.eso[-1].n_div == 1 and bad.eso[-1].n == 9
    # every ESO seed lost control at 100: that amplitude is named, the range is the rest's
    # (per sample LESO 90 - 5 log10(a) + 0.1 s - 0.5: medians 84.95 at 10, 79.95 at 100; ESO
    # 1.045 below at 10)
    dead = A.analyse_case2(case2_payload(diverged={("eso", 100.0, k) for k in range(10)}), s)
    high = {c.id: c for c in dead.claims}["fig8-leso-high"]
    assert high.ours.startswith("median LESO 79.95-84.95, ESO 83.91-83.91 (all failed at 100) %")
    assert high.verdict == V.HOLDS       # a lost run is the worst: LESO is above it at 100


def test_a_flat_tail_is_said_so():
    # LESO and ESO stop moving from amplitude 1 on (every seed within 0.2 pp over 1, 10,
    # 100): the decrease holds in part, up to where the tail starts
    pay = case2_payload()
    for o in ("leso", "eso"):
        at1 = pay["observers"][o][2]
        for i, drop in ((3, 0.05), (4, 0.1)):
            pay["observers"][o][i] = [{**r, "robustness_ps": r["robustness_ps"] - drop}
                                      for r in at1]
    an = A.analyse_case2(pay, C.settings(CFG)[0])
    assert [t.verdict for t in an.trends] == [V.HOLDS_IN_PART] * 2
    assert [t.flat_from for t in an.trends] == [1.0, 1.0]
    cl = {c.id: c for c in an.claims}["fig8-decrease"]
    assert cl.verdict == V.HOLDS_IN_PART
    assert cl.shown == "holds in part: decreasing, flat from 1 (LESO), 1 (ESO)"
    # a 0.3 pp drop over the tail is more than the tolerance: no flat tail
    assert V.flat_tail(np.log10(AMPS), np.array([[3.0], [2.0], [1.0], [0.85], [0.7]])) is None


def test_case3_failures_name_the_channel_and_are_all_failed():
    pay = case3_payload()
    for c in C.CONTROLLERS:
        pay["controllers"][c] = [{**r, "diverged": True, "channel": "yaw", "t_div": 0.4 + 0.01 * k}
                                 for k, r in enumerate(pay["controllers"][c])]
    an = A.analyse_case3(pay, C.settings(CFG)[0])
    cl = {c.id: c for c in an.claims}
    assert an.failures["ladrc"] == "yaw, t 0.4-0.49 s" and an.reproduced == 0
    assert cl["t3-rmse-ladrc"].shown == "all failed (yaw, t 0.4-0.49 s)"
    assert cl["t3-order-rmse"].verdict == V.ALL_FAILED
    assert cl["t3-order-rmse"].note == "yaw, t 0.4-0.49 s"
    assert cl["t3-ratio-ladrc"].verdict == V.ALL_FAILED


def test_a_crashed_case1_run_is_the_worst_of_its_run():
    rows = case1_rows(TASKS["paper-step"])
    i0 = next(i for i, r in enumerate(rows) if r.optimizer == "afoa" and r.run == 0)
    rows[i0] = dataclasses.replace(rows[i0], status="failed", final_cost=None,
                                   heldout_cost=None)
    train = {r: 0.006 for r in range(RUNS)}
    cl = {c.id: c for c in A.analyse_case1(rows, train).claims}
    assert cl["fig3-afoa"].ours.endswith("(1 of 8 failed)")
    # AFOA still lower in 7 runs, but its crash is the largest difference of the 8: p > 0.05
    sup = cl["fig3-superior"]
    assert sup.verdict == V.UNDECIDED
    row = {s.optimizer: s for s in A.case1_summary(rows, train, 0.0066)}["afoa"]
    assert (row.runs, row.failed, row.final_sum.n_div) == (7, 1, 1)
    assert row.final_sum.median == pytest.approx(0.006 * 1.045)   # of 7 runs and +inf


def test_case3_peaks_and_reproduced_count():
    an = A.analyse_case3(case3_payload(), C.settings(CFG)[0])
    assert an.peak_roll["ladrc"].median == pytest.approx(1.45)     # 1.0 + 0.1 x median(0..9)
    # RMSE within 10 % (3); ME 0.1 vs 0.1006/0.1027/0.1005, all more than 0.0002 off (0);
    # MeanE 1e-4 vs 0.0002 .. (0); robustness per sample 96.5 % vs 98.54/97.00/99.10 % (0)
    assert an.reproduced == 3
    cl = {c.id: c for c in an.claims}
    # RMSE lower on all 10 seeds: exact p 2 / 1024, Holm over the 6 orderings; ME all equal
    assert cl["t3-order-rmse"].verdict == V.HOLDS and cl["t3-order-me"].verdict == V.UNDECIDED
    assert cl["t3-order-rmse"].readings == ("#3", "#13", "#15", "#16", "#19", "#20", "#22",
                                            "#26")
    assert cl["t3-rmse-ladrc"].readings == ("#3", "#16", "#20", "#22", "#26")
    # robustness: the ordering is a test, "slightly" a number (0.56 pp within 0.2 pp)
    assert cl["t3-robust-gap"].paper == "0.56 pp" and cl["t3-robust-gap"].verdict == V.DIFFERS


def test_sensitivity_groups_flips_by_the_new_verdict():
    def c(cid, v):
        return CL.claim(cid, cid, "p", "o", v)

    base = [c("fig3-afoa", V.REPRODUCED), c("fig8-eso-low", V.HOLDS)]
    case1 = SimpleNamespace(variants=(
        SimpleNamespace(label="summary", claims={}),
        SimpleNamespace(label="sum", claims={"fig3-afoa": c("fig3-afoa", V.DIFFERS)}),
        SimpleNamespace(label="relative", claims={"fig3-afoa": c("fig3-afoa", V.REPRODUCED)}),
        SimpleNamespace(label="half", claims={}),
        SimpleNamespace(label="rerun", claims={"fig3-afoa": c("fig3-afoa", V.DIFFERS)})))
    case2 = {k: SimpleNamespace(claims=(c("fig8-eso-low", v),)) for k, v in (
        ("printed", V.HOLDS), ("sign", V.NOT_HOLDS), ("filtered", V.UNDECIDED),
        ("rp-limit", V.NOT_HOLDS))}
    case2["first-3-seeds"] = SimpleNamespace(claims=(CL.claim(
        "fig8-eso-low", "t", "p", "o", V.UNDERPOWERED, note="smallest p 0.25"),))
    case2["paper-limit"] = SimpleNamespace(claims=(CL.claim(
        "fig8-eso-low", "t", "p", "o", V.ALL_FAILED, note="yaw, t 0.4 s"),))
    flips, opened, rows = A.sensitivity(base, case1, case2, {}, "printed")
    # a change decides the claim otherwise; what cannot decide is listed apart, in its words
    assert flips == {"fig3-afoa": "differs under sum, rerun",
                     "fig8-eso-low": "does not hold under sign, rp-limit"}
    assert opened == {"fig8-eso-low": "undecided under filtered; underpowered under "
                                      "first-3-seeds (smallest p 0.25); all failed under "
                                      "paper-limit (yaw, t 0.4 s)"}
    assert [(k, x.verdict) for k, x in rows] == [
        ("sum", V.DIFFERS), ("relative", V.REPRODUCED), ("rerun", V.DIFFERS),
        ("printed", V.HOLDS), ("sign", V.NOT_HOLDS), ("filtered", V.UNDECIDED),
        ("rp-limit", V.NOT_HOLDS), ("first-3-seeds", V.UNDERPOWERED),
        ("paper-limit", V.ALL_FAILED)]
    # an undecided baseline is changed by a setting that decides it, not by one that cannot
    und = [c("fig8-eso-low", V.UNDERPOWERED)]
    f2, o2, _ = A.sensitivity(und, None, case2, {}, "printed")
    assert f2 == {"fig8-eso-low": "does not hold under sign, rp-limit"}
    assert o2 == {}


def test_claims_are_frozen_with_their_rows():
    cl = CL.claim("t3-ratio-ladrc", "ratio", "81.16%", "80%", V.DIFFERS, "differs: 0.99x")
    assert cl.readings == ("#3", "#13", "#15", "#16", "#20", "#22", "#26")
    assert cl.shown == "differs: 0.99x"
    assert cl.row() == {"id": "t3-ratio-ladrc", "claim": "ratio", "paper": "81.16%",
                        "ours": "80%", "verdict": "differs: 0.99x",
                        "rests_on": "#3 #13 #15 #16 #20 #22 #26"}
    assert CL.claim("x-1", "t", "p", "o", V.HOLDS).shown == V.HOLDS
    with pytest.raises(dataclasses.FrozenInstanceError):
        cl.verdict = V.HOLDS


def test_order_reversal_and_trend_rule():
    v = V.OrderVerdict(V.HOLDS, 0.01, -0.5, 10)
    assert v.reversed() == V.OrderVerdict(V.NOT_HOLDS, 0.01, 0.5, 10)
    assert V.OrderVerdict(V.UNDECIDED, 0.3, 0.1, 3).reversed().verdict == V.UNDECIDED
    x = np.arange(5.0)
    seeds = 0.01 * np.arange(8)                                        # 8 seeds, one offset each
    down = -x[:, None] + seeds[None, :]
    t = V.trend_verdict(x, down)
    assert (t.verdict, t.rho, t.n, t.p) == (V.HOLDS, pytest.approx(-1.0), 8,
                                            pytest.approx(2 / 256))
    assert V.trend_verdict(x, -down).verdict == V.NOT_HOLDS
    assert V.trend_verdict(x, down[:, :3]).verdict == V.UNDERPOWERED   # 3 seeds: p >= 0.25
    # a curve constant on every seed has no trend; flat everywhere does not decrease
    assert V.trend_verdict(x, np.ones((5, 8))).verdict == V.NOT_HOLDS


# ------------------------------------------------------------------------------------------------
# a synthetic store: analysis, then writers with the tests disabled
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_store(tmp_path_factory):
    d = tmp_path_factory.mktemp("paper_synth")
    spec = TASKS["paper-step"].with_horizon(0.2)
    store = Store(str(d / "p.db"))
    rows = case1_rows(spec)
    for r in rows:
        store.put_run(dataclasses.replace(r, task_spec=spec.to_json()))
    s = C.settings(CFG)[0]
    for case, n, amps, payload in (("case3", CFG.seeds3, None, case3_payload()),
                                   ("case2", CFG.seeds2, CFG.amplitudes, case2_payload())):
        key, kspec = C.eval_key(case, s, n, amps)
        C.put_eval(store, key, case, s, kspec, payload, 30.0)
    cells_by = {"main": [SimpleNamespace(id=r.cell_id) for r in rows]}
    refs = {"main": {"heldout": 0.0066, "train": {r: 0.006 for r in range(RUNS)}}}
    yield store, cells_by, {"main": spec}, refs, d
    store.close()


def test_analysis_of_the_store(paper_store, analysed):
    store, an = paper_store[0], analysed
    assert (an.n_cells, an.n_done, an.base) == (24, 24, "printed")
    assert set(an.case2) == set(an.case3) == {"printed", "continuous"}   # same block
    assert len(an.missing) == sum(len(s.cases) for s in an.settings[2:])
    assert [s.key for s in an.settings[:2]] == ["printed", "continuous"]
    ids = [c.id for c in an.summary]
    assert ids[:6] == ["fig3-afoa", "fig3-foa", "fig3-iga", "fig3-ratio-foa", "fig3-ratio-iga",
                       "fig3-superior"]
    assert ids[6:9] == ["fig8-eso-low", "fig8-leso-high", "fig8-decrease"] and len(ids) == 28
    assert [b.label for b in an.case1.best] == ["afoa", "foa", "iga", "overall"]
    assert [b.label for b in an.case1.responses] == ["afoa"]          # overall best is AFOA's
    # AFOA ranks first in all 8 runs: the control families are it; 3 pairs on 8 runs can
    # reject (3 x 2 / 256 < 0.05), so the all-pairs family is tested too
    best, table2, allp = an.case1.families
    assert an.case1.ours == () and best.control == "afoa" and len(allp.tests) == 3
    # the Table 2 gains (0.006 on every training scenario) against each optimizer: AFOA's
    # 0.006 x (1 + 0.01 r) is above it in 7 of 8 runs and ties in run 0
    t2 = {w.b: w for w in table2.tests}
    assert table2.control == "Table 2 gains" and table2.size == 3
    assert t2["afoa"].n == 8 and t2["foa"].p_holm < 0.05
    assert allp.floor == pytest.approx(3 * 2 / 256) and all(w.p_holm < 0.05 for w in allp.tests)
    assert an.case1.ref_train_median == 0.006
    assert store.block_stats() == (2, 60.0)
    # continuous robustness is 0.5 above the per-sample one: the Case 2 verdicts stay
    assert "fig8-eso-low" not in an.flips
    # the first 4 of 8 runs cannot decide AFOA's claim: underpowered, not a change
    assert "fig3-superior" not in an.flips
    assert an.open["fig3-superior"] == "underpowered under first 4 runs only (smallest p 0.25)"


@pytest.fixture(scope="module")
def analysed(paper_store):
    store, cells_by, specs, refs, _ = paper_store
    return A.analyse(store, CFG, cells_by, specs, refs)


@pytest.fixture
def no_tests(monkeypatch):
    """Every test and rule raises: what still runs only formats."""
    def boom(*a, **k):
        raise AssertionError("a writer decided a claim")
    for name in ("number_verdict", "order_family", "order_verdict", "trend_verdict",
                 "summarize", "combine", "crossings", "interval_claim", "flat_tail",
                 "with_failures"):
        monkeypatch.setattr(V, name, boom)
    for name in ("block_table", "wilcoxon_pairs", "wilcoxon_control", "wilcoxon_test",
                 "poi_ci", "mean_ranks", "friedman", "best_so_far", "holm"):
        monkeypatch.setattr(S, name, boom)


def test_writers_only_format_and_return_what_they_wrote(analysed, paper_store, no_tests,
                                                       tmp_path):
    store, cells_by, specs, refs, _ = paper_store
    with pytest.raises(AssertionError, match="decided a claim"):       # the patch bites
        A.analyse(store, CFG, cells_by, specs, refs)
    an = analysed
    csvs = R.write_csvs(an, str(tmp_path))
    figs = F.write_figures(an, str(tmp_path))
    md = R.markdown(an, "cmd", "prov", figs, sorted(csvs) + sorted(figs))
    assert sorted(csvs) == ["case1_runs.csv", "case1_summary.csv", "case2.csv", "case3.csv",
                            "claims.csv", "sensitivity.csv"]
    assert sorted(figs) == ["fig3_iteration.png", "fig4-7_best_afoa.png",
                            "fig8_robustness.png", "fig9-10_case3.png"]
    assert set(os.listdir(tmp_path)) == set(csvs) | set(figs)
    for f in figs:
        assert f"]({f})" in md
    with open(tmp_path / "claims.csv") as fh:
        claims = list(csv.DictReader(fh))
    assert [c["id"] for c in claims] == [c.id for c in an.summary]
    assert [c["verdict"] for c in claims] == [c.shown for c in an.summary]
    assert "| 0.01 | " in md and "| ESO |" in md and "cross at amplitude 3.16." in md
    assert "Not in the store: case3/hold-0.25, case2/hold-0.25, case2/eso-alpha," in md
    assert ("| minimum cost of AFOA (Fig. 3) | 0.002 | 0.00207 [0.002035, 0.002105] | "
            "reproduced (within 0.0005) | #18, #23, #24, #26, #27 | differs under sum of ITSEs "
            "(task cost), relative to Table 2 gains, held-out cost, relative |  |") in md


def test_write_report_lists_every_file(paper_store, tmp_path):
    store, cells_by, specs, refs, _ = paper_store
    prov = {"version": "v", "git_commit": None, "git_dirty": False, "numpy": "n",
            "numba": "b", "scipy": "s", "python": "p"}
    files = R.write_report(store, CFG, cells_by, specs, refs, str(tmp_path), "quadatt paper",
                           prov)
    assert files[0] == "REPORT.md" and set(files) == set(os.listdir(tmp_path))
    assert files[1:7] == sorted(files[1:7]) and all(f.endswith(".csv") for f in files[1:7])
    text = (tmp_path / "REPORT.md").read_text()
    assert "Files: " + ", ".join(f"[{f}]({f})" for f in files[1:]) in text
    # 24 cells from 00:00:00 to 00:07:30; two blocks of 30 s
    assert ("Case 1: 24 cells, 7.5 min from the first start to the last end (cell times sum "
            "to 0.01 h; 2 shared cores). Cases 2-3: 2 stored blocks, 1.0 min of simulation."
            ) in text
