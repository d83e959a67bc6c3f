"""Tables and figures from the store's rows: runs.csv, summary.csv, leaderboard.md, PNGs.

Everything here is a function of the rows (and, for the attitude figure, one simulated episode
per optimizer), so ``--report-only`` rebuilds it all without running a cell.
"""
from __future__ import annotations

import csv
import json
import os

import numpy as np

from . import stats as S
from .tasks import Objective, Scenarios, TaskSpec, digest, heldout_scenarios

RUN_FIELDS = ["task", "optimizer", "run", "optimizer_seed", "train_seeds", "train_inertia",
              "budget", "evaluations", "episodes", "episodes_train", "episodes_heldout",
              "final_cost", "heldout_cost", "wall_s", "status", "cell_id", "error"]
SUMMARY_FIELDS = ["task", "optimizer", "runs", "failed", "median_final", "iqr_final",
                  "median_heldout", "iqr_heldout", "iqm_heldout", "iqm_ci_low", "iqm_ci_high",
                  "mean_rank", "success_rate", "paper_heldout", "median_wall_s",
                  "median_episodes"]
FIGURES = {
    "convergence.png": "median best-so-far training cost vs evaluations, IQR band (Fig. 3 style)",
    "heldout_anytime.png": "median held-out cost of the incumbent vs evaluations, IQR band",
    "ecdf_targets.png": "share of (run, target) pairs reached vs evaluations, bootstrap 95% band",
    "cd_diagram.png": "mean ranks (held-out) with Nemenyi critical difference groups",
    "boxplot_heldout.png": "held-out costs per optimizer",
    "poi_heatmap.png": "P(row optimizer's run ends below column optimizer's run), held out",
    "attitude.png": "attitude response of each optimizer's best gains, held-out gust 0 "
                    "(Fig. 5 style)",
}


def spec_of(row) -> TaskSpec:
    d = dict(row["task_spec"])
    d["overrides"] = tuple(tuple(kv) for kv in d["overrides"])
    return TaskSpec(**d)


def heldout_hash(sc: Scenarios) -> str:
    return digest(sc.to_json())


# ------------------------------------------------------------------------------------------------
# tables
# ------------------------------------------------------------------------------------------------
def runs_table(rows) -> list[dict]:
    out = []
    for r in rows:
        eps = None if r["episodes_train"] is None else r["episodes_train"] + r["episodes_heldout"]
        out.append({**{k: r.get(k) for k in RUN_FIELDS},
                    "train_seeds": " ".join(map(str, r["train_seeds"])),
                    "train_inertia": "" if r["train_inertia"] is None
                    else json.dumps(r["train_inertia"]),
                    "episodes": eps,
                    "error": (r["error"] or "").splitlines()[0] if r["error"] else ""})
    return out


def task_groups(rows):
    """{task name: (spec, done rows)} in the order tasks first appear."""
    groups: dict[str, tuple] = {}
    for r in rows:
        if r["task"] not in groups:
            groups[r["task"]] = (spec_of(r), [])
        if r["status"] == "done":
            groups[r["task"]][1].append(r)
    return groups


def summarize(rows, refs: dict) -> list[dict]:
    """One dict per (task, optimizer); ``refs[task]`` = the paper gains' held-out cost."""
    out = []
    for task, (_, done) in task_groups(rows).items():
        names, _, M = S.paired_table(done) if done else ([], [], np.zeros((0, 0)))
        ranks = dict(zip(names, S.mean_ranks(M), strict=True)) if M.size else {}
        paper = refs.get(task)
        for opt in sorted({r["optimizer"] for r in rows if r["task"] == task}):
            d = [r for r in done if r["optimizer"] == opt]
            failed = sum(1 for r in rows if r["task"] == task and r["optimizer"] == opt
                         and r["status"] == "failed")
            fin = np.array([r["final_cost"] for r in d])
            held = np.array([r["heldout_cost"] for r in d])
            row = {"task": task, "optimizer": opt, "runs": len(d), "failed": failed,
                   "paper_heldout": paper}
            if d:
                lo, hi = S.iqm_ci(held, seed=0)
                row.update(median_final=float(np.median(fin)), iqr_final=S.iqr(fin),
                           median_heldout=float(np.median(held)), iqr_heldout=S.iqr(held),
                           iqm_heldout=S.iqm(held), iqm_ci_low=lo, iqm_ci_high=hi,
                           mean_rank=float(ranks[opt]) if opt in ranks else None,
                           success_rate=None if paper is None else float(np.mean(held < paper)),
                           median_wall_s=float(np.median([r["wall_s"] for r in d])),
                           median_episodes=float(np.median(
                               [r["episodes_train"] + r["episodes_heldout"] for r in d])))
            out.append(row)
    return out


