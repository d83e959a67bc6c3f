"""REPORT.md and its CSVs from a :class:`.analysis.PaperAnalysis` (the figures:
:mod:`.figures`). The analysis decides every claim; the functions here only format it, and
each writer returns the file names it wrote.

:func:`write_report` reads the store (through :func:`.analysis.analyse`, ``store.runs``,
:func:`.cases.get_eval` and ``store.block_stats``) and never simulates: the analysis
simulated each response figure's episode once (``PaperAnalysis.episodes``).
"""
from __future__ import annotations

import csv
import math
import os

from . import cases, verdict
from .analysis import Case1, Case2, Case3, PaperAnalysis, analyse
from .claims import METRIC_LABEL, TABLE3
from .figures import limit_sweep, write_figures

SHORT = {"nftsmc-leso": "NFTSMC", "smc-leso": "SMC", "ladrc": "LADRC"}


def _g(v, f=".4g"):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:{f}}"


def table(header, rows) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(x).replace("|", "/") for x in r) + " |" for r in rows]
    return out + [""]


def _fig(name, alt, figs) -> list[str]:
    return [f"![{alt}]({name})", ""] if name in figs else []


def _rests(c) -> str:
    return ", ".join(c.readings)


# ================================================================================================
# CSVs
# ================================================================================================
def write_csv(path, rows) -> None:
    if not rows:
        rows = [{"empty": ""}]
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


def case1_summary_rows(c1: Case1) -> list[dict]:
    keys = ("final_sum", "final_mean", "final_rel", "heldout", "heldout_rel")
    return [{"optimizer": s.optimizer, "reading": s.reading, "runs": s.runs, "failed": s.failed,
             **{f"{k}_{q}": getattr(getattr(s, k), q) for k in keys
                for q in ("median", "q25", "q75")}, "median_wall_s": s.wall_s}
            for s in c1.summary]


def case1_runs_rows(an: PaperAnalysis) -> list[dict]:
    keys = ("task", "optimizer", "run", "status", "budget", "evaluations", "final_cost",
            "heldout_cost", "wall_s", "optimizer_seed")
    return [{k: getattr(r, k) for k in keys}
            | {"train_seed": r.train_seeds[0] if r.train_seeds else None,
               "best_gains": " ".join(f"{g:.6g}" for g in (r.best_gains or []))}
            for rs in an.rows_by.values() for r in rs]


def stronger(v: verdict.OrderVerdict) -> str:
    """Who is more robust at one amplitude, from the "ESO > LESO" verdict."""
    return {verdict.HOLDS: "ESO", verdict.NOT_HOLDS: "LESO"}.get(v.verdict,
                                                                  f"neither ({v.verdict})")


def case2_rows(c2: Case2) -> list[dict]:
    return [{"amplitude": a, "leso_median": sl.median, "leso_q25": sl.q25, "leso_q75": sl.q75,
             "leso_failed": sl.n_div, "eso_median": se.median, "eso_q25": se.q25,
             "eso_q75": se.q75, "eso_failed": se.n_div,
             "median_diff_eso_minus_leso": pv.median_diff, "p_holm": pv.p_holm,
             "smallest_p_holm": pv.floor, "stronger": stronger(pv)}
            for a, sl, se, pv in zip(c2.amps, c2.leso, c2.eso, c2.per, strict=True)]


def case3_rows(c3: Case3) -> list[dict]:
    return [{"metric": m, "controller": c, "paper": TABLE3[m][i], "median": nv.ours.median,
             "q25": nv.ours.q25, "q75": nv.ours.q75, "failed": nv.ours.n_div,
             "failures": c3.failures[c], "tolerance": nv.tol, "verdict": nv.verdict,
             "ratio": nv.ratio, "diff": nv.diff}
            for m in TABLE3 for i, c in enumerate(cases.CONTROLLERS)
            for nv in (c3.numbers[(m, c)],)]


