"""The claims of Cases 1-3 from the store: frozen values, computed once, that the report's
writers (:mod:`.report`, :mod:`.figures`) only format.

:func:`analyse` reads the Case 1 runs (``store.runs``) and the Case 2/3 blocks
(:func:`.cases.get_eval`) and returns a :class:`PaperAnalysis`: per case a frozen analysis
(:class:`Case1`, :class:`Case2`, :class:`Case3`) whose claims are :class:`.claims.Claim`
values, the same analysis for the summary table and for every row of the sensitivity tables,
and which verdicts change under which setting. The rules are :mod:`.verdict`'s; every test is
scipy.stats (paired Wilcoxon + Holm through the leaderboard's ``stats``, Spearman).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from experiments.leaderboard import stats as S
from experiments.leaderboard.analysis import PairTest
from experiments.leaderboard.tasks import TaskSpec

from . import cases as C
from . import verdict as V
from .claims import FIG3, FIG3_RATIOS, METRIC_LABEL, RATIOS3, TABLE3, Claim, claim


# ================================================================================================
# Case 1
# ================================================================================================
@dataclass(frozen=True)
class Case1Verdicts:
    """The Fig. 3 claims of one normalisation of one set of runs."""

    values: dict            # optimizer -> the normalised costs judged (done runs)
    claims: tuple[Claim, ...]


def analyse_case1(rows, paper_train: dict, key: str = "final_cost", form: str = "mean",
                  runs=None) -> Case1Verdicts:
    """Claims of Fig. 3 from done leaderboard rows of one task.

    ``form``: how our cost is put beside the paper's "normalized" values: ``sum`` (the task
    cost, docs/model.md #23), ``mean`` (sum / 3: the channel mean) or ``relative`` (the run's
    cost over the Table 2 gains' cost on the same scenario). ``paper_train[run]`` is that
    reference cost (on held-out rows: the held-out one, same for every run).
    """
    done = [r for r in rows if r["status"] == "done" and (runs is None or r["run"] in runs)]

    def norm(r):
        v = r[key]
        if form == "mean":
            return v / 3.0 if not r["task"].endswith("-mean") else v
        if form == "relative":
            return v / paper_train[r["run"]]
        return v

    vals = {o: np.array([norm(r) for r in done if r["optimizer"] == o])
            for o in sorted({r["optimizer"] for r in done})}
    claims = []
    for o, printed in FIG3.items():
        if o in vals:
            nv = V.number_verdict(printed, vals[o])
            claims.append(claim(f"fig3-{o}", f"minimum cost of {o.upper()} (Fig. 3)", printed,
                                nv.ours.fmt(), nv.verdict, nv.text()))
    for o, printed in FIG3_RATIOS.items():
        if "afoa" in vals and o in vals and vals["afoa"].size and vals[o].size:
            ratio = 100 * np.median(vals["afoa"]) / np.median(vals[o])
            nv = V.number_verdict(printed, [ratio])
            claims.append(claim(f"fig3-ratio-{o}",
                                f"AFOA's minimum as % of {o.upper()}'s (ratio of medians)",
                                printed + "%", f"{ratio:.3g}%", nv.verdict, nv.text()))
    sup = superiority(done, key)
    return Case1Verdicts(vals, tuple(claims) + ((sup,) if sup is not None else ()))


def superiority(done, key: str = "final_cost") -> Claim | None:
    """"AFOA is superior to FOA and IGA": paired Wilcoxon afoa vs foa and vs iga, Holm."""
    sub = [r for r in done if r["optimizer"] in C.PAPER_OPTIMIZERS]
    names, runs, M, _ = S.block_table(sub, key)
    if "afoa" not in names or len(runs) < 1 or len(names) < 2:
        return None
    ia = names.index("afoa")
    others = [o for o in ("foa", "iga") if o in names]
    fam = V.order_family([(M[:, ia], M[:, names.index(o)]) for o in others], lower=True)
    ours = "; ".join(f"vs {o.upper()}: {v.verdict}, median diff {v.median_diff:+.3g}, Holm p "
                     f"{v.p_holm:.2g}" for o, v in zip(others, fam, strict=True))
    return claim("fig3-superior", "AFOA is superior to FOA and IGA "
                 f"(paired Wilcoxon + Holm on {len(runs)} runs)", "AFOA lowest", ours,
                 V.combine(fam))


@dataclass(frozen=True)
class Case1Row:
    """One optimizer's Case 1 runs: costs as sum, channel mean, relative to Table 2."""

    optimizer: str
    reading: str             # "paper" (the paper's three) or "ours"
    runs: int
    final_sum: V.Summary
    final_mean: V.Summary
    final_rel: V.Summary
    heldout: V.Summary
    heldout_rel: V.Summary
    wall_s: float            # median run time
    failed: int


