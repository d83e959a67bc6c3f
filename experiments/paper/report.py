"""REPORT.md, its CSVs and figures, from the store alone (the analysis never simulates a
training run; it simulates one episode per response figure).

Analyses (:func:`analyse_case1`, :func:`analyse_case2`, :func:`analyse_case3`) turn stored
results into claims: ``{"claim", "paper", "ours", "verdict"}`` rows, the same function for
the summary table and for every row of the sensitivity tables.
"""
from __future__ import annotations

import csv
import math
import os

import numpy as np
from scipy import stats as ss

from experiments.leaderboard import stats as S

from . import cases as C
from . import verdict as V

TABLE3 = {  # Table 3 of the paper (NFTSMC-LESO, SMC-LESO, LADRC), printed strings
    "rmse": ("0.0056", "0.0084", "0.0069"),
    "me": ("0.1006", "0.1027", "0.1005"),
    "mean_e": ("0.0002", "0.0011", "0.0007"),
    "robustness": ("98.5372%", "96.9951%", "99.1008%"),
}
METRIC_LABEL = {"rmse": "RMSE [rad]", "me": "ME [rad]", "mean_e": "MeanE [rad]",
                "robustness": "robustness [%]"}
FIG3 = {"afoa": "0.002", "foa": "0.014", "iga": "0.005"}   # minimum costs read in the text
FIG3_RATIOS = {"foa": "14.3", "iga": "40"}                 # AFOA's minimum as % of theirs
RATIOS3 = {"smc-leso": "66.67", "ladrc": "81.16"}          # RMSE of NFTSMC-LESO as % of theirs
SHORT = {"nftsmc-leso": "NFTSMC", "smc-leso": "SMC", "ladrc": "LADRC"}
DPI = 80


def _g(v, f=".4g"):
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:{f}}"


def write_csv(path, rows) -> None:
    if not rows:
        rows = [{"empty": ""}]
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


# ================================================================================================
# Case 1
# ================================================================================================
def analyse_case1(rows, paper_train: dict, key: str = "final_cost", form: str = "mean",
                  runs=None) -> dict:
    """Claims of Fig. 3 from done leaderboard rows of one task.

    ``form``: how our cost is put beside the paper's "normalized" values: ``sum`` (the task
    cost, docs/model.md #23), ``mean`` (sum / 3: the channel mean) or ``relative`` (the run's
    cost over the Table 2 gains' cost on the same scenario). ``paper_train[run]`` is that
    reference cost (on held-out rows: the held-out one, same for every run).
    """
    done = [r for r in rows if r["status"] == "done" and (runs is None or r["run"] in runs)]
    names = sorted({r["optimizer"] for r in done})

    def norm(r):
        v = r[key]
        if form == "mean":
            return v / 3.0 if not r["task"].endswith("-mean") else v
        if form == "relative":
            return v / paper_train[r["run"]]
        return v

    vals = {o: np.array([norm(r) for r in done if r["optimizer"] == o]) for o in names}
    claims = []
    for o, printed in FIG3.items():
        if o in vals:
            nv = V.number_verdict(printed, vals[o])
            claims.append({"id": f"fig3-{o}", "claim": f"minimum cost of {o.upper()} (Fig. 3)",
                           "paper": printed, "ours": nv.ours.fmt(), "verdict": nv.text(),
                           "v": nv.verdict})
    for o, printed in FIG3_RATIOS.items():
        if "afoa" in vals and o in vals and vals["afoa"].size and vals[o].size:
            ratio = 100 * np.median(vals["afoa"]) / np.median(vals[o])
            nv = V.number_verdict(printed, [ratio])
            claims.append({"id": f"fig3-ratio-{o}",
                           "claim": f"AFOA's minimum as % of {o.upper()}'s (ratio of medians)",
                           "paper": printed + "%", "ours": f"{ratio:.3g}%",
                           "verdict": nv.text(), "v": nv.verdict})
    sup = superiority(done, key)
    if sup is not None:
        claims.append(sup)
    return {"values": vals, "claims": claims, "names": names}


def superiority(done, key: str = "final_cost") -> dict | None:
    """"AFOA is superior to FOA and IGA": paired Wilcoxon afoa vs foa and vs iga, Holm."""
    sub = [r for r in done if r["optimizer"] in C.PAPER_OPTIMIZERS]
    names, runs, M = S.paired_table(sub, key)
    if "afoa" not in names or len(runs) < 1 or len(names) < 2:
        return None
    ia = names.index("afoa")
    others = [o for o in ("foa", "iga") if o in names]
    fam = V.order_family([(M[:, ia], M[:, names.index(o)]) for o in others], lower=True)
    ours = "; ".join(f"vs {o.upper()}: {v.verdict}, median diff {v.median_diff:+.3g}, Holm p "
                     f"{v.p_holm:.2g}" for o, v in zip(others, fam, strict=True))
    v = V.combine(fam)
    return {"id": "fig3-superior", "claim": "AFOA is superior to FOA and IGA "
            f"(paired Wilcoxon + Holm on {len(runs)} runs)", "paper": "AFOA lowest",
            "ours": ours, "verdict": v, "v": v}


def case1_summary(rows, paper_train, paper_heldout) -> list[dict]:
    out = []
    for o in sorted({r["optimizer"] for r in rows}):
        rs = [r for r in rows if r["optimizer"] == o and r["status"] == "done"]
        if not rs:
            continue
        fc = np.array([r["final_cost"] for r in rs])
        rel = np.array([r["final_cost"] / paper_train[r["run"]] for r in rs])
        ho = np.array([r["heldout_cost"] for r in rs])
        out.append({"optimizer": o, "reading": "paper" if o in C.PAPER_OPTIMIZERS else "ours",
                    "runs": len(rs), "final_sum": V.summarize(fc), "final_mean":
                    V.summarize(fc / 3), "final_rel": V.summarize(rel),
                    "heldout": V.summarize(ho), "heldout_rel": V.summarize(ho / paper_heldout),
                    "wall_s": float(np.median([r["wall_s"] for r in rs])),
                    "failed": sum(r["optimizer"] == o and r["status"] == "failed" for r in rows)})
    return out