def write_csvs(an: PaperAnalysis, out_dir) -> list[str]:
    """case1_summary, case1_runs (with a Case 1 run), case2, case3 (with the baseline block),
    claims and sensitivity (always); the file names written."""
    tables = {}
    if an.case1 is not None:
        tables["case1_summary.csv"] = case1_summary_rows(an.case1)
        tables["case1_runs.csv"] = case1_runs_rows(an)
    if an.base in an.case2:
        tables["case2.csv"] = case2_rows(an.case2[an.base])
    if an.base in an.case3:
        tables["case3.csv"] = case3_rows(an.case3[an.base])
    tables["claims.csv"] = [{**c.row(), "changes_under": an.flips.get(c.id, ""),
                             "not_decided_under": an.open.get(c.id, "")} for c in an.summary]
    tables["sensitivity.csv"] = [{"setting": k, **c.row()} for k, c in an.sensitivity]
    for name, rows in tables.items():
        write_csv(os.path.join(out_dir, name), rows)
    return list(tables)


# ================================================================================================
# markdown: the head
# ================================================================================================
def _tolerances() -> str:
    return "; ".join(f"{q}: max({t.rel:.0%} relative, {t.abs:g}{t.unit}, half a printed digit) "
                     f"({t.why})" for q, t in verdict.TOLERANCES.items())


RULES = (
    "Verdict rules (`experiments/paper/verdict.py`). A number of the paper is *reproduced* "
    "when it lies within a stated tolerance of our median, and only then; the interquartile "
    "range over seeds or runs (median [q25, q75]) is shown, never used to reproduce. The "
    "tolerance per quantity, with its reason: " + _tolerances() + ". Otherwise the number "
    "*differs*, by the ratio and difference shown. An ordering *holds* when the paired "
    "Wilcoxon signed-rank test with Holm's correction over the claim's family (the "
    f"leaderboard's `stats.py`) gives p < {verdict.ALPHA} in the claimed direction and *does not "
    f"hold* when p < {verdict.ALPHA} the other way. A test that cannot reach p < "
    f"{verdict.ALPHA} with "
    "this many informative pairs and this family size is *underpowered* (its smallest "
    "reachable p is shown); a comparison where every run of both sides failed is *all "
    "failed* (with the channel that lost control and when); *undecided* is left for a test "
    "that could have decided and did not. A trend is tested per seed: each seed's Spearman "
    "rho over the amplitudes, then a Wilcoxon signed-rank test of the rhos across the seeds "
    "(the amplitudes of one seed are not independent replicates); a decrease followed by a "
    f"tail in which every seed moves by at most {verdict.FLAT_TOL:g} pp *holds in part*. A failed "
    "run or episode is never dropped: it is the worst value of its pair (two failures tie) "
    "and is counted where medians are shown. A sensitivity setting *changes* a verdict only "
    "by deciding it otherwise; a setting that cannot decide is listed apart, in its own words.")


def summary_intro() -> str:
    return (
        "Settings as printed: no torque limits, tanh in sig, zoh gust held 0.1 s, eq. (7)'s "
        "yaw as printed, the ESO numbers of docs/model.md #17, robustness per sample as eq. "
        "(51) prints it (our continuous form is a sensitivity setting). Case 1 costs are put "
        "beside the paper's \"normalized\" values as the channel mean of the three ITSEs (the "
        "task cost / 3) of the final training cost; the sum and the cost relative to the "
        "Table 2 gains are in the Case 1 section. *rests on*: the docs/model.md entries the "
        "verdict depends on. *changes under*: settings that decide the claim otherwise; *not "
        "decided under*: settings that cannot decide it (details in "
        "[Sensitivity](#sensitivity)). The torque limits named below are "
        + cases.limit_assumptions() + ".")