def case1_summary(rows, paper_train, paper_heldout) -> tuple[Case1Row, ...]:
    out = []
    for o in sorted({r["optimizer"] for r in rows}):
        rs = [r for r in rows if r["optimizer"] == o and r["status"] == "done"]
        if not rs:
            continue
        fc = np.array([r["final_cost"] for r in rs])
        rel = np.array([r["final_cost"] / paper_train[r["run"]] for r in rs])
        ho = np.array([r["heldout_cost"] for r in rs])
        out.append(Case1Row(
            o, "paper" if o in C.PAPER_OPTIMIZERS else "ours", len(rs), V.summarize(fc),
            V.summarize(fc / 3), V.summarize(rel), V.summarize(ho),
            V.summarize(ho / paper_heldout), float(np.median([r["wall_s"] for r in rs])),
            sum(r["optimizer"] == o and r["status"] == "failed" for r in rows)))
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
    pairs: tuple[PairTest, ...]    # final training cost, every pair, Holm over them
    best: tuple[BestRun, ...]      # afoa, foa, iga, overall (those with a done run)
    ref_heldout: float             # Table 2 gains on the held-out bank
    ref_train_median: float        # Table 2 gains on the runs' training scenarios (median)
    grid: np.ndarray               # evaluation counts of the Fig. 3 curves
    curves: dict                   # optimizer -> (runs, grid) best-so-far training cost
    variants: tuple[Variant, ...]  # the first: the summary's reading (channel mean)

    @property
    def claims(self) -> tuple[Claim, ...]:
        return tuple(self.variants[0].claims.values())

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
    for o in list(C.PAPER_OPTIMIZERS) + ["overall"]:
        rs = [r for r in done if o == "overall" or r["optimizer"] == o]
        if rs:
            b = min(rs, key=lambda r: r["heldout_cost"])
            out.append(BestRun(o, b["optimizer"], tuple(b["best_gains"]), b["heldout_cost"],
                               b["cell_id"]))
    return tuple(out)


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
        variants += [("rerun with Table-1-derived torque limits, channel mean", lim, ref,
                      "final_cost", "mean", None),
                     ("rerun with Table-1-derived torque limits, relative", lim, ref,
                      "final_cost", "relative", None)]
    return tuple(Variant(label, {c.id: c for c in analyse_case1(rows, ref, key, form,
                                                                 runs).claims})
                 for label, rows, ref, key, form, runs in variants)


def analyse_case1_runs(rows_by, refs, specs, cfg) -> Case1:
    """Case 1 from the stored runs of every variant (``main`` must have a done run)."""
    main = rows_by["main"]
    done = [r for r in main if r["status"] == "done"]
    names, runs, M, _ = S.block_table(done, "final_cost")
    pairs = (tuple(PairTest(**w) for w in S.wilcoxon_pairs(names, M))
             if len(runs) >= 1 and len(names) >= 2 else ())
    grid = np.unique(np.round(np.geomspace(1, cfg.budget, 60))).astype(int)
    curves = {o: np.array([S.best_so_far(r["history"], grid) for r in done
                           if r["optimizer"] == o])
              for o in sorted({r["optimizer"] for r in done})}
    return Case1(
        spec=specs["main"],
        ours=tuple(n for n in sorted({r["optimizer"] for r in main})
                   if n not in C.PAPER_OPTIMIZERS),
        summary=case1_summary(main, refs["main"]["train"], refs["main"]["heldout"]),
        pairs=pairs, best=_best_runs(done), ref_heldout=refs["main"]["heldout"],
        ref_train_median=float(np.median(list(refs["main"]["train"].values()))),
        grid=grid, curves=curves, variants=case1_variants(rows_by, refs, cfg))


# ================================================================================================
# Case 2
# ================================================================================================
def _field(setting: C.Setting) -> str:
    return "robustness_ps" if setting.robustness == "per-sample" else "robustness"


def _subset(recs, setting):
    n = setting.extra.get("n")
    return recs[:n] if n else recs