def write_csv(path, fields, rows) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in fields})


def targets_for(done, paper) -> list[tuple[str, float]]:
    """Targets stated in the report: paper held-out x (1, 0.1), best final x (10, 2)."""
    best = min(r["final_cost"] for r in done)
    t = []
    if paper is not None:
        t += [("paper x1", paper), ("paper x0.1", 0.1 * paper)]
    t += [("best x10", 10 * best), ("best x2", 2 * best)]
    return t


def eval_grid(budget: int, n: int = 60) -> np.ndarray:
    return np.unique(np.round(np.geomspace(1, budget, n)).astype(int))


# ------------------------------------------------------------------------------------------------
# markdown
# ------------------------------------------------------------------------------------------------
def _g(v, fmt=".4g"):
    return "n/a" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, fmt)


def markdown(rows, summary, refs, header_lines, policies, figures) -> str:
    L = ["# quad-att-env leaderboard", ""]
    L += [f"- {h}" for h in header_lines] + [""]
    L += ["Costs are the task's ITSE (lower is better). *final* = best training cost of the run "
          "(its own gust seeds); *held-out* = that incumbent scored on the task's held-out bank "
          "(>= 32 gust seeds disjoint from every training seed; robust: x inertia errors). Runs "
          "are paired (run r of every optimizer saw the same training scenarios). IQM = "
          "interquartile mean, 95% percentile-bootstrap CI. success = share of runs whose "
          "held-out cost beats the paper gains'. Budget = evaluations of the task objective "
          "(episodes = evaluations x training scenarios, plus the held-out scoring).", ""]
    groups = task_groups(rows)
    for task, (spec, done) in groups.items():
        L += [f"## {task}", "", f"{spec.description} (horizon {spec.horizon:g} s; task hash "
                                f"{spec.hash})", ""]
        sm = sorted((s for s in summary if s["task"] == task),
                    key=lambda s: (s.get("median_heldout") is None,
                                   s.get("median_heldout") or 0.0))
        L += ["| optimizer | runs | failed | median final | IQR final | median held-out | "
              "IQR held-out | IQM held-out [95% CI] | mean rank | success | wall s | "
              "episodes |", "|" + "---|" * 12]
        for s in sm:
            L.append(f"| {s['optimizer']} | {s['runs']} | {s['failed']} | "
                     f"{_g(s.get('median_final'))} | {_g(s.get('iqr_final'))} | "
                     f"{_g(s.get('median_heldout'))} | {_g(s.get('iqr_heldout'))} | "
                     f"{_g(s.get('iqm_heldout'))} [{_g(s.get('iqm_ci_low'))}, "
                     f"{_g(s.get('iqm_ci_high'))}] | {_g(s.get('mean_rank'), '.2f')} | "
                     f"{_g(s.get('success_rate'), '.0%')} | {_g(s.get('median_wall_s'), '.1f')}"
                     f" | {_g(s.get('median_episodes'), '.0f')} |")
        L.append(f"| *paper gains (Table 2), reference* | - | - | - | - | "
                 f"{_g(refs.get(task))} | - | - | - | - | - | - |")
        L.append("")
        if not done:
            continue
        L += _stats_section(spec, done, refs.get(task))
    if policies:
        L += ["## policies (evaluate-agent)", "",
              "Deterministic policies scored on the same held-out scenarios as the leaderboard "
              "task (same bank derivation). Budget in env steps and training episodes.", "",
              "| task | agent | mode | requested steps | env steps | train episodes | held-out "
              "cost | paper gains | status |", "|---|---|---|---|---|---|---|---|---|"]
        for p in policies:
            L.append(f"| {p['task']} | {p['agent']} | {p['mode']} | {p['timesteps']} | "
                     f"{p['train_steps']} | {p['train_episodes']} | {_g(p['heldout_cost'])} | "
                     f"{_g(refs.get(p['task']))} | {p['status']} |")
        L.append("")
    if figures:
        L += ["## figures", ""] + [f"- `{f}`: {FIGURES[f]}" for f in figures] + [""]
    return "\n".join(L)