MODEL_LINKS = [
    ("gust law (zoh held 0.1 s by default, filtered offered)", "#3", "plant-and-disturbance"),
    ("what the amplitude scales (the gust torque)", "#4", "plant-and-disturbance"),
    ("eq. (7)'s yaw term as printed (our `GustSpec(yaw=\"signed\")` reading offered)", "#5",
     "plant-and-disturbance"),
    ("k_M/k_T assumed for the yaw limit", "#6", "plant-and-disturbance"),
    ("torque limits: none as printed, `paper` assumed from Table 1 (thrust-to-weight 2)", "#7",
     "plant-and-disturbance"),
    ("LESO gains, b = 1/I", "#9", "observer-and-control-laws"),
    ("sig with tanh (sign offered)", "#11", "observer-and-control-laws"),
    ("NFTSMC-LESO law", "#13", "observer-and-control-laws"),
    ("SMC-LESO reading", "#15", "observer-and-control-laws"),
    ("LADRC reading", "#16", "observer-and-control-laws"),
    ("ESO numbers", "#17", "observer-and-control-laws"),
    ("Case 1 horizon and steps", "#18", "cases-and-metrics"),
    ("eq. (52) reference (the jump that sets ME)", "#19", "cases-and-metrics"),
    ("Case 3 channels and metrics on roll", "#20", "cases-and-metrics"),
    ("Case 2 on pitch", "#21", "cases-and-metrics"),
    ("metrics, robustness per sample (printed) vs continuous", "#22", "cases-and-metrics"),
    ("Case 1 cost: ITSE summed, unnormalised", "#23", "cases-and-metrics"),
    ("FOA/AFOA encodings and BestSmell readings", "#24", "cases-and-metrics"),
    ("AFOA's step law on the raw cost, capped", "#27", "cases-and-metrics"),
    ("RK4 at 1 ms", "#25", "numerics"),
    ("loss of control and the divergence cost", "#26", "numerics"),
]


def timing(store, rows_by) -> str:
    """Wall time of the stored work: Case 1 from the first cell's start to the last one's end
    (and the sum of cell times), Cases 2-3 as the sum of their blocks."""
    from datetime import datetime

    rs = [r for rows in rows_by.values() for r in rows if r.started and r.ended]
    out = []
    if rs:
        t0 = min(datetime.fromisoformat(r.started) for r in rs)
        t1 = max(datetime.fromisoformat(r.ended) for r in rs)
        out.append(f"Case 1: {len(rs)} cells, {(t1 - t0).total_seconds() / 60:.1f} min from the "
                   f"first start to the last end (cell times sum to "
                   f"{sum(r.wall_s for r in rs) / 3600:.2f} h; 2 shared cores).")
    n, wall = store.block_stats()
    if n:
        out.append(f"Cases 2-3: {n} stored blocks, {wall / 60:.1f} min of simulation.")
    return " ".join(out)


def provenance_text(an: PaperAnalysis, prov, timing_text: str) -> str:
    s = (f"quad-att-env {prov['version']}, git {prov['git_commit'] or 'n/a'}"
         + (" (dirty)" if prov["git_dirty"] else "")
         + f"; numpy {prov['numpy']}, numba {prov['numba']}, scipy {prov['scipy']}; Python "
           f"{prov['python']}.")
    if an.n_done < an.n_cells:
        s += f" Case 1: {an.n_done} of {an.n_cells} cells in the store."
    return s + " " + timing_text


def _head_md(an: PaperAnalysis, command, provenance) -> list[str]:
    cfg = an.cfg
    L = [f"# Ding & Li (2020) rerun: `quadatt paper`{' (QUICK)' if cfg.name == 'quick' else ''}",
         "", f"**{cfg.label.rstrip('.')}.**", "", f"Command: `{command}`. " + provenance, "",
         RULES, "", "## Summary", "", summary_intro(), ""]
    return L + table(["claim", "paper", "ours", "verdict", "rests on", "changes under",
                      "not decided under"],
                     [[c.claim, c.paper, c.ours, c.shown, _rests(c), an.flips.get(c.id, ""),
                       an.open.get(c.id, "")] for c in an.summary])


def _tail_md(files) -> list[str]:
    L = ["## Modelling choices", "",
         "Every choice the paper leaves open, as the project makes it (numbers are "
         "[docs/model.md](../model.md) entries):", ""]
    L += [f"- {text}: [docs/model.md {n}](../model.md#{anchor})" for text, n, anchor
          in MODEL_LINKS]
    return L + [
        "- the optimizers (Pan's 1/Dist encoding, the direct-coded readings, our IGA "
        "reconstruction, defaults): [docs/optimizers.md](../optimizers.md); their structural "
        "bias: [docs/structural_bias.md](../structural_bias.md)",
        "- the leaderboard pipeline whose cells, store and statistics Case 1 uses: "
        "[docs/leaderboard.md](../leaderboard.md)", "",
        "Files: " + ", ".join(f"[{f}]({f})" for f in files), ""]