def case2_arrays(payload, setting):
    """{observer: (values (A, S), diverged (A, S))} of the pitch robustness."""
    f = _field(setting)
    out = {}
    for o, per_amp in payload["observers"].items():
        vals = np.array([[r[f] for r in _subset(recs, setting)] for recs in per_amp], float)
        div = np.array([[r["diverged"] for r in _subset(recs, setting)] for recs in per_amp], bool)
        out[o] = (vals, div)
    return out


@dataclass(frozen=True)
class Case2:
    """Fig. 8 under one setting: pitch robustness of LESO and ESO per gust amplitude."""

    amps: tuple[float, ...]
    leso: tuple[V.Summary, ...]          # per amplitude, over the gust seeds
    eso: tuple[V.Summary, ...]
    per: tuple[V.OrderVerdict, ...]      # "ESO > LESO" per amplitude, Holm over the grid
    cross: tuple[float, ...]             # amplitudes where the median curves cross
    claims: tuple[Claim, ...]
    n_failed: int                        # failed episodes, both observers
    first_failed: float | None           # the lowest amplitude with a failed episode


def _case2_claims(amps, per, ml, me, cross, trends) -> tuple[Claim, ...]:
    eso_low = V.interval_claim(amps, per, 0.01, 1.0)
    leso_high = V.interval_claim(amps, [v.reversed() for v in per], 10.0, 100.0)
    a = np.array(amps)
    lo_m, hi_m = (a >= 0.01 - 1e-12) & (a <= 1 + 1e-9), (a >= 10 - 1e-9) & (a <= 100 + 1e-9)

    def rng(m):
        return f"LESO {ml[m].min():.2f}-{ml[m].max():.2f}, ESO {me[m].min():.2f}-{me[m].max():.2f}"

    cr = ", ".join(f"{c:.3g}" for c in cross) or "none on the grid"
    tl, te = trends
    return (
        claim("fig8-eso-low", "ESO more robust than LESO for amplitudes in [0.01, 1]",
              "ESO > LESO", f"median {rng(lo_m)} %", eso_low),
        claim("fig8-leso-high", "LESO more robust than ESO for amplitudes in [10, 100] "
              "(\"LESO is more suitable for big amplitude\")", "LESO > ESO",
              f"median {rng(hi_m)} %; medians cross at {cr}", leso_high),
        claim("fig8-decrease", "robustness decreases as the amplitude grows", "decreasing",
              f"Spearman rho LESO {tl.rho:+.2f}, ESO {te.rho:+.2f}",
              V.combine([tl.verdict, te.verdict])),
    )


def analyse_case2(payload, setting) -> Case2:
    amps = payload["amplitudes"]
    arr = case2_arrays(payload, setting)
    (le, ld), (ee, ed) = arr["leso"], arr["eso"]
    na = len(amps)
    lev = [V.with_divergence(le[i], ld[i], worse_high=False) for i in range(na)]
    eev = [V.with_divergence(ee[i], ed[i], worse_high=False) for i in range(na)]
    per = V.order_family([(eev[i], lev[i]) for i in range(na)], lower=False)  # ESO > LESO
    sl = tuple(V.summarize(le[i], ld[i]) for i in range(na))
    se = tuple(V.summarize(ee[i], ed[i]) for i in range(na))
    ml, me = np.array([s.median for s in sl]), np.array([s.median for s in se])
    cross = V.crossings(amps, ml, me)
    x = np.repeat(np.log10(amps), le.shape[1])
    trends = [V.trend_verdict(x, V.with_divergence(v.ravel(), d.ravel(), worse_high=False))
              for v, d in ((le, ld), (ee, ed))]
    n_failed = sum(int(arr[o][1].sum()) for o in C.OBSERVERS)
    any_failed = np.any([arr[o][1].any(axis=1) for o in C.OBSERVERS], axis=0)
    return Case2(tuple(amps), sl, se, tuple(per), tuple(cross),
                 _case2_claims(amps, per, ml, me, cross, trends), n_failed,
                 float(amps[int(np.argmax(any_failed))]) if n_failed else None)


# ================================================================================================
# Case 3
# ================================================================================================
def case3_arrays(payload, setting, metric):
    f = _field(setting) if metric == "robustness" else metric
    out = {}
    for c, recs in payload["controllers"].items():
        recs = _subset(recs, setting)
        out[c] = (np.array([r[f] for r in recs], float), np.array([r["diverged"] for r in recs]))
    return out


