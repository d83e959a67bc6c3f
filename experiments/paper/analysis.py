"""The claims of Cases 1-3 from the store: frozen values, computed once, that the report's
writers (:mod:`.report`, :mod:`.figures`) only format.

:func:`analyse` reads the Case 1 runs (``store.runs``) and the Case 2/3 blocks
(:func:`.cases.get_eval`) and returns a :class:`PaperAnalysis`: per case a frozen analysis
(:class:`Case1`, :class:`Case2`, :class:`Case3`) whose claims are :class:`.claims.Claim`
values, the same analysis for the summary table and for every row of the sensitivity tables,
and which settings change a verdict (they decide it the other way) or leave it open (they
cannot decide: underpowered, all failed, undecided). The rules are :mod:`.verdict`'s; every
test is scipy.stats (paired Wilcoxon + Holm through the leaderboard's ``stats``, Spearman).
A failed Case 1 run or Case 2/3 episode is never dropped: it is the worst value of its pair.
The episodes the response figures draw (Figs. 4-7 and 9-10) are simulated here too, once, into
:class:`Episodes` (:attr:`PaperAnalysis.episodes`).
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from experiments.leaderboard import analysis, stats
from experiments.leaderboard.specs import TaskSpec
from quad_att_env.sim import EpisodeResult

from . import cases, verdict
from .claims import FIG3, FIG3_RATIOS, METRIC_LABEL, RATIOS3, ROBUST_GAP, TABLE3, Claim, claim

#: the scale-free reading of eq. (48) shown beside the printed AFOA (docs/model.md #27)
SCALE_FREE = "afoa-scaled"
#: how the report names an optimizer in a claim
DISPLAY = {"afoa": "AFOA", "foa": "FOA", "iga": "IGA (our reconstruction)",
           SCALE_FREE: "AFOA, scale-free reading (afoa-scaled, ours)"}
#: what the Case 1 table says an optimizer is
ORIGIN = {"afoa": "paper", "foa": "paper", "iga": "ours (reconstruction of the paper's IGA)"}


def _floor_note(vs) -> str:
    fl = [v.floor for v in vs if v.verdict == verdict.UNDERPOWERED]
    return f"smallest p {min(fl):.2g}" if fl else ""


def failure_note(recs) -> str:
    """Which channel lost control and when, over failed episode records: "yaw, t 0.28-0.31 s"
    (or "yaw 8, roll 2; ..."); "" without a failure."""
    bad = [r for r in recs if r.get("diverged")]
    if not bad:
        return ""
    ch = Counter(r.get("channel") or "?" for r in bad)
    who = (next(iter(ch)) if len(ch) == 1
           else ", ".join(f"{c} {n}" for c, n in ch.most_common()))
    ts = [r["t_div"] for r in bad if r.get("t_div") is not None]
    if not ts:
        return who
    lo, hi = min(ts), max(ts)
    return f"{who}, t {lo:.3g} s" if lo == hi else f"{who}, t {lo:.3g}-{hi:.3g} s"


# ================================================================================================
# Case 1
# ================================================================================================
@dataclass(frozen=True)
class Case1Verdicts:
    """The Fig. 3 claims of one normalisation of one set of runs."""

    values: dict            # optimizer -> the normalised costs judged (done runs)
    claims: tuple[Claim, ...]


def _norm(r, key: str, form: str, paper_train: dict) -> float:
    v = getattr(r, key)
    if form == "mean":
        return v / 3.0 if not r.task.endswith("-mean") else v
    if form == "relative":
        return v / paper_train[r.run]
    return v


def analyse_case1(rows, paper_train: dict, key: str = "final_cost", form: str = "mean",
                  runs=None) -> Case1Verdicts:
    """Claims of Fig. 3 from the leaderboard rows (done and failed) of one task.

    ``form``: how our cost is put beside the paper's "normalized" values: ``sum`` (the task
    cost, docs/model.md #23), ``mean`` (sum / 3: the channel mean) or ``relative`` (the run's
    cost over the Table 2 gains' cost on the same scenario). ``paper_train[run]`` is that
    reference cost (on held-out rows: the held-out one, same for every run).
    """
    use = [r for r in rows if r.status in ("done", "failed")
           and (runs is None or r.run in runs)]
    done = [r for r in use if r.status == "done"]
    nfail = Counter(r.optimizer for r in use if r.status == "failed")
    vals = {o: np.array([_norm(r, key, form, paper_train) for r in done if r.optimizer == o])
            for o in sorted({r.optimizer for r in use})}
    claims = []
    for o, printed in FIG3.items():
        if o in vals:
            x = np.r_[vals[o], np.full(nfail[o], math.nan)]
            nv = verdict.number_verdict(printed, x, quantity="cost")
            claims.append(claim(f"fig3-{o}", f"minimum cost of {DISPLAY[o]} (Fig. 3)", printed,
                                nv.ours.fmt(), nv.verdict, nv.text()))
    for o, printed in FIG3_RATIOS.items():
        if "afoa" in vals and o in vals and vals["afoa"].size and vals[o].size:
            ratio = 100 * np.median(vals["afoa"]) / np.median(vals[o])
            nv = verdict.number_verdict(printed, [ratio], quantity="ratio")
            claims.append(claim(f"fig3-ratio-{o}",
                                f"AFOA's minimum as % of {o.upper()}'s (ratio of medians"
                                + ("; IGA: our reconstruction)" if o == "iga" else ")"),
                                printed + "%", f"{ratio:.3g}%", nv.verdict, nv.text()))
    for cid, a in (("fig3-superior", "afoa"), ("fig3-superior-scaled", SCALE_FREE)):
        sup = superiority(use, key, a, cid)
        if sup is not None:
            claims.append(sup)
    return Case1Verdicts(vals, tuple(claims))


def superiority(rows, key: str = "final_cost", a: str = "afoa",
                cid: str = "fig3-superior") -> Claim | None:
    """"AFOA is superior to FOA and IGA": paired Wilcoxon ``a`` vs foa and vs iga (a failed
    run is the worst of its pair), Holm over the two."""
    sub = [r for r in rows if r.optimizer in (a, "foa", "iga")]
    names, runs, M, _ = stats.block_table(sub, key)
    if a not in names or len(runs) < 1 or len(names) < 2:
        return None
    ia = names.index(a)
    others = [o for o in ("foa", "iga") if o in names]
    fam = verdict.order_family([(M[:, ia], M[:, names.index(o)]) for o in others], lower=True)
    ours = "; ".join(f"vs {o.upper()}: {v.text()}" for o, v in zip(others, fam, strict=True))
    word = verdict.combine(fam)
    return claim(cid, f"{DISPLAY[a]} is superior to FOA and IGA (paired Wilcoxon + Holm on "
                 f"{len(runs)} runs)", "AFOA lowest", ours, word,
                 word + (f" ({_floor_note(fam)})" if word == verdict.UNDERPOWERED else ""),
                 note=_floor_note(fam))


@dataclass(frozen=True)
class Case1Row:
    """One optimizer's Case 1 runs: costs as sum, channel mean, relative to Table 2 (a failed
    run counted as the worst, +inf)."""

    optimizer: str
    reading: str             # "paper", "ours", "ours (reconstruction ...)"
    runs: int
    final_sum: verdict.Summary
    final_mean: verdict.Summary
    final_rel: verdict.Summary
    heldout: verdict.Summary
    heldout_rel: verdict.Summary
    wall_s: float            # median run time
    failed: int


def case1_summary(rows, paper_train, paper_heldout) -> tuple[Case1Row, ...]:
    out = []
    for o in sorted({r.optimizer for r in rows}):
        rs = [r for r in rows if r.optimizer == o and r.status == "done"]
        nf = sum(r.optimizer == o and r.status == "failed" for r in rows)
        fails = np.full(nf, math.nan)
        fc = np.r_[[r.final_cost for r in rs], fails]
        rel = np.r_[[r.final_cost / paper_train[r.run] for r in rs], fails]
        ho = np.r_[[r.heldout_cost for r in rs], fails]

        def sm(x):
            return verdict.summarize(x, failed_as=math.inf)

        out.append(Case1Row(
            o, ORIGIN.get(o, "ours"), len(rs), sm(fc), sm(fc / 3), sm(rel), sm(ho),
            sm(ho / paper_heldout),
            float(np.median([r.wall_s for r in rs])) if rs else math.nan, nf))
    return tuple(out)


@dataclass(frozen=True)
class BestRun:
    """The run with the lowest held-out cost of one optimizer (or of all: ``overall``)."""

    label: str               # "afoa", "foa", "iga" or "overall"
    optimizer: str
    gains: tuple[float, ...]
    heldout_cost: float
    cell_id: str


@dataclass(frozen=True)
class Variant:
    """The Case 1 claims under one normalisation, cost key or rerun (a sensitivity row)."""

    label: str
    claims: dict             # claim id -> Claim


@dataclass(frozen=True)
class Case1:
    spec: TaskSpec
    ours: tuple[str, ...]          # optimizers of the main runs that are our readings
    summary: tuple[Case1Row, ...]
    names: tuple[str, ...]         # columns of the final-cost block table
    blocks: int                    # its complete runs
    comparison: dict               # the leaderboard's comparison of that table (final cost)
    best: tuple[BestRun, ...]      # afoa, foa, iga, overall (those with a done run)
    ref_heldout: float             # Table 2 gains on the held-out bank
    ref_train_median: float        # Table 2 gains on the runs' training scenarios (median)
    grid: np.ndarray               # evaluation counts of the Fig. 3 curves
    curves: dict                   # optimizer -> (runs, grid) best-so-far training cost (sum)
    variants: tuple[Variant, ...]  # the first: the summary's reading (channel mean)

    @property
    def claims(self) -> tuple[Claim, ...]:
        return tuple(self.variants[0].claims.values())

    @property
    def families(self) -> tuple[analysis.Family, ...]:
        return self.comparison["families"]

    @property
    def responses(self) -> tuple[BestRun, ...]:
        """The best runs drawn as Figs. 4-7: AFOA's, and the overall one if it is another."""
        by = {b.label: b for b in self.best}
        out = [by["afoa"]] if "afoa" in by else []
        if "overall" in by and ("afoa" not in by or by["overall"].cell_id != by["afoa"].cell_id):
            out.append(by["overall"])
        return tuple(out)