# ================================================================================================
# markdown: Case 1
# ================================================================================================
def _case1_intro(c1: Case1, cfg) -> list[str]:
    spec = c1.spec
    return [
        "## Case 1: tuning NFTSMC-LESO on steps (Fig. 3, Table 2)", "",
        f"Task `{spec.name}` ({spec.description}; horizon {spec.horizon:g} s), "
        f"{cfg.runs} paired runs per optimizer at budget {cfg.budget} evaluations (G_s = 20, "
        "T_max = 100 gives 2000), each run trained on one gust seed (common to every optimizer "
        "in that run) and scored on a held-out bank of 32 gust seeds: leaderboard cells "
        "(`experiments.leaderboard` on `experiments.runtime`: plan, cells, store, stats). "
        "`afoa` and `foa` are the "
        "paper's algorithms in the project's faithful reading: Pan's encoding (docs/model.md "
        "#24) and eq. (48) on the raw cost with a step cap the paper does not print (#27). "
        "`iga` is **our reconstruction** of the paper's IGA, which the paper does not define. "
        "The other AFOA/FOA variants (`" + "`, `".join(c1.ours) + "`) are our readings "
        "([docs/optimizers.md](../optimizers.md)); `afoa-scaled` reads eq. (48) on the cost "
        "relative to the first iteration's best (scale-free), and the summary judges the "
        "paper's AFOA claim under both readings.", "",
        "The paper's costs are \"normalized with the objective functions\", a normalisation it "
        "does not define. The summary puts the paper's values beside the **channel mean** of "
        "the three ITSEs (the task cost / 3; at the Table 2 gains it is "
        f"{c1.ref_heldout / 3:.4g} on the held-out bank, close to Fig. 3's 0.002); the "
        "table below also gives the sum (the task cost, docs/model.md #23) and the cost "
        "relative to the Table 2 gains' cost on the same training scenario. A failed run "
        "counts as +inf (the worst) in these medians.", ""]


def _family_md(f, n: int, om) -> list[str]:
    head = (f"**{f.label}**: Holm over {f.size} comparison{'s' * (f.size != 1)}, smallest "
            f"reachable p Holm {f.floor:.2g}.")
    if not f.tests:
        return [head + f" With {n} runs this family cannot reject: not tested.", ""]
    L = [head + (f" It cannot reject with {n} runs: shown, not read." if not f.can_reject
                 else "")
         + (" The omnibus test did not reject: shown, not read." if om is not None
            and not om.rejects else ""), ""]
    return L + table(["a", "b", "median diff", "rank-biserial", "p", "p (Holm)",
                      "P(a < b) [95% CI]"],
                     [[w.a, w.b, _g(w.median_diff, "+.3g"), f"{w.rank_biserial:+.2f}",
                       f"{w.p:.2g}", f"{w.p_holm:.2g}",
                       f"{w.poi:.2f} [{_g(w.poi_ci[0], '.2f')}, {_g(w.poi_ci[1], '.2f')}]"]
                      for w in f.tests])


def _case1_tests_md(c1: Case1) -> list[str]:
    cmp, n, k = c1.comparison, c1.blocks, len(c1.names)
    if cmp["cd"] is None:
        return []
    om = cmp["omnibus"]
    L = [f"Paired tests on the final training cost ({n} runs x {k} optimizers; a failed run "
         "ranks last in its run). "
         + (f"Omnibus: Friedman chi^2 = {om.chi2:.4g}, p = {om.p:.2g}; Iman-Davenport F = "
            f"{_g(om.F)}, p = {_g(om.p_F, '.2g')} "
            f"({'rejects' if om.rejects else 'does not reject'} at {verdict.ALPHA:g}). "
            if om is not None else "")
         + "Mean ranks: " + ", ".join(f"{o} {r:.2f}" for o, r in sorted(
             zip(c1.names, cmp["ranks"], strict=True), key=lambda t: t[1]))
         + f"; Nemenyi CD = {cmp['cd']:.2f}. Wilcoxon signed-rank tests against a control, "
           "each family Holm-corrected on its own (negative median diff / rank-biserial: the "
           "first is lower):", ""]
    for f in cmp["families"]:
        L += _family_md(f, n, om)
    return L