def fig3(rows, budget, path, title):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    grid = np.unique(np.round(np.geomspace(1, budget, 60))).astype(int)
    for o in sorted({r["optimizer"] for r in rows if r["status"] == "done"}):
        H = np.array([S.best_so_far(r["history"], grid) for r in rows
                      if r["optimizer"] == o and r["status"] == "done"])
        med = np.nanmedian(H, axis=0)
        ls = "-" if o in C.PAPER_OPTIMIZERS else ":"
        ax.plot(grid, med, ls, label=o)
        ax.fill_between(grid, np.nanpercentile(H, 25, axis=0), np.nanpercentile(H, 75, axis=0),
                        alpha=0.15)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("best training cost (sum of ITSE)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.14, top=0.9)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def episode_png(result, path, title):
    from quad_att_env.plots import episode_figure

    plt = _plt()
    fig = episode_figure(result, title)
    fig.set_size_inches(10, 6.2)
    for ax in fig.axes:
        ax.tick_params(labelsize=7)
        ax.title.set_fontsize(8)
        ax.yaxis.label.set_fontsize(7)
    fig.savefig(path, dpi=DPI - 10)
    plt.close(fig)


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


def analyse_case2(payload, setting) -> dict:
    amps = payload["amplitudes"]
    arr = case2_arrays(payload, setting)
    (le, ld), (ee, ed) = arr["leso"], arr["eso"]
    lev = np.array([V.with_divergence(le[i], ld[i], worse_high=False) for i in range(len(amps))])
    eev = np.array([V.with_divergence(ee[i], ed[i], worse_high=False) for i in range(len(amps))])
    per = V.order_family([(eev[i], lev[i]) for i in range(len(amps))], lower=False)  # ESO > LESO
    ml = np.array([V.summarize(le[i], ld[i]).median for i in range(len(amps))])
    me = np.array([V.summarize(ee[i], ed[i]).median for i in range(len(amps))])
    cross = V.crossings(amps, ml, me)
    eso_low = V.interval_claim(amps, per, 0.01, 1.0)
    rev = [V.OrderVerdict({V.HOLDS: V.NOT_HOLDS, V.NOT_HOLDS: V.HOLDS}.get(v.verdict, v.verdict),
                          v.p_holm, -v.median_diff, v.n) for v in per]
    leso_high = V.interval_claim(amps, rev, 10.0, 100.0)

    def trend(vals, div):
        x = np.repeat(np.log10(amps), vals.shape[1])
        y = V.with_divergence(vals.ravel(), div.ravel(), worse_high=False)
        rho, p = ss.spearmanr(x, y)
        if not np.isfinite(rho):
            return V.UNDECIDED, 0.0, 1.0
        v = V.HOLDS if (p < V.ALPHA and rho < 0) else V.NOT_HOLDS if (p < V.ALPHA and rho > 0) \
            else V.UNDECIDED
        return v, float(rho), float(p)

    tl, te = trend(le, ld), trend(ee, ed)
    dec = V.combine([tl[0], te[0]])

    def rng(m):
        return f"LESO {ml[m].min():.2f}-{ml[m].max():.2f}, ESO {me[m].min():.2f}-{me[m].max():.2f}"

    a = np.array(amps)
    lo_m, hi_m = (a >= 0.01 - 1e-12) & (a <= 1 + 1e-9), (a >= 10 - 1e-9) & (a <= 100 + 1e-9)
    cr = ", ".join(f"{c:.3g}" for c in cross) or "none on the grid"
    claims = [
        {"id": "fig8-eso-low", "claim": "ESO more robust than LESO for amplitudes in [0.01, 1]",
         "paper": "ESO > LESO", "ours": f"median {rng(lo_m)} %", "verdict": eso_low,
         "v": eso_low},
        {"id": "fig8-leso-high", "claim": "LESO more robust than ESO for amplitudes in [10, 100] "
         "(\"LESO is more suitable for big amplitude\")", "paper": "LESO > ESO",
         "ours": f"median {rng(hi_m)} %; medians cross at {cr}", "verdict": leso_high,
         "v": leso_high},
        {"id": "fig8-decrease", "claim": "robustness decreases as the amplitude grows",
         "paper": "decreasing", "ours": f"Spearman rho LESO {tl[1]:+.2f}, ESO {te[1]:+.2f}",
         "verdict": dec, "v": dec},
    ]
    return {"amps": amps, "per": per, "ml": ml, "me": me, "cross": cross, "claims": claims,
            "arr": arr}


def fig8(an, path, title):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    for o, lab in (("leso", "LESO"), ("eso", "ESO")):
        vals, div = an["arr"][o]
        s = [V.summarize(vals[i], div[i]) for i in range(len(an["amps"]))]
        ax.plot(an["amps"], [x.median for x in s], "o-", ms=3, label=f"{lab} (median)")
        ax.fill_between(an["amps"], [x.q25 for x in s], [x.q75 for x in s], alpha=0.25)
    for c in an["cross"]:
        ax.axvline(c, color="k", lw=0.6, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("gust amplitude (x eq. (7) torque)")
    ax.set_ylabel("pitch robustness [%]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.15, top=0.9)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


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


def analyse_case3(payload, setting) -> dict:
    ctrl = C.CONTROLLERS
    numbers, claims = {}, []
    for m, printed in TABLE3.items():
        arr = case3_arrays(payload, setting, m)
        for c, p in zip(ctrl, printed, strict=True):
            vals, div = arr[c]
            nv = V.number_verdict(p, vals, div, percent=(m == "robustness"))
            numbers[(m, c)] = nv
            claims.append({"id": f"t3-{m}-{c}", "claim": f"Table 3 {METRIC_LABEL[m]}, {c}",
                           "paper": p, "ours": nv.ours.fmt(".4g"),
                           "verdict": nv.text(m == "robustness"), "v": nv.verdict})
    # "NFTSMC-LESO performs better than SMC-LESO and LADRC" (RMSE; "similar" with ME, MeanE)
    pairs, labels = [], []
    for m in ("rmse", "me", "mean_e"):
        arr = case3_arrays(payload, setting, m)
        fx = np.abs if m == "mean_e" else (lambda x: x)
        n = V.with_divergence(fx(arr["nftsmc-leso"][0]), arr["nftsmc-leso"][1])
        for o in ("smc-leso", "ladrc"):
            pairs.append((n, V.with_divergence(fx(arr[o][0]), arr[o][1])))
            labels.append((m, o))
    fam = V.order_family(pairs, lower=True)
    by = dict(zip(labels, fam, strict=True))
    for m, lab in (("rmse", "RMSE"), ("me", "ME"), ("mean_e", "|MeanE|")):
        vs = [by[(m, "smc-leso")], by[(m, "ladrc")]]
        v = V.combine(vs)
        claims.append({"id": f"t3-order-{m}", "claim": f"NFTSMC-LESO lower {lab} than SMC-LESO "
                       "and LADRC", "paper": "NFTSMC lowest",
                       "ours": f"vs SMC: {vs[0].text()}; vs LADRC: {vs[1].text()}",
                       "verdict": v, "v": v})
    rm = case3_arrays(payload, setting, "rmse")
    for o, printed in RATIOS3.items():
        ok = ~rm["nftsmc-leso"][1] & ~rm[o][1]
        r = 100 * rm["nftsmc-leso"][0][ok] / rm[o][0][ok]
        nv = V.number_verdict(printed, r) if r.size else V.number_verdict(printed, [], [True])
        claims.append({"id": f"t3-ratio-{o}", "claim": f"RMSE of NFTSMC-LESO as % of {o}'s",
                       "paper": printed + "%", "ours": nv.ours.fmt(".4g") + "%",
                       "verdict": nv.text(), "v": nv.verdict})
    rb = case3_arrays(payload, setting, "robustness")
    a = V.with_divergence(rb["nftsmc-leso"][0], rb["nftsmc-leso"][1], worse_high=False)
    b = V.with_divergence(rb["ladrc"][0], rb["ladrc"][1], worse_high=False)
    ov = V.order_verdict(a, b, lower=True)
    gap = V.summarize(b - a)
    v = ov.verdict
    if v == V.HOLDS and gap.median > 2.0:
        v = "holds, but not slightly"
    claims.append({"id": "t3-robust", "claim": "robustness of NFTSMC-LESO slightly weaker than "
                   "LADRC's", "paper": "0.56 pp below",
                   "ours": f"LADRC - NFTSMC = {gap.fmt('.3g')} pp, Holm p {ov.p_holm:.2g}",
                   "verdict": v, "v": v})
    return {"numbers": numbers, "claims": claims}


def fig9_10(results, path, title):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True)
    for c, res in results.items():
        t = res.traces["t"]
        a1.plot(t, res.traces["angle"][:, 0], lw=1, label=c)
        a2.plot(t, res.traces["torque"][:, 0], lw=0.8, label=c)
    t = next(iter(results.values())).traces
    a1.plot(t["t"], t["reference"][:, 0], "k--", lw=0.8, label="reference eq. (52)")
    a1.set_ylabel("roll [rad] (Fig. 9)")
    a2.set_ylabel("roll torque [N m] (Fig. 10)")
    a2.set_yscale("symlog", linthresh=1.0)
    a2.set_xlabel("t [s]")
    a1.legend(fontsize=7)
    a1.set_title(title, fontsize=9)
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.1, top=0.93, hspace=0.08)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def fig_limits(sens3, limits, path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    for c in C.CONTROLLERS:
        ys, lo, hi = [], [], []
        for u in limits:
            nv = sens3[f"uniform-{u:g}"]["numbers"][("rmse", c)]
            ys.append(nv.ours.median)
            lo.append(nv.ours.q25)
            hi.append(nv.ours.q75)
        ax.plot(limits, ys, "o-", ms=3, label=c)
        ax.fill_between(limits, lo, hi, alpha=0.2)
    for p in TABLE3["rmse"]:
        ax.axhline(float(p), lw=0.6, ls=":", color="k")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(limits, [f"{u:g}" for u in limits])
    ax.set_xlabel("uniform torque limit on all channels [N m]")
    ax.set_ylabel("Case 3 roll RMSE [rad]")
    ax.set_title("Case 3 roll RMSE vs torque limit (NaN: failed); dotted: Table 3", fontsize=8)
    ax.legend(fontsize=7)
    fig.subplots_adjust(left=0.17, right=0.97, bottom=0.15, top=0.9)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


# ================================================================================================
# markdown
# ================================================================================================
def table(header, rows) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(x).replace("|", "/") for x in r) + " |" for r in rows]
    return out + [""]