@dataclass(frozen=True)
class Case3:
    """Table 3 under one setting: the three controllers' roll metrics over the gust seeds."""

    numbers: dict                    # (metric, controller) -> NumberVerdict of Table 3
    claims: tuple[Claim, ...]
    peak_roll: dict                  # controller -> Summary of the peak roll torque [N m]

    @property
    def reproduced(self) -> int:
        """How many of the 12 Table 3 numbers are reproduced."""
        return sum(v.verdict == V.REPRODUCED for v in self.numbers.values())


def _table3_numbers(payload, setting) -> tuple[dict, list[Claim]]:
    numbers, claims = {}, []
    for m, printed in TABLE3.items():
        arr = case3_arrays(payload, setting, m)
        for c, p in zip(C.CONTROLLERS, printed, strict=True):
            vals, div = arr[c]
            nv = V.number_verdict(p, vals, div, percent=(m == "robustness"))
            numbers[(m, c)] = nv
            claims.append(claim(f"t3-{m}-{c}", f"Table 3 {METRIC_LABEL[m]}, {c}", p,
                                nv.ours.fmt(".4g"), nv.verdict, nv.text(m == "robustness")))
    return numbers, claims


def _table3_orders(payload, setting) -> list[Claim]:
    """"NFTSMC-LESO performs better than SMC-LESO and LADRC" (RMSE; "similar" with ME, MeanE):
    one Holm family over the six comparisons."""
    pairs, labels = [], []
    for m in ("rmse", "me", "mean_e"):
        arr = case3_arrays(payload, setting, m)
        fx = np.abs if m == "mean_e" else (lambda x: x)
        n = V.with_divergence(fx(arr["nftsmc-leso"][0]), arr["nftsmc-leso"][1])
        for o in ("smc-leso", "ladrc"):
            pairs.append((n, V.with_divergence(fx(arr[o][0]), arr[o][1])))
            labels.append((m, o))
    by = dict(zip(labels, V.order_family(pairs, lower=True), strict=True))
    out = []
    for m, lab in (("rmse", "RMSE"), ("me", "ME"), ("mean_e", "|MeanE|")):
        vs = [by[(m, "smc-leso")], by[(m, "ladrc")]]
        out.append(claim(f"t3-order-{m}", f"NFTSMC-LESO lower {lab} than SMC-LESO and LADRC",
                         "NFTSMC lowest", f"vs SMC: {vs[0].text()}; vs LADRC: {vs[1].text()}",
                         V.combine(vs)))
    return out


def _table3_ratios_and_robustness(payload, setting) -> list[Claim]:
    out = []
    rm = case3_arrays(payload, setting, "rmse")
    for o, printed in RATIOS3.items():
        ok = ~rm["nftsmc-leso"][1] & ~rm[o][1]
        r = 100 * rm["nftsmc-leso"][0][ok] / rm[o][0][ok]
        nv = V.number_verdict(printed, r) if r.size else V.number_verdict(printed, [], [True])
        out.append(claim(f"t3-ratio-{o}", f"RMSE of NFTSMC-LESO as % of {o}'s", printed + "%",
                         nv.ours.fmt(".4g") + "%", nv.verdict, nv.text()))
    rb = case3_arrays(payload, setting, "robustness")
    a = V.with_divergence(rb["nftsmc-leso"][0], rb["nftsmc-leso"][1], worse_high=False)
    b = V.with_divergence(rb["ladrc"][0], rb["ladrc"][1], worse_high=False)
    ov = V.order_verdict(a, b, lower=True)
    gap = V.summarize(b - a)
    v = ov.verdict
    if v == V.HOLDS and gap.median > 2.0:   # "slightly": within 2 pp (the paper: 0.56 pp)
        v = "holds, but not slightly"
    out.append(claim("t3-robust", "robustness of NFTSMC-LESO slightly weaker than LADRC's",
                     "0.56 pp below",
                     f"LADRC - NFTSMC = {gap.fmt('.3g')} pp, Holm p {ov.p_holm:.2g}", v))
    return out


def analyse_case3(payload, setting) -> Case3:
    numbers, claims = _table3_numbers(payload, setting)
    claims += _table3_orders(payload, setting) + _table3_ratios_and_robustness(payload, setting)
    pay = payload["controllers"]
    peaks = {c: V.summarize([r["peak_u"][0] for r in pay[c]]) for c in C.CONTROLLERS}
    return Case3(numbers, tuple(claims), peaks)