def _case1_tables(c1: Case1) -> list[str]:
    L = table(["optimizer", "reading", "runs (failed)", "final cost (sum)", "channel mean",
               "relative to Table 2", "held-out cost (sum)", "held-out / Table 2",
               "median run [s]"],
              [[s.optimizer, s.reading, f"{s.runs} ({s.failed})" if s.failed else s.runs,
                s.final_sum.fmt(), s.final_mean.fmt(), s.final_rel.fmt(".3g"), s.heldout.fmt(),
                s.heldout_rel.fmt(".3g"), _g(s.wall_s, ".1f")] for s in c1.summary])
    L += [f"Table 2 gains: training cost (sum) median {c1.ref_train_median:.4g} over the runs' "
          f"scenarios, held-out {c1.ref_heldout:.4g}.", ""]
    return L + _case1_tests_md(c1)


def _best_gains_md(c1: Case1) -> list[str]:
    import quad_att_env as qa

    names12 = qa.make_task("paper-step").space.names
    t2 = qa.paper_gains("nftsmc-leso")
    hdr = ["gain", "Table 2"] + [f"best {b.label}" + (f" ({b.optimizer})"
                                                      if b.label == "overall" else "")
                                 for b in c1.best]
    rows = [[n, f"{t2[i]:.4g}"] + [f"{b.gains[i]:.4g}" for b in c1.best]
            for i, n in enumerate(names12)]
    rows.append(["held-out cost (sum)", f"{c1.ref_heldout:.4g}"]
                + [f"{b.heldout_cost:.4g}" for b in c1.best])
    return ["Best gains found (the run with the lowest held-out cost) beside Table 2:", ""] \
        + table(hdr, rows)


def _case1_md(an: PaperAnalysis, figs) -> list[str]:
    c1 = an.case1
    if c1 is None:
        return ["## Case 1", "", "No Case 1 cell in the store yet.", ""]
    L = _case1_intro(c1, an.cfg) + _case1_tables(c1)
    L += _fig("fig3_iteration.png", "Fig. 3 rerun", figs) + _best_gains_md(c1)
    for b in c1.responses:
        L += _fig(f"fig4-7_best_{b.label}.png", f"best {b.label} response", figs)
    return L


# ================================================================================================
# markdown: Cases 2 and 3
# ================================================================================================
def _case2_md(an: PaperAnalysis, figs) -> list[str]:
    cfg = an.cfg
    L = ["## Case 2: LESO vs ESO robustness against gust amplitude (Fig. 8)", "",
         f"Table 2 gains, all three channels stepped as in Case 1, the observer swapped in all "
         f"channels, robustness (eq. 51, per sample) on pitch (docs/model.md #21), "
         f"{cfg.seeds2} gust seeds (0..{cfg.seeds2 - 1}) per amplitude, "
         f"{len(cfg.amplitudes)} amplitudes log-spaced on [0.01, 100]; paired by seed (ESO and "
         "LESO see the same gust). The ESO's numbers are ours (docs/model.md #17; the "
         "sensitivity section varies them), and the absolute robustness values depend on the "
         "gust's 0.1 s hold (#3; a 0.25 s hold is a setting).", ""]
    c2 = an.case2.get(an.base)
    if c2 is None:
        return L + ["Not in the store yet.", ""]
    L += _fig("fig8_robustness.png", "Fig. 8 rerun", figs)
    L += table(["amplitude", "LESO robustness [%]", "ESO robustness [%]", "median ESO - LESO",
                "Holm p (smallest reachable)", "stronger"],
               [[f"{a:.3g}", sl.fmt(".4g"), se.fmt(".4g"), f"{pv.median_diff:+.3g}",
                 f"{pv.p_holm:.2g} ({pv.floor:.2g})", stronger(pv)]
                for a, sl, se, pv in zip(c2.amps, c2.leso, c2.eso, c2.per, strict=True)])
    cr = ", ".join(f"{c:.3g}" for c in c2.cross)
    L += [("The median curves cross at amplitude " + cr + ".") if cr
          else "The median curves do not cross on [0.01, 100].",
          f"Trend per seed: LESO {c2.trends[0].text()}; ESO {c2.trends[1].text()}."]
    if c2.n_failed:
        L.append(f"{c2.n_failed} episodes failed (from amplitude {c2.first_failed:.3g}; "
                 f"{c2.failures}).")
    return L + [""]