MODEL_LINKS = [
    ("gust law (zoh default, filtered offered)", "#3", "plant-and-disturbance"),
    ("what the amplitude scales (the gust torque)", "#4", "plant-and-disturbance"),
    ("eq. (7)'s yaw term as printed (our `GustSpec(yaw=\"signed\")` reading offered)", "#5",
     "plant-and-disturbance"),
    ("torque limits: none as printed, `paper` derived from Table 1", "#7",
     "plant-and-disturbance"),
    ("LESO gains, b = 1/I", "#9", "observer-and-control-laws"),
    ("sig with tanh (sign offered)", "#11", "observer-and-control-laws"),
    ("NFTSMC-LESO law", "#13", "observer-and-control-laws"),
    ("SMC-LESO reading", "#15", "observer-and-control-laws"),
    ("LADRC reading", "#16", "observer-and-control-laws"),
    ("ESO numbers", "#17", "observer-and-control-laws"),
    ("Case 1 horizon and steps", "#18", "cases-and-metrics"),
    ("eq. (52) reference", "#19", "cases-and-metrics"),
    ("Case 3 channels and metrics on roll", "#20", "cases-and-metrics"),
    ("Case 2 on pitch", "#21", "cases-and-metrics"),
    ("metrics, robustness continuous vs per-sample", "#22", "cases-and-metrics"),
    ("Case 1 cost: ITSE summed, unnormalised", "#23", "cases-and-metrics"),
    ("FOA/AFOA encodings and BestSmell readings", "#24", "cases-and-metrics"),
    ("RK4 at 1 ms", "#25", "numerics"),
    ("divergence cost", "#26", "numerics"),
]