def _best_runs(done) -> tuple[BestRun, ...]:
    out = []
    for o in list(cases.PAPER_OPTIMIZERS) + ["overall"]:
        rs = [r for r in done if o == "overall" or r.optimizer == o]
        if rs:
            b = min(rs, key=lambda r: r.heldout_cost)
            out.append(BestRun(o, b.optimizer, tuple(b.best_gains), b.heldout_cost,
                               b.cell_id))
    return tuple(out)


LIMITED = "rerun with the assumed torque limits (paper-step-limited)"


def case1_variants(rows_by, refs, cfg) -> tuple[Variant, ...]:
    """Case 1 claims under each normalisation, cost key and variant."""
    main, train = rows_by["main"], refs["main"]["train"]
    held_ref = {r: refs["main"]["heldout"] for r in range(cfg.runs)}
    half = set(range(max(1, cfg.runs // 2)))
    variants = [("channel mean (summary)", main, train, "final_cost", "mean", None),
                ("sum of ITSEs (task cost)", main, train, "final_cost", "sum", None),
                ("relative to Table 2 gains", main, train, "final_cost", "relative", None),
                ("held-out cost, channel mean", main, held_ref, "heldout_cost", "mean", None),
                ("held-out cost, relative", main, held_ref, "heldout_cost", "relative", None),
                (f"first {len(half)} runs only", main, train, "final_cost", "mean", half)]
    if "mean" in rows_by:
        variants.append(("rerun with the channel-mean cost (weights 1/3)", rows_by["mean"],
                         refs["mean"]["train"], "final_cost", "mean", None))
    if "limited" in rows_by:
        lim, ref = rows_by["limited"], refs["limited"]["train"]
        variants += [(LIMITED + ", channel mean", lim, ref, "final_cost", "mean", None),
                     (LIMITED + ", relative", lim, ref, "final_cost", "relative", None)]
    return tuple(Variant(label, {c.id: c for c in analyse_case1(rows, ref, key, form,
                                                                 runs).claims})
                 for label, rows, ref, key, form, runs in variants)


def analyse_case1_runs(rows_by, refs, specs, cfg) -> Case1:
    """Case 1 from the stored runs of every variant (``main`` must have a done run)."""
    main = rows_by["main"]
    done = [r for r in main if r.status == "done"]
    names, runs, M, _ = stats.block_table([r for r in main if r.status in ("done", "failed")],
                                      "final_cost")
    train = refs["main"]["train"]
    table2 = (analysis.Entry("Table 2 gains", "reference", np.array([train[r] for r in runs]),
                       "the Table 2 gains (on each run's training scenario)"),) if runs else ()
    cmp = analysis.comparison(names, M, table2, controls=(("against AFOA (the paper's claim)",
                                                     "afoa"),))
    grid = np.unique(np.round(np.geomspace(1, cfg.budget, 60))).astype(int)
    curves = {o: np.array([stats.best_so_far(r.history, grid) for r in done
                           if r.optimizer == o])
              for o in sorted({r.optimizer for r in done})}
    return Case1(
        spec=specs["main"],
        ours=tuple(n for n in sorted({r.optimizer for r in main})
                   if n not in cases.PAPER_OPTIMIZERS),
        summary=case1_summary(main, refs["main"]["train"], refs["main"]["heldout"]),
        names=tuple(names), blocks=len(runs), comparison=cmp, best=_best_runs(done),
        ref_heldout=refs["main"]["heldout"],
        ref_train_median=float(np.median(list(refs["main"]["train"].values()))),
        grid=grid, curves=curves, variants=case1_variants(rows_by, refs, cfg))


# ================================================================================================
# Case 2
# ================================================================================================
def _field(setting: cases.Setting) -> str:
    return "robustness_ps" if setting.robustness == "per-sample" else "robustness"


def _subset(recs, setting):
    n = setting.extra.get("n")
    return recs[:n] if n else recs


def case2_arrays(payload, setting):
    """{observer: (values (A, S), failed (A, S), failed records)} of the pitch robustness."""
    f = _field(setting)
    out = {}
    for o, per_amp in payload["observers"].items():
        recs = [_subset(r, setting) for r in per_amp]
        vals = np.array([[r[f] for r in rs] for rs in recs], float)
        div = np.array([[r["diverged"] for r in rs] for rs in recs], bool)
        out[o] = (vals, div, [r for rs in recs for r in rs if r["diverged"]])
    return out


@dataclass(frozen=True)
class Case2:
    """Fig. 8 under one setting: pitch robustness of LESO and ESO per gust amplitude."""

    amps: tuple[float, ...]
    leso: tuple[verdict.Summary, ...]          # per amplitude, over the gust seeds
    eso: tuple[verdict.Summary, ...]
    per: tuple[verdict.OrderVerdict, ...]      # "ESO > LESO" per amplitude, Holm over the grid
    cross: tuple[float, ...]             # amplitudes where the median curves cross
    # LESO, ESO: per-seed rho, then Wilcoxon
    trends: tuple[verdict.TrendVerdict, verdict.TrendVerdict]
    claims: tuple[Claim, ...]
    n_failed: int                        # failed episodes, both observers
    first_failed: float | None           # the lowest amplitude with a failed episode
    failures: str = ""                   # which channel lost control, when


def _interval(amps, per, lo, hi, cid, text, paper, ours, fail) -> Claim:
    word = verdict.interval_claim(amps, per, lo, hi)
    inside = [v for x, v in zip(amps, per, strict=True) if lo * (1 - 1e-9) <= x
              <= hi * (1 + 1e-9)]
    note = (_floor_note(inside) if word == verdict.UNDERPOWERED
            else fail if word == verdict.ALL_FAILED else "")
    return claim(cid, text, paper, ours, word, word + (f" ({note})" if note else ""), note)


def _trend_claim(trends, fail) -> Claim:
    tl, te = trends
    word = verdict.combine([tl.verdict, te.verdict])
    if word == verdict.HOLDS_IN_PART:
        flat = [f"{t.flat_from:.3g} ({o})" for t, o in ((tl, "LESO"), (te, "ESO"))
                if t.flat_from is not None]
        shown = f"holds in part: decreasing, flat from {', '.join(flat)}"
    note = (f"smallest p {min(t.floor for t in trends):.2g}" if word == verdict.UNDERPOWERED
            else fail if word == verdict.ALL_FAILED else "")
    if word != verdict.HOLDS_IN_PART:
        shown = word + (f" ({note})" if note else "")
    return claim("fig8-decrease", "robustness decreases as the amplitude grows (per-seed "
                 "Spearman rho, Wilcoxon over the seeds)", "decreasing",
                 f"LESO: {tl.text()}; ESO: {te.text()}", word, shown, note)


def _span(med, amps) -> str:
    """min-max of the median robustness over some amplitudes; those where every seed failed
    (no median) are named, not turned into NaN bounds."""
    ok = np.isfinite(med)
    if not ok.any():
        return "all failed"
    out = f"{med[ok].min():.2f}-{med[ok].max():.2f}"
    if not ok.all():
        out += " (all failed at " + ", ".join(f"{x:.3g}" for x in amps[~ok]) + ")"
    return out


def _case2_claims(amps, per, ml, me, cross, trends, fail) -> tuple[Claim, ...]:
    a = np.array(amps)
    lo_m, hi_m = (a >= 0.01 - 1e-12) & (a <= 1 + 1e-9), (a >= 10 - 1e-9) & (a <= 100 + 1e-9)

    def rng(m):
        return f"LESO {_span(ml[m], a[m])}, ESO {_span(me[m], a[m])}"

    cr = ", ".join(f"{c:.3g}" for c in cross) or "none on the grid"
    return (
        _interval(amps, per, 0.01, 1.0, "fig8-eso-low",
                  "ESO more robust than LESO for amplitudes in [0.01, 1]", "ESO > LESO",
                  f"median {rng(lo_m)} %", fail),
        _interval(amps, [v.reversed() for v in per], 10.0, 100.0, "fig8-leso-high",
                  "LESO more robust than ESO for amplitudes in [10, 100] (\"LESO is more "
                  "suitable for big amplitude\")", "LESO > ESO",
                  f"median {rng(hi_m)} %; medians cross at {cr}", fail),
        _trend_claim(trends, fail),
    )


def analyse_case2(payload, setting) -> Case2:
    amps = payload["amplitudes"]
    arr = case2_arrays(payload, setting)
    (le, ld, lf), (ee, ed, ef) = arr["leso"], arr["eso"]
    na = len(amps)
    lev = verdict.with_failures(le, ld, worse_high=False)      # robustness: higher is better
    eev = verdict.with_failures(ee, ed, worse_high=False)
    per = verdict.order_family([(eev[i], lev[i]) for i in range(na)], lower=False)  # ESO > LESO
    sl = tuple(verdict.summarize(le[i], ld[i]) for i in range(na))
    se = tuple(verdict.summarize(ee[i], ed[i]) for i in range(na))
    ml, me = np.array([s.median for s in sl]), np.array([s.median for s in se])
    cross = verdict.crossings(amps, ml, me)
    # Spearman's rho is rank-based: the amplitudes themselves, no log needed
    trends = (verdict.trend_verdict(amps, lev), verdict.trend_verdict(amps, eev))
    n_failed = int(ld.sum() + ed.sum())
    any_failed = ld.any(axis=1) | ed.any(axis=1)
    fail = failure_note(lf + ef)
    return Case2(tuple(amps), sl, se, tuple(per), tuple(cross), trends,
                 _case2_claims(amps, per, ml, me, cross, trends, fail), n_failed,
                 float(amps[int(np.argmax(any_failed))]) if n_failed else None, fail)


# ================================================================================================
# Case 3
# ================================================================================================
def case3_arrays(payload, setting, metric):
    """{controller: (values, failed, records)} of one roll metric over the gust seeds."""
    f = _field(setting) if metric == "robustness" else metric
    out = {}
    for c, recs in payload["controllers"].items():
        recs = _subset(recs, setting)
        out[c] = (np.array([r[f] for r in recs], float),
                  np.array([r["diverged"] for r in recs]), recs)
    return out


@dataclass(frozen=True)
class Case3:
    """Table 3 under one setting: the three controllers' roll metrics over the gust seeds."""

    numbers: dict                    # (metric, controller) -> NumberVerdict of Table 3
    claims: tuple[Claim, ...]
    peak_roll: dict                  # controller -> Summary of the peak roll torque [N m]
    failures: dict                   # controller -> which channel lost control, when ("")

    @property
    def reproduced(self) -> int:
        """How many of the 12 Table 3 numbers are reproduced."""
        return sum(v.verdict == verdict.REPRODUCED for v in self.numbers.values())


def _table3_numbers(payload, setting, fails) -> tuple[dict, list[Claim]]:
    numbers, claims = {}, []
    for m, printed in TABLE3.items():
        arr = case3_arrays(payload, setting, m)
        for c, p in zip(cases.CONTROLLERS, printed, strict=True):
            vals, div, _ = arr[c]
            nv = verdict.number_verdict(p, vals, div, quantity=m, failure=fails[c])
            numbers[(m, c)] = nv
            claims.append(claim(f"t3-{m}-{c}", f"Table 3 {METRIC_LABEL[m]}, {c}", p,
                                nv.ours.fmt(".4g"), nv.verdict, nv.text(),
                                fails[c] if nv.verdict == verdict.ALL_FAILED else ""))
    return numbers, claims


def _note(word, vs, fail) -> str:
    return (_floor_note(vs) if word == verdict.UNDERPOWERED
            else fail if word == verdict.ALL_FAILED else "")


def _table3_orders(payload, setting) -> list[Claim]:
    """"NFTSMC-LESO performs better than SMC-LESO and LADRC" (RMSE; "similar" with ME, MeanE):
    one Holm family over the six comparisons."""
    pairs, labels = [], []
    for m in ("rmse", "me", "mean_e"):
        arr = case3_arrays(payload, setting, m)
        fx = np.abs if m == "mean_e" else (lambda x: x)
        n = verdict.with_failures(fx(arr["nftsmc-leso"][0]), arr["nftsmc-leso"][1])
        for o in ("smc-leso", "ladrc"):
            pairs.append((n, verdict.with_failures(fx(arr[o][0]), arr[o][1])))
            labels.append((m, o))
    by = dict(zip(labels, verdict.order_family(pairs, lower=True), strict=True))
    fail = failure_note([r for c in cases.CONTROLLERS for r in arr[c][2]])
    out = []
    for m, lab in (("rmse", "RMSE"), ("me", "ME"), ("mean_e", "|MeanE|")):
        vs = [by[(m, "smc-leso")], by[(m, "ladrc")]]
        word = verdict.combine(vs)
        note = _note(word, vs, fail)
        out.append(claim(f"t3-order-{m}", f"NFTSMC-LESO lower {lab} than SMC-LESO and LADRC",
                         "NFTSMC lowest", f"vs SMC: {vs[0].text()}; vs LADRC: {vs[1].text()}",
                         word, word + (f" ({note})" if note else ""), note))
    return out


def _table3_ratios(payload, setting) -> list[Claim]:
    out = []
    rm = case3_arrays(payload, setting, "rmse")
    for o, printed in RATIOS3.items():
        ok = ~rm["nftsmc-leso"][1] & ~rm[o][1]
        r = 100 * rm["nftsmc-leso"][0][ok] / rm[o][0][ok]
        fail = failure_note(rm["nftsmc-leso"][2] + rm[o][2])
        nv = verdict.number_verdict(printed, r if r.size else [math.nan], quantity="ratio",
                              failure=fail)
        out.append(claim(f"t3-ratio-{o}", f"RMSE of NFTSMC-LESO as % of {o}'s", printed + "%",
                         nv.ours.fmt(".4g") + "%", nv.verdict, nv.text(),
                         fail if nv.verdict == verdict.ALL_FAILED else ""))
    return out


def _table3_robustness(payload, setting) -> list[Claim]:
    """"NFTSMC-LESO's robustness is slightly weaker than LADRC's": the ordering (a paired
    test) and the size of the gap (a number: the paper's 0.56 pp within the robustness
    tolerance), as two claims."""
    rb = case3_arrays(payload, setting, "robustness")
    (a, fa, ra), (b, fb, rb_) = rb["nftsmc-leso"], rb["ladrc"]
    ov = verdict.order_verdict(verdict.with_failures(a, fa, False),
                               verdict.with_failures(b, fb, False), True)
    fail = failure_note(ra + rb_)
    note = _note(ov.verdict, [ov], fail)
    both = ~fa & ~fb
    gap = verdict.number_verdict(ROBUST_GAP, (b - a)[both] if both.any() else [math.nan],
                           quantity="robustness", failure=fail)
    return [claim("t3-robust", "robustness of NFTSMC-LESO weaker than LADRC's", "weaker",
                  ov.text(), ov.verdict, ov.verdict + (f" ({note})" if note else ""), note),
            claim("t3-robust-gap", "... and only slightly: LADRC - NFTSMC-LESO robustness "
                  "(Table 3: 99.1008 - 98.5372)", ROBUST_GAP + " pp", gap.ours.fmt(".3g") + " pp",
                  gap.verdict, gap.text(), fail if gap.verdict == verdict.ALL_FAILED else "")]


def analyse_case3(payload, setting) -> Case3:
    pay = payload["controllers"]
    fails = {c: failure_note(_subset(pay[c], setting)) for c in cases.CONTROLLERS}
    numbers, claims = _table3_numbers(payload, setting, fails)
    claims += (_table3_orders(payload, setting) + _table3_ratios(payload, setting)
               + _table3_robustness(payload, setting))
    peaks = {c: verdict.summarize([r["peak_u"][0] for r in pay[c]]) for c in cases.CONTROLLERS}
    return Case3(numbers, tuple(claims), peaks, fails)


# ================================================================================================
# the episodes the response figures draw (Figs. 4-7 and 9-10)
# ================================================================================================
#: the gust seed of the Figs. 9-10 episodes, as printed
CASE3_SEED = 0


@dataclass(frozen=True)
class Response:
    """One best Case 1 run (:attr:`Case1.responses`) simulated on one gust seed (Figs. 4-7)."""

    run: BestRun
    seed: int                # the gust seed: the first of the held-out bank (plan seed 0)
    result: EpisodeResult


@dataclass(frozen=True)
class Episodes:
    """The episodes with traces that :mod:`.figures` draws, simulated once with the compiled
    kernel (the figures only draw them)."""

    responses: tuple[Response, ...]   # Figs. 4-7: one per best run of Case1.responses
    case3: dict                       # Figs. 9-10: controller -> EpisodeResult ({}: not drawn)
    case3_seed: int                   # the gust seed of the Figs. 9-10 episodes


def case1_responses(case1: Case1 | None) -> tuple[Response, ...]:
    """The episode of each best run of :attr:`Case1.responses` on the first gust seed of the
    held-out bank (plan seed 0), on the nominal plant of the Case 1 task."""
    from experiments.leaderboard.specs import Objective, Scenarios, heldout_scenarios

    if case1 is None or not case1.responses:
        return ()
    seed = heldout_scenarios(case1.spec, 0).gusts[0]
    task = Objective(case1.spec, Scenarios((seed,))).nominal_task()
    return tuple(Response(b, seed, task.simulate(np.array(b.gains), seed=seed))
                 for b in case1.responses)


def case3_episodes(seed: int = CASE3_SEED) -> dict:
    """{controller: episode} of the three controllers with their table gains on eq. (52)'s
    reference (``paper-cosine``), as printed, on one gust seed (Figs. 9-10)."""
    import quad_att_env as qa

    return {c: qa.make_task("paper-cosine", controller=c).simulate(qa.paper_gains(c), seed=seed)
            for c in cases.CONTROLLERS}


def episodes(case1: Case1 | None, with_case3: bool) -> Episodes:
    """The response figures' episodes: Figs. 4-7 of ``case1``'s best runs and, if
    ``with_case3`` (the baseline Case 3 block is in the store), Figs. 9-10."""
    return Episodes(case1_responses(case1), case3_episodes(CASE3_SEED) if with_case3 else {},
                    CASE3_SEED)


# ================================================================================================
# everything, and the sensitivity of every verdict
# ================================================================================================
@dataclass(frozen=True)
class PaperAnalysis:
    cfg: cases.PaperConfig
    rows_by: dict                      # Case 1 variant -> its store rows
    n_cells: int                       # Case 1 cells planned
    case1: Case1 | None                # None: no done Case 1 cell
    settings: tuple[cases.Setting, ...]    # of Cases 2-3; the first is the baseline (as printed)
    case2: dict                        # setting key -> Case2 (the settings in the store)
    case3: dict                        # setting key -> Case3
    missing: tuple[str, ...]           # "case3/<setting>" blocks not in the store
    summary: tuple[Claim, ...]         # every claim under the settings as printed
    flips: dict                        # claim id -> "x under a, b; y under c": decided otherwise
    open: dict                         # claim id -> the settings that could not decide it
    sensitivity: tuple[tuple[str, Claim], ...]   # (setting, claim) rows of sensitivity.csv
    episodes: Episodes                 # the traces the response figures draw

    @property
    def base(self) -> str:
        return self.settings[0].key

    @property
    def n_done(self) -> int:
        return sum(r.status == "done" for rs in self.rows_by.values() for r in rs)


def analyse_blocks(store, cfg, sets) -> tuple[dict, dict, tuple[str, ...]]:
    """Case 2 and Case 3 of every setting whose block the store holds (metric-only settings
    read their source's block); and the missing ones."""
    case2, case3, missing = {}, {}, []
    for s in sets:
        src = cases.source_of(s, sets)
        for case, base, amps in (("case3", cfg.seeds3, None), ("case2", cfg.seeds2,
                                                                cfg.amplitudes)):
            if case not in s.cases:
                continue
            key, _ = cases.eval_key(case, src, src.n_seeds(base), amps)
            payload = cases.get_eval(store, key)
            if payload is None:
                missing.append(f"{case}/{s.key}")
            elif case == "case3":
                case3[s.key] = analyse_case3(payload, s)
            else:
                case2[s.key] = analyse_case2(payload, s)
    return case2, case3, tuple(missing)


def group_flips(items) -> str:
    """[(setting, verdict[, note]), ...] -> "x under a, b (note); y under c" (grouped by the
    verdict, in order of first appearance)."""
    by: dict[str, list[str]] = {}
    for it in items:
        name, v, note = (tuple(it) + ("",))[:3]
        by.setdefault(v, []).append(f"{name} ({note})" if note else name)
    return "; ".join(f"{v} under {', '.join(names)}" for v, names in by.items())


def classify(base: Claim, other: Claim) -> str | None:
    """"change" when ``other`` decides and differs from ``base``; "open" when ``base`` is
    decided and ``other`` cannot decide (undecided, underpowered, all failed); else None."""
    if other.verdict in verdict.DECIDED and other.verdict != base.verdict:
        return "change"
    if base.verdict in verdict.DECIDED and other.verdict not in verdict.DECIDED:
        return "open"
    return None


def _others(c: Claim, case1, case2, case3):
    if c.id.startswith("fig3"):
        variants = case1.variants[1:] if case1 is not None else ()
        return [(v.label, v.claims[c.id]) for v in variants if c.id in v.claims]
    pool = case2 if c.id.startswith("fig8") else case3
    return [(k, x) for k, an in pool.items() for x in an.claims if x.id == c.id]


def sensitivity(summary, case1, case2, case3, base) -> tuple[dict, dict, tuple]:
    """Which summary verdicts another setting decides otherwise (``flips``), which settings
    cannot decide a decided one (``open``), and every (setting, claim) row."""
    flips: dict[str, list] = {}
    opened: dict[str, list] = {}
    rows = []
    for c in summary:
        others = _others(c, case1, case2, case3)
        rows += others
        for k, o in others:
            kind = None if k == base else classify(c, o)
            if kind is not None:
                (flips if kind == "change" else opened).setdefault(c.id, []).append(
                    (k, o.verdict, o.note))
    return ({k: group_flips(v) for k, v in flips.items()},
            {k: group_flips(v) for k, v in opened.items()}, tuple(rows))


def analyse(store, cfg, cells_by, specs, refs) -> PaperAnalysis:
    """Every claim of the report from the store (``refs``: the Table 2 gains' costs per Case 1
    variant, ``{"heldout": cost, "train": {run: cost}}``)."""
    rows_by = {k: store.runs({c.id for c in cs}) for k, cs in cells_by.items()}
    case1 = (analyse_case1_runs(rows_by, refs, specs, cfg)
             if any(r.status == "done" for r in rows_by["main"]) else None)
    sets = tuple(cases.settings(cfg))
    case2, case3, missing = analyse_blocks(store, cfg, sets)
    base = sets[0].key
    summary = ((case1.claims if case1 is not None else ())
               + (case2[base].claims if base in case2 else ())
               + (case3[base].claims if base in case3 else ()))
    flips, opened, sens_rows = sensitivity(summary, case1, case2, case3, base)
    return PaperAnalysis(cfg, rows_by, sum(len(cs) for cs in cells_by.values()), case1, sets,
                         case2, case3, missing, summary, flips, opened, sens_rows,
                         episodes(case1, base in case3))