def _case3_md(an: PaperAnalysis, figs) -> list[str]:
    import quad_att_env as qa

    cfg = an.cfg
    L = ["## Case 3: NFTSMC-LESO vs SMC-LESO vs LADRC (Table 3, Figs. 9-10)", "",
         f"Task `paper-cosine`: roll follows eq. (52), pitch and yaw hold 0, gust x10 on every "
         f"channel, each controller in all three channels with its table gains (Tables 2, 5, 6; "
         f"docs/model.md #20), metrics on roll, median [q25, q75] over {cfg.seeds3} gust seeds "
         f"(0..{cfg.seeds3 - 1}), as printed (no torque limits). ME is set by the reference: "
         "eq. (52) jumps by 0.1 rad at t = 5 s (docs/model.md #19), so any controller that "
         "holds roll near 0 before it has ME >= 0.1 rad, and the paper's three MEs differ by "
         "0.0022 rad: the ME tolerance is a tenth of that.", ""]
    c3 = an.case3.get(an.base)
    if c3 is None:
        return L + ["Not in the store yet.", ""]
    L += table(["metric", "controller", "paper (Table 3)", "ours", "tolerance", "verdict"],
               [[METRIC_LABEL[m], c, TABLE3[m][i], nv.ours.fmt(".4g"), f"{nv.tol:.2g}",
                 nv.text()]
                for m in TABLE3 for i, c in enumerate(cases.CONTROLLERS)
                for nv in (c3.numbers[(m, c)],)])
    L += ["Peak roll torque (median over seeds): " + ", ".join(
        f"{c} {c3.peak_roll[c].median:.3g} N m" for c in cases.CONTROLLERS)
        + f"; the assumed roll limit is {qa.PAPER_PARAMS.paper_torque_limit[0]:.3f} N m "
          "(thrust-to-weight 2 assumed, docs/model.md #7).", ""]
    return L + _fig("fig9-10_case3.png", "Figs. 9-10 rerun", figs)


# ================================================================================================
# markdown: sensitivity
# ================================================================================================
def _short(v: str) -> str:
    return {verdict.REPRODUCED: "repr.", verdict.HOLDS: "holds", verdict.NOT_HOLDS: "NO",
            verdict.UNDECIDED: "undec.", verdict.UNDERPOWERED: "low power",
            verdict.ALL_FAILED: "all failed",
            verdict.HOLDS_IN_PART: "in part"}.get(v, v)


def _cell1(c) -> str:
    """A compact Case 1 sensitivity cell: our median and the verdict."""
    if c.id.startswith("fig3-superior"):
        return f"**{c.shown}** ({c.ours})"
    return f"{c.ours.split(' [')[0]}: {c.shown}"


SENS_INTRO = (
    "Every verdict recomputed under other model settings, one change at a time from the "
    "settings as printed, plus the combinations named below. `holds`, `in part` (holds in "
    "part: a flat tail), `NO` (does not hold), `undec.` (undecided: the test could have "
    "decided and did not), `low power` (underpowered: no outcome could reach p < 0.05 with "
    "this many seeds or runs), `repr.` (reproduced), `differs`, `all failed` (every seed lost "
    "control or diverged, docs/model.md #26; the failed channel is named). A failed run "
    "counts as worse than any finite one. Nothing here is tuned to match a table: each row is "
    "a documented option of the model.")


def _sens1_md(c1: Case1) -> list[str]:
    v0 = c1.variants[0].claims
    L = ["### Case 1", "",
         "Normalisations and cost forms of the same runs, and (full report) two reruns of "
         "the paper's three optimizers: the channel-mean cost as the objective (AFOA's "
         "step law eq. (48) depends on the cost's scale, so this is not the same run "
         "divided by 3) and the assumed torque limits (leaderboard task `paper-step-limited`: "
         + cases.limit_assumptions() + ").", ""]
    return L + table(["variant"] + [v0[k].claim for k in v0],
                     [[v.label] + [_cell1(v.claims[k]) if k in v.claims else "n/a" for k in v0]
                      for v in c1.variants])


def _failed3(c3: Case3, rmse) -> str:
    n = "/".join(str(rmse[c].n_div) for c in cases.CONTROLLERS)
    why = "; ".join(f"{SHORT[c]} {c3.failures[c]}" for c in cases.CONTROLLERS if c3.failures[c])
    return n + (f" ({why})" if why else "")