def markdown(ctx) -> str:
    cfg = ctx["cfg"]
    L = [f"# Ding & Li (2020) rerun: `quadatt paper`{' (QUICK)' if cfg.name == 'quick' else ''}",
         "", f"**{cfg.label.rstrip('.')}.**", ""]
    L += [f"Command: `{ctx['command']}`. " + ctx["provenance"], ""]
    L += ["Verdict rules (`experiments/paper/verdict.py`): a number of the paper is *reproduced* "
          f"when it lies within the tolerance of our median (max of {V.REL_TOL:.0%} relative and "
          "half a unit of its last printed digit; for robustness in %: "
          f"{V.ABS_TOL_PP} percentage points) or inside our spread (the interquartile range over "
          "seeds or runs, shown as median [q25, q75]); otherwise it *differs*, by the ratio and "
          "difference shown. An ordering *holds* when the paired Wilcoxon signed-rank test with "
          f"Holm's correction over the claim's family (the leaderboard's `stats.py`) gives p < "
          f"{V.ALPHA} in the claimed direction, *does not hold* when p < {V.ALPHA} the other way, "
          "and is *undecided* otherwise (the difference stays inside the seed spread). Diverged "
          "runs count as worse than any finite one.", ""]
    L += ["## Summary", "",
          "Settings as printed (no torque limits, tanh in sig, zoh gust, eq. (7)'s yaw as "
          "printed, continuous robustness). Case 1 costs are put beside the paper's "
          "\"normalized\" values as the channel mean of the three ITSEs (the task cost / 3) of "
          "the final training cost; the sum and the cost relative to the Table 2 gains are in "
          "the Case 1 section. Where a verdict changes under other settings, the last column "
          "says so (details in [Sensitivity](#sensitivity)).", ""]
    L += table(["claim", "paper", "ours", "verdict", "changes under"],
               [[c["claim"], c["paper"], c["ours"], c["verdict"], ctx["flips"].get(c["id"], "")]
                for c in ctx["summary"]])
    L += ctx["case1_md"] + ctx["case2_md"] + ctx["case3_md"] + ctx["sens_md"]
    L += ["## Modelling choices", "",
          "Every choice the paper leaves open, as the project makes it (numbers are "
          "[docs/model.md](../model.md) entries):", ""]
    L += [f"- {text}: [docs/model.md {n}](../model.md#{anchor})" for text, n, anchor
          in MODEL_LINKS]
    L += ["- the optimizers (Pan's 1/Dist encoding, the direct-coded readings, IGA, defaults): "
          "[docs/optimizers.md](../optimizers.md); their structural bias: "
          "[docs/structural_bias.md](../structural_bias.md)",
          "- the leaderboard pipeline whose cells, store and statistics Case 1 uses: "
          "[docs/leaderboard.md](../leaderboard.md)", "",
          "Files: " + ", ".join(f"[{f}]({f})" for f in ctx["files"]), ""]
    return "\n".join(L)