# ================================================================================================
# everything, and the sensitivity of every verdict
# ================================================================================================
@dataclass(frozen=True)
class PaperAnalysis:
    cfg: C.PaperConfig
    rows_by: dict                      # Case 1 variant -> its store rows
    n_cells: int                       # Case 1 cells planned
    case1: Case1 | None                # None: no done Case 1 cell
    settings: tuple[C.Setting, ...]    # of Cases 2-3; the first is the baseline (as printed)
    case2: dict                        # setting key -> Case2 (the settings in the store)
    case3: dict                        # setting key -> Case3
    missing: tuple[str, ...]           # "case3/<setting>" blocks not in the store
    summary: tuple[Claim, ...]         # every claim under the settings as printed
    flips: dict                        # claim id -> "verdict under setting, ...; ..."
    sensitivity: tuple[tuple[str, Claim], ...]   # (setting, claim) rows of sensitivity.csv

    @property
    def base(self) -> str:
        return self.settings[0].key

    @property
    def n_done(self) -> int:
        return sum(r["status"] == "done" for rs in self.rows_by.values() for r in rs)


def analyse_blocks(store, cfg, sets) -> tuple[dict, dict, tuple[str, ...]]:
    """Case 2 and Case 3 of every setting whose block the store holds (metric-only settings
    read their source's block); and the missing ones."""
    case2, case3, missing = {}, {}, []
    for s in sets:
        src = C.source_of(s, sets)
        for case, base, amps in (("case3", cfg.seeds3, None), ("case2", cfg.seeds2,
                                                                cfg.amplitudes)):
            key, _ = C.eval_key(case, src, src.n_seeds(base), amps)
            payload = C.get_eval(store, key)
            if payload is None:
                missing.append(f"{case}/{s.key}")
            elif case == "case3":
                case3[s.key] = analyse_case3(payload, s)
            else:
                case2[s.key] = analyse_case2(payload, s)
    return case2, case3, tuple(missing)


def group_flips(items) -> str:
    """[(setting, new verdict), ...] -> "x under a, b; y under c" (grouped by the verdict)."""
    by: dict[str, list[str]] = {}
    for name, v in items:
        by.setdefault(v, []).append(name)
    return "; ".join(f"{v} under {', '.join(names)}" for v, names in by.items())


def sensitivity(summary, case1, case2, case3, base) -> tuple[dict, tuple]:
    """Which summary verdicts change under which setting, and every (setting, claim) row."""
    flips: dict[str, list] = {}
    rows = []
    variants = case1.variants[1:] if case1 is not None else ()
    for c in summary:
        if c.id.startswith("fig3"):
            others = [(v.label, v.claims.get(c.id)) for v in variants]
            others = [(k, o) for k, o in others if o is not None]
        else:
            pool = case2 if c.id.startswith("fig8") else case3
            others = [(k, next(x for x in an.claims if x.id == c.id)) for k, an in pool.items()]
        rows += others
        flips[c.id] = [(k, o.verdict) for k, o in others if k != base and o.verdict != c.verdict]
    return {k: group_flips(v) for k, v in flips.items() if v}, tuple(rows)


def analyse(store, cfg, cells_by, specs, refs) -> PaperAnalysis:
    """Every claim of the report from the store (``refs``: the Table 2 gains' costs per Case 1
    variant, ``{"heldout": cost, "train": {run: cost}}``)."""
    rows_by = {k: store.runs({c.id for c in cs}) for k, cs in cells_by.items()}
    case1 = (analyse_case1_runs(rows_by, refs, specs, cfg)
             if any(r["status"] == "done" for r in rows_by["main"]) else None)
    sets = tuple(C.settings(cfg))
    case2, case3, missing = analyse_blocks(store, cfg, sets)
    base = sets[0].key
    summary = ((case1.claims if case1 is not None else ())
               + (case2[base].claims if base in case2 else ())
               + (case3[base].claims if base in case3 else ()))
    flips, sens_rows = sensitivity(summary, case1, case2, case3, base)
    return PaperAnalysis(cfg, rows_by, sum(len(cs) for cs in cells_by.values()), case1, sets,
                         case2, case3, missing, summary, flips, sens_rows)