def _stats_section(spec, done, paper) -> list[str]:
    L = []
    names, runs, M = S.paired_table(done)
    k, n = len(names), len(runs)
    L += [f"### comparison ({n} paired runs x {k} optimizers, held-out cost)", ""]
    if n >= 2 and k >= 2:
        ranks = S.mean_ranks(M)
        fr = S.friedman(M)
        if fr is not None:
            L.append(f"Friedman chi^2 = {fr[0]:.4g}, p = {fr[1]:.3g} "
                     f"(scipy.stats.friedmanchisquare).")
        cd = S.nemenyi_cd(k, n)
        groups = S.cd_groups(names, ranks, cd)
        L.append(f"Nemenyi critical difference (alpha 0.05) = {cd:.3f} mean ranks; groups with "
                 f"no significant difference: "
                 + ("; ".join("{" + ", ".join(g) + "}" for g in groups) or "none") + ".")
        L += ["", "Paired Wilcoxon signed-rank, Holm-adjusted; r = matched-pairs rank-biserial "
                  "(negative: a lower than b).", "",
              "| a | b | median(a - b) | p | p Holm | r |", "|---|---|---|---|---|---|"]
        for w in S.wilcoxon_pairs(names, M):
            L.append(f"| {w['a']} | {w['b']} | {w['median_diff']:.3g} | {w['p']:.3g} | "
                     f"{w['p_holm']:.3g} | {w['rank_biserial']:+.2f} |")
        L += ["", "Probability of improvement P(row < column):", "",
              "| | " + " | ".join(names) + " |", "|---|" + "---|" * k]
        for i, a in enumerate(names):
            L.append(f"| {a} | " + " | ".join(
                "-" if i == j else f"{S.prob_improvement(M[:, i], M[:, j]):.2f}"
                for j in range(k)) + " |")
        L.append("")
    targets = targets_for(done, paper)
    L += ["### evaluations to reach targets (training best-so-far)", "",
          "Targets: " + ", ".join(f"{t} = {v:.4g}" for t, v in targets) + ". Cell: share of "
          "runs reaching the target / median evaluations of those that did.", "",
          "| optimizer | " + " | ".join(t for t, _ in targets) + " |",
          "|---|" + "---|" * len(targets)]
    for opt in sorted({r["optimizer"] for r in done}):
        d = [r for r in done if r["optimizer"] == opt]
        cells = []
        for _, v in targets:
            hits = [e for e in (S.evals_to_target(r["history"], v) for r in d) if e is not None]
            cells.append(f"{len(hits) / len(d):.0%} / "
                         f"{_g(float(np.median(hits)) if hits else None, '.0f')}")
        L.append(f"| {opt} | " + " | ".join(cells) + " |")
    L += ["", "### train vs held-out", "", "| optimizer | median final | median held-out | "
                                           "median held-out / final |", "|---|---|---|---|"]
    for opt in sorted({r["optimizer"] for r in done}):
        d = [r for r in done if r["optimizer"] == opt]
        fin = np.array([r["final_cost"] for r in d])
        held = np.array([r["heldout_cost"] for r in d])
        L.append(f"| {opt} | {np.median(fin):.4g} | {np.median(held):.4g} | "
                 f"{np.median(held / fin):.3g} |")
    L.append("")
    return L