# ================================================================================================
# the whole report
# ================================================================================================
def _case1_md(ctx, rows_by, refs, specs, cfg, out_dir, files) -> list[str]:
    import quad_att_env as qa
    from experiments.leaderboard.tasks import Objective, Scenarios

    main = rows_by["main"]
    spec = specs["main"]
    L = ["## Case 1: tuning NFTSMC-LESO on steps (Fig. 3, Table 2)", "",
         f"Task `{spec.name}` ({spec.description}; horizon {spec.horizon:g} s), "
         f"{cfg.runs} paired runs per optimizer at budget {cfg.budget} evaluations (G_s = 20, "
         "T_max = 100 gives 2000), each run trained on one gust seed (common to every optimizer "
         "in that run) and scored on a held-out bank of 32 gust seeds: leaderboard cells "
         "(`experiments.leaderboard`: plan, engine, store, stats). `afoa`, `foa` and `iga` are "
         "the paper's algorithms in the project's faithful reading; the other AFOA/FOA "
         "variants (`" + "`, `".join(n for n in sorted({r['optimizer'] for r in main})
                                      if n not in C.PAPER_OPTIMIZERS) +
         "`) are our readings ([docs/optimizers.md](../optimizers.md)).", "",
         "The paper's costs are \"normalized with the objective functions\", a normalisation it "
         "does not define. The summary puts the paper's values beside the **channel mean** of "
         "the three ITSEs (the task cost / 3; at the Table 2 gains it is "
         f"{refs['main']['heldout'] / 3:.4g} on the held-out bank, close to Fig. 3's 0.002); the "
         "table below also gives the sum (the task cost, docs/model.md #23) and the cost "
         "relative to the Table 2 gains' cost on the same training scenario.", ""]
    summ = case1_summary(main, refs["main"]["train"], refs["main"]["heldout"])
    L += table(["optimizer", "reading", "runs", "final cost (sum)", "channel mean",
                "relative to Table 2", "held-out cost (sum)", "held-out / Table 2",
                "median run [s]"],
               [[s["optimizer"], s["reading"], s["runs"], s["final_sum"].fmt(),
                 s["final_mean"].fmt(), s["final_rel"].fmt(".3g"), s["heldout"].fmt(),
                 s["heldout_rel"].fmt(".3g"), f"{s['wall_s']:.1f}"] for s in summ])
    L += [f"Table 2 gains: training cost (sum) median "
          f"{np.median(list(refs['main']['train'].values())):.4g} over the runs' scenarios, "
          f"held-out {refs['main']['heldout']:.4g}.", ""]
    ctx["csv"]["case1_summary.csv"] = [
        {"optimizer": s["optimizer"], "reading": s["reading"], "runs": s["runs"],
         **{f"{k}_{q}": getattr(s[k], q) for k in ("final_sum", "final_mean", "final_rel",
                                                   "heldout", "heldout_rel")
            for q in ("median", "q25", "q75")}, "median_wall_s": s["wall_s"]} for s in summ]
    names, runs, M = S.paired_table([r for r in main if r["status"] == "done"], "final_cost")
    if len(runs) >= 1 and len(names) >= 2:
        pw = S.wilcoxon_pairs(names, M)
        L += ["Paired Wilcoxon signed-rank tests on the final training cost, every pair, Holm "
              f"over the {len(pw)} pairs (negative median diff / rank-biserial: the first is "
              "lower):", ""]
        L += table(["a", "b", "median diff", "rank-biserial", "p", "p (Holm)"],
                   [[w["a"], w["b"], f"{w['median_diff']:+.3g}", f"{w['rank_biserial']:+.2f}",
                     f"{w['p']:.2g}", f"{w['p_holm']:.2g}"] for w in pw])
    p = "fig3_iteration.png"
    fig3(main, cfg.budget, os.path.join(out_dir, p),
         f"Fig. 3 rerun: median best-so-far over {cfg.runs} runs (band: IQR); dotted: our readings")
    files.append(p)
    L += [f"![Fig. 3 rerun]({p})", ""]
    # best gains beside Table 2
    names12 = qa.make_task("paper-step").space.names
    best = {}
    for o in list(C.PAPER_OPTIMIZERS) + ["overall"]:
        rs = [r for r in main if r["status"] == "done" and (o == "overall" or r["optimizer"] == o)]
        if rs:
            best[o] = min(rs, key=lambda r: r["heldout_cost"])
    t2 = qa.paper_gains("nftsmc-leso")
    hdr = ["gain", "Table 2"] + [f"best {o}" + (f" ({b['optimizer']})" if o == "overall" else "")
                                 for o, b in best.items()]
    rows_g = [[n, f"{t2[i]:.4g}"] + [f"{b['best_gains'][i]:.4g}" for b in best.values()]
              for i, n in enumerate(names12)]
    rows_g.append(["held-out cost (sum)", f"{refs['main']['heldout']:.4g}"]
                  + [f"{b['heldout_cost']:.4g}" for b in best.values()])
    L += ["Best gains found (the run with the lowest held-out cost) beside Table 2:", ""]
    L += table(hdr, rows_g)
    held_seed = None
    for o, b in best.items():
        if o not in ("afoa", "overall") or (o == "overall" and b is best.get("afoa")):
            continue
        if held_seed is None:
            from experiments.leaderboard.tasks import heldout_scenarios
            held_seed = heldout_scenarios(spec, 0).gusts[0]
        task = Objective(spec, Scenarios((held_seed,))).nominal_task()
        res = task.simulate(np.array(b["best_gains"]), seed=held_seed)
        p = f"fig4-7_best_{o}.png"
        episode_png(res, os.path.join(out_dir, p),
                    f"Figs. 4-7 rerun: best {b['optimizer']} gains, held-out gust seed {held_seed}"
                    f" (ITSE sum {res.cost:.4g})")
        files.append(p)
        L += [f"![best {o} response]({p})", ""]
    ctx["csv"]["case1_runs.csv"] = [
        {k: r.get(k) for k in ("task", "optimizer", "run", "status", "budget", "evaluations",
                               "final_cost", "heldout_cost", "wall_s", "optimizer_seed")}
        | {"train_seed": r["train_seeds"][0] if r.get("train_seeds") else None,
           "best_gains": " ".join(f"{g:.6g}" for g in (r.get("best_gains") or []))}
        for rs in rows_by.values() for r in rs]
    return L