def _sens3_row(s: cases.Setting, c3: Case3) -> list[str]:
    cl = {c.id: c.verdict for c in c3.claims}
    rmse = {c: c3.numbers[("rmse", c)].ours for c in cases.CONTROLLERS}
    med = {SHORT[c]: rmse[c].median for c in cases.CONTROLLERS}
    rank = (" < ".join(sorted(med, key=lambda k: med[k]))
            if all(math.isfinite(v) for v in med.values()) else "n/a")
    return [f"`{s.key}`: {s.label}", _failed3(c3, rmse),
            " / ".join(_g(rmse[c].median, ".3g") for c in cases.CONTROLLERS), rank,
            _short(cl["t3-order-rmse"]), _short(cl["t3-order-me"]),
            _short(cl["t3-order-mean_e"]), _short(cl["t3-robust"]),
            f"{_short(cl['t3-ratio-smc-leso'])}, {_short(cl['t3-ratio-ladrc'])}",
            f"{c3.reproduced}/12"]


def _sens3_md(an: PaperAnalysis, figs) -> list[str]:
    L = ["### Case 3", "",
         "Per setting: seeds that failed, i.e. lost control or diverged (NFTSMC / SMC / "
         "LADRC; the channel that lost control and when), roll RMSE medians and their ranking "
         "(the paper's: NFTSMC < LADRC < SMC), the ordering claims, the robustness claim, the "
         "two RMSE ratios (66.67 %, 81.16 %) and how many of the 12 Table 3 numbers are "
         "reproduced.", ""]
    L += table(["setting", "failed", "RMSE N / S / L", "ranking", "RMSE order", "ME order",
                "|MeanE| order", "robustness N < L", "ratios", "Table 3 reproduced"],
               [_sens3_row(s, an.case3[s.key]) for s in an.settings if s.key in an.case3])
    if len(limit_sweep(an)) >= 2:
        L += _fig("sens_case3_limit.png", "Case 3 RMSE vs torque limit", figs)
    return L


def _sens2_row(s: cases.Setting, c2: Case2) -> list[str]:
    cl = {c.id: c.verdict for c in c2.claims}
    nd = (f"{c2.n_failed} (from amplitude {c2.first_failed:.3g}; {c2.failures})"
          if c2.n_failed else "0")
    return [f"`{s.key}`", _short(cl["fig8-eso-low"]), _short(cl["fig8-leso-high"]),
            _short(cl["fig8-decrease"]), ", ".join(f"{c:.3g}" for c in c2.cross) or "none",
            _g(c2.eso[-1].median - c2.leso[-1].median, "+.2f"), nd]


def _sens_md(an: PaperAnalysis, figs) -> list[str]:
    L = ["## Sensitivity", "", SENS_INTRO, ""]
    if an.missing:
        L += ["Not in the store: " + ", ".join(an.missing), ""]
    if an.case1 is not None:
        L += _sens1_md(an.case1)
    if an.case3:
        L += _sens3_md(an, figs)
    if an.case2:
        L += ["### Case 2", ""]
        L += table(["setting", "ESO > LESO on [0.01, 1]", "LESO > ESO on [10, 100]",
                    "decreasing", "crossings", "ESO - LESO at 100 [pp]", "failed episodes"],
                   [_sens2_row(s, an.case2[s.key]) for s in an.settings if s.key in an.case2])
    return L


# ================================================================================================
def markdown(an: PaperAnalysis, command: str, provenance: str, figs, files) -> str:
    """REPORT.md: ``figs`` the figures written (linked where they belong), ``files`` every
    file of the report (listed at the end)."""
    L = _head_md(an, command, provenance)
    L += _case1_md(an, figs) + _case2_md(an, figs) + _case3_md(an, figs) + _sens_md(an, figs)
    return "\n".join(L + _tail_md(files))


def write_report(store, cfg, cells_by, specs, refs, out_dir, command, prov) -> list[str]:
    """Everything in ``out_dir``; returns the file names written (REPORT.md, the CSVs, the
    figures)."""
    an = analyse(store, cfg, cells_by, specs, refs)
    figs = write_figures(an, out_dir)
    files = sorted(write_csvs(an, out_dir)) + sorted(figs)
    text = markdown(an, command, provenance_text(an, prov, timing(store, an.rows_by)), figs,
                    files)
    with open(os.path.join(out_dir, "REPORT.md"), "w") as f:
        f.write(text)
    return ["REPORT.md"] + files