# ------------------------------------------------------------------------------------------------
# figures
# ------------------------------------------------------------------------------------------------
def figures(rows, refs, out_dir, plan_seed_of) -> list[str]:
    """Write the PNGs of :data:`FIGURES`; returns the file names written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = {t: g for t, g in task_groups(rows).items() if g[1]}
    if not groups:
        return []
    nt = len(groups)
    written = []

    def panels(name, w=5.0, h=3.6, rows_=1, bottom=0.14, right=0.98, wspace=0.3):
        fig, axes = plt.subplots(rows_, nt, figsize=(w * nt, h * rows_), squeeze=False, dpi=90)
        # fixed margins: tight_layout costs as much as drawing the figure
        fig.subplots_adjust(left=0.6 / (w * nt) + 0.04, right=right, bottom=bottom, top=0.9,
                            wspace=wspace)
        return fig, axes

    def save(fig, name):
        fig.savefig(os.path.join(out_dir, name), dpi=90)
        plt.close(fig)
        written.append(name)

    cmap = plt.get_cmap("tab20")  # dark shades first, then the light ones: neighbours differ
    all_opts = sorted({r["optimizer"] for _, d in groups.values() for r in d})
    shade = [*range(0, 20, 2), *range(1, 20, 2)]
    color = {o: cmap(shade[i % 20]) for i, o in enumerate(all_opts)}

    # convergence and held-out anytime
    for fname, key in (("convergence.png", "history"), ("heldout_anytime.png", "heldout_curve")):
        fig, axes = panels(fname)
        for ax, (task, (_, done)) in zip(axes[0], groups.items(), strict=True):
            budget = max(r["budget"] for r in done)
            grid = eval_grid(budget)
            for opt in sorted({r["optimizer"] for r in done}):
                d = [r for r in done if r["optimizer"] == opt]
                if key == "history":
                    Y = np.array([S.best_so_far(r["history"], grid) for r in d])
                    x = grid
                else:
                    x = np.array([p[0] for p in d[0]["heldout_curve"]])
                    Y = np.array([[p[1] for p in r["heldout_curve"]] for r in d])
                q1, med, q3 = np.nanpercentile(Y, [25, 50, 75], axis=0)
                ax.plot(x, med, color=color[opt], label=opt, lw=1.2)
                ax.fill_between(x, q1, q3, color=color[opt], alpha=0.15, lw=0)
            if refs.get(task) is not None:
                ax.axhline(refs[task], color="k", ls="--", lw=0.8, label="paper gains (held out)")
            ax.set_yscale("log")
            if key != "history":
                ax.set_xscale("log")
            ax.set_title(task)
            ax.set_xlabel("evaluations")
            ax.set_ylabel("best-so-far cost" if key == "history" else "held-out cost")
        axes[0][-1].legend(fontsize=6, ncol=2)
        save(fig, fname)

    # ECDF of targets reached
    fig, axes = panels("ecdf")
    for ax, (task, (_, done)) in zip(axes[0], groups.items(), strict=True):
        grid = eval_grid(max(r["budget"] for r in done))
        tv = np.array([v for _, v in targets_for(done, refs.get(task))])
        for opt in sorted({r["optimizer"] for r in done}):
            d = [r for r in done if r["optimizer"] == opt]
            best = np.array([S.best_so_far(r["history"], grid) for r in d])  # (runs, grid)
            reached = best[:, None, :] <= tv[None, :, None]
            m, lo, hi = S.ecdf_band(reached, seed=0)
            ax.step(grid, m, where="post", color=color[opt], label=opt, lw=1.2)
            ax.fill_between(grid, lo, hi, step="post", color=color[opt], alpha=0.15, lw=0)
        ax.set_xscale("log")
        ax.set_ylim(0, 1.02)
        ax.set_title(f"{task}: {len(tv)} targets")
        ax.set_xlabel("evaluations")
        ax.set_ylabel("share of (run, target) reached")
    axes[0][-1].legend(fontsize=6, ncol=2)
    save(fig, "ecdf_targets.png")

    # critical-difference diagram
    fig, axes = panels("cd", h=3.0)
    for ax, (task, (_, done)) in zip(axes[0], groups.items(), strict=True):
        names, runs, M = S.paired_table(done)
        ax.set_title(task)
        ax.set_yticks([])
        if len(runs) < 2 or len(names) < 2:
            ax.text(0.5, 0.5, "fewer than 2 paired runs", ha="center", transform=ax.transAxes)
            continue
        ranks = S.mean_ranks(M)
        cd = S.nemenyi_cd(len(names), len(runs))
        order = np.argsort(ranks)
        for i, j in enumerate(order):
            y = 1.0 + 0.35 * i
            ax.plot([ranks[j], ranks[j]], [0, y], color=color[names[j]], lw=0.8)
            ax.text(ranks[j], y, f" {names[j]} ({ranks[j]:.2f})", fontsize=7, va="center")
        for g, grp in enumerate(S.cd_groups(names, ranks, cd)):
            rr = [ranks[names.index(o)] for o in grp]
            ax.plot([min(rr), max(rr)], [-0.25 - 0.15 * g] * 2, color="k", lw=2.5)
        ax.plot([1, 1 + cd], [-0.25 - 0.15 * (len(names) + 1)] * 2, color="r", lw=1.5)
        ax.text(1 + cd, -0.25 - 0.15 * (len(names) + 1), f" CD = {cd:.2f}", fontsize=7,
                va="center", color="r")
        ax.set_xlim(0.8, len(names) + 0.6)
        ax.set_xlabel("mean rank (1 = best)")
    save(fig, "cd_diagram.png")

    # box plots
    fig, axes = panels("box", h=4.4, bottom=0.3)
    for ax, (task, (_, done)) in zip(axes[0], groups.items(), strict=True):
        opts = sorted({r["optimizer"] for r in done},
                      key=lambda o: np.median([r["heldout_cost"] for r in done
                                               if r["optimizer"] == o]))
        data = [[r["heldout_cost"] for r in done if r["optimizer"] == o] for o in opts]
        ax.boxplot(data, tick_labels=opts)
        if refs.get(task) is not None:
            ax.axhline(refs[task], color="k", ls="--", lw=0.8, label="paper gains")
            ax.legend(fontsize=7)
        ax.set_yscale("log")
        ax.tick_params(axis="x", rotation=60, labelsize=7)
        ax.set_title(task)
        ax.set_ylabel("held-out cost")
    save(fig, "boxplot_heldout.png")

    # probability of improvement
    fig, axes = panels("poi", w=4.8, h=4.6, bottom=0.25, right=0.93, wspace=0.5)
    for ax, (task, (_, done)) in zip(axes[0], groups.items(), strict=True):
        names, runs, M = S.paired_table(done)
        k = len(names)
        P = np.full((k, k), np.nan)
        for i in range(k):
            for j in range(k):
                if i != j and len(runs):
                    P[i, j] = S.prob_improvement(M[:, i], M[:, j])
        im = ax.imshow(P, vmin=0, vmax=1, cmap="RdBu")
        ax.set_xticks(range(k), names, rotation=70, fontsize=6)
        ax.set_yticks(range(k), names, fontsize=6)
        ax.set_title(f"{task}: P(row < col)")
        fig.colorbar(im, ax=ax, fraction=0.046)
    save(fig, "poi_heatmap.png")

    # attitude response of each optimizer's best gains (one episode each)
    fig, axes = plt.subplots(nt, 3, figsize=(13, 3.0 * nt), squeeze=False, dpi=90)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.5 / (3.0 * nt) + 0.04, top=0.93,
                        hspace=0.5, wspace=0.25)
    for row_axes, (task, (spec, done)) in zip(axes, groups.items(), strict=True):
        held = heldout_scenarios(spec, plan_seed_of[task])
        core = Objective(spec, Scenarios(held.gusts[:1],
                                         None if held.inertia is None else held.inertia[:1]))
        sim_task = core.nominal_task()
        gust = held.gusts[0]
        res = sim_task.simulate(sim_task.paper_gains(), seed=gust)
        t = res.traces["t"]
        for c, ax in enumerate(row_axes):
            ax.plot(t, res.traces["reference"][:, c], "k:", lw=1.0, label="reference")
            ax.plot(t, res.traces["angle"][:, c], "k--", lw=0.8, label="paper gains")
        for opt in sorted({r["optimizer"] for r in done}):
            best = min((r for r in done if r["optimizer"] == opt),
                       key=lambda r: r["heldout_cost"])
            res = sim_task.simulate(np.array(best["best_gains"]), seed=gust)
            for c, ax in enumerate(row_axes):
                ax.plot(res.traces["t"], res.traces["angle"][:, c], color=color[opt], lw=0.9,
                        label=opt)
        for c, ax in enumerate(row_axes):
            ax.set_title(f"{task}: {('roll', 'pitch', 'yaw')[c]}")
            ax.set_xlabel("t [s]")
            ax.set_ylabel("angle [rad]")
        row_axes[-1].legend(fontsize=6, ncol=2)
    save(fig, "attitude.png")
    return written


# ------------------------------------------------------------------------------------------------
def write_report(rows, refs, out_dir, header_lines, policies=(), plan_seed_of=None,
                 with_figures=True) -> dict:
    """Write runs.csv, summary.csv, leaderboard.md and the figures into ``out_dir``."""
    os.makedirs(out_dir, exist_ok=True)
    write_csv(os.path.join(out_dir, "runs.csv"), RUN_FIELDS, runs_table(rows))
    summary = summarize(rows, refs)
    write_csv(os.path.join(out_dir, "summary.csv"), SUMMARY_FIELDS, summary)
    seeds = plan_seed_of or {r["task"]: r["plan_seed"] for r in rows}
    figs = figures(rows, refs, out_dir, seeds) if with_figures else []
    md = markdown(rows, summary, refs, header_lines, list(policies), figs)
    with open(os.path.join(out_dir, "leaderboard.md"), "w") as fh:
        fh.write(md)
    return {"summary": summary, "figures": figs}