def _case1_sens(rows_by, refs, cfg) -> list[dict]:
    """Case 1 claims under each normalisation, cost key and variant."""
    out = []
    main = rows_by["main"]
    held_ref = {r: refs["main"]["heldout"] for r in range(cfg.runs)}
    half = set(range(max(1, cfg.runs // 2)))
    variants = [("channel mean (summary)", main, refs["main"]["train"], "final_cost", "mean", None),
                ("sum of ITSEs (task cost)", main, refs["main"]["train"], "final_cost", "sum",
                 None),
                ("relative to Table 2 gains", main, refs["main"]["train"], "final_cost",
                 "relative", None),
                ("held-out cost, channel mean", main, held_ref, "heldout_cost", "mean", None),
                ("held-out cost, relative", main, held_ref, "heldout_cost", "relative", None),
                (f"first {len(half)} runs only", main, refs["main"]["train"], "final_cost",
                 "mean", half)]
    if "mean" in rows_by:
        variants.append(("rerun with the channel-mean cost (weights 1/3)", rows_by["mean"],
                         refs["mean"]["train"], "final_cost", "mean", None))
    if "limited" in rows_by:
        variants.append(("rerun with Table-1-derived torque limits, channel mean",
                         rows_by["limited"], refs["limited"]["train"], "final_cost", "mean",
                         None))
        variants.append(("rerun with Table-1-derived torque limits, relative",
                         rows_by["limited"], refs["limited"]["train"], "final_cost",
                         "relative", None))
    for label, rows, ref, key, form, runs in variants:
        an = analyse_case1(rows, ref, key, form, runs)
        out.append({"label": label, "claims": {c["id"]: c for c in an["claims"]}})
    return out


def write_report(store, cfg, cells_by, specs, refs, out_dir, command, prov) -> list[str]:
    """Everything in ``out_dir``; returns the file names written."""
    files: list[str] = []
    ctx = {"cfg": cfg, "command": command, "csv": {}, "flips": {}, "files": files}
    ctx["provenance"] = (f"quad-att-env {prov['version']}, git {prov['git_commit'] or 'n/a'}"
                         + (" (dirty)" if prov["git_dirty"] else "")
                         + f"; numpy {prov['numpy']}, numba {prov['numba']}, scipy "
                           f"{prov['scipy']}; Python {prov['python']}.")
    rows_by = {k: store.runs({c.id for c in cs}) for k, cs in cells_by.items()}
    n_cells = sum(len(cs) for cs in cells_by.values())
    n_done = sum(r["status"] == "done" for rs in rows_by.values() for r in rs)
    if n_done < n_cells:
        ctx["provenance"] += f" Case 1: {n_done} of {n_cells} cells in the store."
    ctx["provenance"] += " " + _timing(store, rows_by)
    summary: list[dict] = []
    # ---- Case 1
    sens1 = []
    if any(r["status"] == "done" for r in rows_by["main"]):
        ctx["case1_md"] = _case1_md(ctx, rows_by, refs, specs, cfg, out_dir, files)
        sens1 = _case1_sens(rows_by, refs, cfg)
        summary += list(sens1[0]["claims"].values())
    else:
        ctx["case1_md"] = ["## Case 1", "", "No Case 1 cell in the store yet.", ""]
    # ---- Cases 2, 3 under every setting
    sets = C.settings(cfg)
    sens2, sens3, missing = {}, {}, []
    for s in sets:
        src = C.source_of(s, sets)
        for case, base, amps, target in (("case3", cfg.seeds3, None, sens3),
                                         ("case2", cfg.seeds2, cfg.amplitudes, sens2)):
            key, _ = C.eval_key(case, src, src.n_seeds(base), amps)
            payload = C.get_eval(store, key)
            if payload is None:
                missing.append(f"{case}/{s.key}")
                continue
            target[s.key] = (analyse_case3(payload, s) if case == "case3"
                             else analyse_case2(payload, s))
            target[s.key]["payload"] = payload
    base = sets[0].key
    ctx["case2_md"] = _case2_md(ctx, sens2.get(base), cfg, out_dir, files)
    ctx["case3_md"] = _case3_md(ctx, sens3.get(base), cfg, out_dir, files)
    if base in sens2:
        summary += sens2[base]["claims"]
    if base in sens3:
        summary += sens3[base]["claims"]
    ctx["summary"] = summary
    # ---- sensitivity and flips
    labels = {s.key: s.label for s in sets}
    flips: dict[str, list[str]] = {}
    sens_rows = []
    for c in summary:
        cid = c["id"]
        if cid.startswith("fig3"):
            for row in sens1[1:]:
                o = row["claims"].get(cid)
                if o is not None and o["v"] != c["v"]:
                    flips.setdefault(cid, []).append(f"{row['label']} ({o['v']})")
                if o is not None:
                    sens_rows.append({"setting": row["label"], **_flat(o)})
            continue
        pool = sens2 if cid.startswith("fig8") else sens3
        for k, an in pool.items():
            o = next(x for x in an["claims"] if x["id"] == cid)
            sens_rows.append({"setting": k, **_flat(o)})
            if k != base and o["v"] != c["v"]:
                flips.setdefault(cid, []).append(f"{k} ({o['v']})")
    ctx["flips"] = {k: _group_flips(v) for k, v in flips.items()}
    ctx["sens_md"] = _sens_md(ctx, sens1, sens2, sens3, sets, labels, cfg, out_dir, files,
                              missing)
    ctx["csv"]["claims.csv"] = [{**_flat(c), "changes_under": ctx["flips"].get(c["id"], "")}
                                for c in summary]
    ctx["csv"]["sensitivity.csv"] = sens_rows
    for name, rows in ctx["csv"].items():
        write_csv(os.path.join(out_dir, name), rows)
        files.append(name)
    files.sort(key=lambda f: (not f.endswith(".csv"), f))
    with open(os.path.join(out_dir, "REPORT.md"), "w") as f:
        f.write(markdown(ctx))
    return ["REPORT.md"] + files


def _cell1(c) -> str:
    """A compact Case 1 sensitivity cell: our median and the verdict."""
    if c["id"] == "fig3-superior":
        return f"**{c['verdict']}** ({c['ours']})"
    return f"{c['ours'].split(' [')[0]}: {c['verdict']}"


def _timing(store, rows_by) -> str:
    """Wall time of the stored work: Case 1 from the first cell's start to the last one's end
    (and the sum of cell times), Cases 2-3 as the sum of their blocks."""
    from datetime import datetime

    rs = [r for rows in rows_by.values() for r in rows if r.get("started") and r.get("ended")]
    out = []
    if rs:
        t0 = min(datetime.fromisoformat(r["started"]) for r in rs)
        t1 = max(datetime.fromisoformat(r["ended"]) for r in rs)
        out.append(f"Case 1: {len(rs)} cells, {(t1 - t0).total_seconds() / 60:.1f} min from the "
                   f"first start to the last end (cell times sum to "
                   f"{sum(r['wall_s'] for r in rs) / 3600:.2f} h; 2 shared cores).")
    w = store.db.execute("SELECT COUNT(*), SUM(wall_s) FROM paper_evals").fetchone()
    if w[0]:
        out.append(f"Cases 2-3: {w[0]} stored blocks, {w[1] / 60:.1f} min of simulation.")
    return " ".join(out)


def _group_flips(items: list[str]) -> str:
    """["a (x)", "b (x)", "c (y)"] -> "x: a, b; y: c" (settings grouped by the new verdict)."""
    by: dict[str, list[str]] = {}
    for it in items:
        name, v = it.rsplit(" (", 1)
        by.setdefault(v.rstrip(")"), []).append(name)
    return "; ".join(f"{v} under {', '.join(names)}" for v, names in by.items())


def _flat(c) -> dict:
    return {k: c[k] for k in ("id", "claim", "paper", "ours", "verdict")}


def _case2_md(ctx, an, cfg, out_dir, files) -> list[str]:
    L = ["## Case 2: LESO vs ESO robustness against gust amplitude (Fig. 8)", "",
         f"Table 2 gains, all three channels stepped as in Case 1, the observer swapped in all "
         f"channels, robustness (eq. 51) on pitch (docs/model.md #21), {cfg.seeds2} gust seeds "
         f"(0..{cfg.seeds2 - 1}) per amplitude, {len(cfg.amplitudes)} amplitudes log-spaced on "
         "[0.01, 100]; paired by seed (ESO and LESO see the same gust). ESO numbers: "
         "docs/model.md #17.", ""]
    if an is None:
        return L + ["Not in the store yet.", ""]
    p = "fig8_robustness.png"
    fig8(an, os.path.join(out_dir, p), f"Fig. 8 rerun: median over {cfg.seeds2} gust seeds "
                                       "(band: IQR), as printed")
    files.append(p)
    L += [f"![Fig. 8 rerun]({p})", ""]
    rows, csvrows = [], []
    for i, a in enumerate(an["amps"]):
        sl = V.summarize(*[x[i] for x in an["arr"]["leso"]])
        se = V.summarize(*[x[i] for x in an["arr"]["eso"]])
        pv = an["per"][i]
        win = {V.HOLDS: "ESO", V.NOT_HOLDS: "LESO"}.get(pv.verdict, "neither (undecided)")
        rows.append([f"{a:.3g}", sl.fmt(".4g"), se.fmt(".4g"), f"{pv.median_diff:+.3g}",
                     f"{pv.p_holm:.2g}", win])
        csvrows.append({"amplitude": a, "leso_median": sl.median, "leso_q25": sl.q25,
                        "leso_q75": sl.q75, "leso_diverged": sl.n_div, "eso_median": se.median,
                        "eso_q25": se.q25, "eso_q75": se.q75, "eso_diverged": se.n_div,
                        "median_diff_eso_minus_leso": pv.median_diff, "p_holm": pv.p_holm,
                        "stronger": win})
    L += table(["amplitude", "LESO robustness [%]", "ESO robustness [%]", "median ESO - LESO",
                "Holm p", "stronger"], rows)
    cr = ", ".join(f"{c:.3g}" for c in an["cross"])
    L += [("The median curves cross at amplitude " + cr + ".") if cr
          else "The median curves do not cross on [0.01, 100].", ""]
    ctx["csv"]["case2.csv"] = csvrows
    return L


def _case3_md(ctx, an, cfg, out_dir, files) -> list[str]:
    import quad_att_env as qa

    L = ["## Case 3: NFTSMC-LESO vs SMC-LESO vs LADRC (Table 3, Figs. 9-10)", "",
         f"Task `paper-cosine`: roll follows eq. (52), pitch and yaw hold 0, gust x10 on every "
         f"channel, each controller in all three channels with its table gains (Tables 2, 5, 6; "
         f"docs/model.md #20), metrics on roll, median [q25, q75] over {cfg.seeds3} gust seeds "
         f"(0..{cfg.seeds3 - 1}), as printed (no torque limits).", ""]
    if an is None:
        return L + ["Not in the store yet.", ""]
    rows, csvrows = [], []
    for m in TABLE3:
        for c in C.CONTROLLERS:
            nv = an["numbers"][(m, c)]
            rows.append([METRIC_LABEL[m], c, TABLE3[m][C.CONTROLLERS.index(c)],
                         nv.ours.fmt(".4g"), f"{nv.tol:.2g}", nv.text(m == "robustness")])
            csvrows.append({"metric": m, "controller": c,
                            "paper": TABLE3[m][C.CONTROLLERS.index(c)],
                            "median": nv.ours.median, "q25": nv.ours.q25, "q75": nv.ours.q75,
                            "diverged": nv.ours.n_div, "tolerance": nv.tol,
                            "verdict": nv.verdict, "ratio": nv.ratio, "diff": nv.diff})
    L += table(["metric", "controller", "paper (Table 3)", "ours", "tolerance", "verdict"], rows)
    pay = an["payload"]["controllers"]
    peaks = {c: V.summarize([r["peak_u"][0] for r in pay[c]]) for c in C.CONTROLLERS}
    L += ["Peak roll torque (median over seeds): " + ", ".join(
        f"{c} {peaks[c].median:.3g} N m" for c in C.CONTROLLERS)
        + f"; the Table-1-derived roll limit is {qa.PAPER_PARAMS.paper_torque_limit[0]:.3f} N m "
          "(docs/model.md #7).", ""]
    results = {c: qa.make_task("paper-cosine", controller=c).simulate(qa.paper_gains(c), seed=0)
               for c in C.CONTROLLERS}
    p = "fig9-10_case3.png"
    fig9_10(results, os.path.join(out_dir, p), "Figs. 9-10 rerun: gust seed 0, as printed")
    files.append(p)
    L += [f"![Figs. 9-10 rerun]({p})", ""]
    ctx["csv"]["case3.csv"] = csvrows
    return L


def _short(v: str) -> str:
    return {"reproduced (within tolerance)": "repr.", "reproduced (inside our spread)": "repr.",
            V.HOLDS: "holds", V.NOT_HOLDS: "NO", V.UNDECIDED: "undec.", V.DIVERGED: "div."}.get(
        v, "holds*" if v.startswith("holds") else v)


def _sens_md(ctx, sens1, sens2, sens3, sets, labels, cfg, out_dir, files, missing) -> list[str]:
    L = ["## Sensitivity", "",
         "Every verdict recomputed under other model settings, one change at a time from the "
         "settings as printed, plus the combinations named below. `holds`, `NO` (does not "
         "hold), `undec.` (undecided within the seed spread), `repr.` (reproduced), `differs`, "
         "`div.` (failed on every seed: lost control or diverged, docs/model.md #26; a failed "
         "run counts as worse than any finite one). Nothing here is tuned to match a table: "
         "each row is a documented option of the model.", ""]
    if missing:
        L += ["Not in the store: " + ", ".join(missing), ""]
    if sens1:
        ids = [k for k in sens1[0]["claims"]]
        L += ["### Case 1", "",
              "Normalisations and cost forms of the same runs, and (full report) two reruns of "
              "the paper's three optimizers: the channel-mean cost as the objective (AFOA's "
              "step law eq. (48) depends on the cost's scale, so this is not the same run "
              "divided by 3) and the Table-1-derived torque limits (leaderboard task "
              "`paper-step-limited`).", ""]
        L += table(["variant"] + [sens1[0]["claims"][k]["claim"] for k in ids],
                   [[row["label"]] + [_cell1(row["claims"][k]) if k in row["claims"] else "n/a"
                                      for k in ids] for row in sens1])
    if sens3:
        L += ["### Case 3", "",
              "Per setting: seeds that failed, i.e. lost control or diverged (NFTSMC / SMC / "
              "LADRC), roll RMSE medians and their ranking (the paper's: NFTSMC < LADRC < SMC), "
              "the ordering claims, the robustness claim, the two RMSE ratios (66.67 %, 81.16 %) "
              "and how many of the 12 Table 3 numbers are reproduced.", ""]
        rows = []
        for s in sets:
            an = sens3.get(s.key)
            if an is None:
                continue
            cl = {c["id"]: c for c in an["claims"]}
            nd = "/".join(str(an["numbers"][("rmse", c)].ours.n_div) for c in C.CONTROLLERS)
            rm = " / ".join(_g(an["numbers"][("rmse", c)].ours.median, ".3g")
                            for c in C.CONTROLLERS)
            nrep = sum(v.verdict == V.REPRODUCED for v in an["numbers"].values())
            med = {SHORT[c]: an["numbers"][("rmse", c)].ours.median for c in C.CONTROLLERS}
            rank = (" < ".join(sorted(med, key=lambda k: med[k]))
                    if all(np.isfinite(list(med.values()))) else "n/a")
            rows.append([f"`{s.key}`: {s.label}", nd, rm, rank, _short(cl["t3-order-rmse"]["v"]),
                         _short(cl["t3-order-me"]["v"]), _short(cl["t3-order-mean_e"]["v"]),
                         _short(cl["t3-robust"]["v"]),
                         f"{_short(cl['t3-ratio-smc-leso']['v'])}, "
                         f"{_short(cl['t3-ratio-ladrc']['v'])}", f"{nrep}/12"])
        L += table(["setting", "diverged", "RMSE N / S / L", "ranking", "RMSE order", "ME order",
                    "|MeanE| order", "robustness N < L", "ratios", "Table 3 reproduced"], rows)
        lim = [u for u in cfg.uniform_limits if f"uniform-{u:g}" in sens3]
        if len(lim) >= 2:
            p = "sens_case3_limit.png"
            fig_limits(sens3, lim, os.path.join(out_dir, p))
            files.append(p)
            L += [f"![Case 3 RMSE vs torque limit]({p})", ""]
    if sens2:
        L += ["### Case 2", ""]
        rows = []
        for s in sets:
            an = sens2.get(s.key)
            if an is None:
                continue
            cl = {c["id"]: c for c in an["claims"]}
            nd = sum(int(an["arr"][o][1].sum()) for o in C.OBSERVERS)
            anyd = np.any([an["arr"][o][1].any(axis=1) for o in C.OBSERVERS], axis=0)
            nd = f"{nd} (from amplitude {an['amps'][int(np.argmax(anyd))]:.3g})" if nd else "0"
            rows.append([f"`{s.key}`", _short(cl["fig8-eso-low"]["v"]),
                         _short(cl["fig8-leso-high"]["v"]), _short(cl["fig8-decrease"]["v"]),
                         ", ".join(f"{c:.3g}" for c in an["cross"]) or "none",
                         _g(an['me'][-1] - an['ml'][-1], "+.2f"), nd])
        L += table(["setting", "ESO > LESO on [0.01, 1]", "LESO > ESO on [10, 100]",
                    "decreasing", "crossings", "ESO - LESO at 100 [pp]", "failed episodes"],
                   rows)
    return L
