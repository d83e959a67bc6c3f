"""Tables and figures from the store's rows: runs.csv, summary.csv, leaderboard.md, PNGs.

Everything here is a function of the rows (and, for the attitude figure, one simulated episode
per optimizer), so ``--report-only`` rebuilds it all without running a cell. The statistics of
each task are computed once (:func:`.analysis.task_stats`); the markdown and summary.csv below
and the figures (:mod:`.figures`) only format them.
"""
from __future__ import annotations

import csv
import json
import os

import numpy as np

from .analysis import OptimizerStats, TaskStats, eval_grid, targets_for, task_stats
from .figures import FIGURES as _FIGURES
from .figures import write_figures
from .tasks import TaskSpec

__all__ = ["FIGURES", "RUN_FIELDS", "SUMMARY_FIELDS", "eval_grid", "markdown",
           "runs_table", "spec_of", "summarize", "targets_for", "task_groups", "stats_of",
           "write_csv", "write_report"]

RUN_FIELDS = ["task", "optimizer", "run", "optimizer_seed", "train_seeds", "train_inertia",
              "budget", "evaluations", "episodes", "episodes_train", "episodes_heldout",
              "final_cost", "heldout_cost", "wall_s", "status", "cell_id", "error"]
SUMMARY_FIELDS = ["task", "optimizer", "runs", "failed", "median_final", "iqr_final",
                  "median_heldout", "iqr_heldout", "iqm_heldout", "iqm_ci_low", "iqm_ci_high",
                  "mean_rank", "success_rate", "paper_heldout", "median_wall_s",
                  "median_episodes"]
#: figure file name -> caption (the figures themselves: :data:`.figures.FIGURES`)
FIGURES = {name: f.caption for name, f in _FIGURES.items()}


def spec_of(row) -> TaskSpec:
    d = dict(row["task_spec"])
    d["overrides"] = tuple(tuple(kv) for kv in d["overrides"])
    return TaskSpec(**d)


# ------------------------------------------------------------------------------------------------
# rows -> statistics
# ------------------------------------------------------------------------------------------------
def task_groups(rows):
    """{task name: (spec, done rows)} in the order tasks first appear."""
    groups: dict[str, tuple] = {}
    for r in rows:
        if r["task"] not in groups:
            groups[r["task"]] = (spec_of(r), [])
        if r["status"] == "done":
            groups[r["task"]][1].append(r)
    return groups


def stats_of(rows, refs: dict) -> list[TaskStats]:
    """:func:`.analysis.task_stats` of every task of ``rows`` (in the order tasks first appear);
    ``refs[task]`` = the paper gains' held-out cost."""
    out = []
    for task, (spec, done) in task_groups(rows).items():
        failed = {}
        for r in rows:
            if r["task"] == task:
                failed[r["optimizer"]] = failed.get(r["optimizer"], 0) + (r["status"] == "failed")
        out.append(task_stats(spec, done, refs.get(task), failed))
    return out


def summary_row(st: TaskStats, o: OptimizerStats) -> dict:
    """One row of summary.csv (None: no done run)."""
    lo, hi = o.iqm_ci if o.iqm_ci is not None else (None, None)
    return {"task": st.task, "optimizer": o.optimizer, "runs": o.runs, "failed": o.failed,
            "median_final": o.median_final, "iqr_final": o.iqr_final,
            "median_heldout": o.median_heldout, "iqr_heldout": o.iqr_heldout,
            "iqm_heldout": o.iqm_heldout, "iqm_ci_low": lo, "iqm_ci_high": hi,
            "mean_rank": o.mean_rank, "success_rate": o.success_rate, "paper_heldout": st.paper,
            "median_wall_s": o.median_wall_s, "median_episodes": o.median_episodes}


def summarize(rows, refs: dict) -> list[dict]:
    """One summary.csv row per (task, optimizer); ``refs[task]`` = the paper gains' held-out
    cost."""
    return [summary_row(st, o) for st in stats_of(rows, refs) for o in st.optimizers]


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


def write_csv(path, fields, rows) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in fields})


# ------------------------------------------------------------------------------------------------
# markdown
# ------------------------------------------------------------------------------------------------
def _g(v, fmt=".4g"):
    return "n/a" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, fmt)


INTRO = ("Costs are the task's ITSE (lower is better). *final* = best training cost of the run "
         "(its own gust seeds); *held-out* = that incumbent scored on the task's held-out bank "
         "(>= 32 gust seeds disjoint from every training seed; robust: x inertia errors). Runs "
         "are paired (run r of every optimizer saw the same training scenarios). IQM = "
         "interquartile mean, 95% percentile-bootstrap CI. success = share of runs whose "
         "held-out cost beats the paper gains'. Budget = evaluations of the task objective "
         "(episodes = evaluations x training scenarios, plus the held-out scoring).")


def markdown(stats: list[TaskStats], header_lines, policies, figures, refs=None) -> str:
    """leaderboard.md from the task statistics (``refs``: paper costs of the policies' tasks;
    default: those of ``stats``)."""
    refs = {st.task: st.paper for st in stats} if refs is None else refs
    L = ["# quad-att-env leaderboard", ""]
    L += [f"- {h}" for h in header_lines] + ["", INTRO, ""]
    for st in stats:
        L += _summary_md(st)
        if st.done:
            L += _comparison_md(st) + _targets_md(st) + _gaps_md(st)
    if policies:
        L += _policies_md(policies, refs)
    if figures:
        L += ["## figures", ""] + [f"- `{f}`: {FIGURES[f]}" for f in figures] + [""]
    return "\n".join(L)


def _summary_md(st: TaskStats) -> list[str]:
    spec = st.spec
    L = [f"## {st.task}", "", f"{spec.description} (horizon {spec.horizon:g} s; task hash "
                              f"{spec.hash})", ""]
    L += ["| optimizer | runs | failed | median final | IQR final | median held-out | "
          "IQR held-out | IQM held-out [95% CI] | mean rank | success | wall s | "
          "episodes |", "|" + "---|" * 12]
    for o in sorted(st.optimizers, key=lambda o: (o.median_heldout is None,
                                                   o.median_heldout or 0.0)):
        name = o.optimizer + (" *(reference)*" if o.optimizer == "random" else "")
        lo, hi = o.iqm_ci if o.iqm_ci is not None else (None, None)
        L.append(f"| {name} | {o.runs} | {o.failed} | {_g(o.median_final)} | "
                 f"{_g(o.iqr_final)} | {_g(o.median_heldout)} | {_g(o.iqr_heldout)} | "
                 f"{_g(o.iqm_heldout)} [{_g(lo)}, {_g(hi)}] | {_g(o.mean_rank, '.2f')} | "
                 f"{_g(o.success_rate, '.0%')} | {_g(o.median_wall_s, '.1f')} | "
                 f"{_g(o.median_episodes, '.0f')} |")
    L.append(f"| *paper's published gains, reference* | - | - | - | - | "
             f"{_g(st.paper)} | - | - | - | - | - | - |")
    return L + [""]


def _comparison_md(st: TaskStats) -> list[str]:
    names, k, n = st.names, len(st.names), len(st.runs)
    L = [f"### comparison ({n} paired runs x {k} optimizers, held-out cost)", ""]
    if not st.compared:
        return L + ["Fewer than 2 paired runs or 2 optimizers: no tests.", ""]
    if st.friedman is not None:
        L.append(f"Friedman chi^2 = {st.friedman[0]:.4g}, p = {st.friedman[1]:.3g} "
                 f"(scipy.stats.friedmanchisquare).")
    L.append(f"Nemenyi critical difference (alpha 0.05) = {st.cd:.3f} mean ranks; groups with "
             f"no significant difference: "
             + ("; ".join("{" + ", ".join(g) + "}" for g in st.groups) or "none") + ".")
    L += ["", "Paired Wilcoxon signed-rank, Holm-adjusted; r = matched-pairs rank-biserial "
              "(negative: a lower than b).", "",
          "| a | b | median(a - b) | p | p Holm | r |", "|---|---|---|---|---|---|"]
    L += [f"| {w.a} | {w.b} | {w.median_diff:.3g} | {w.p:.3g} | {w.p_holm:.3g} | "
          f"{w.rank_biserial:+.2f} |" for w in st.pairs]
    L += ["", "Probability of improvement P(row < column):", "",
          "| | " + " | ".join(names) + " |", "|---|" + "---|" * k]
    for i, a in enumerate(names):
        L.append(f"| {a} | " + " | ".join("-" if i == j else f"{st.poi[i, j]:.2f}"
                                          for j in range(k)) + " |")
    return L + [""]


def _targets_md(st: TaskStats) -> list[str]:
    L = ["### evaluations to reach targets (training best-so-far)", "",
         "Targets: " + ", ".join(f"{t} = {v:.4g}" for t, v in st.targets) + ". Cell: share of "
         "runs reaching the target / median evaluations of those that did.", "",
         "| optimizer | " + " | ".join(t for t, _ in st.targets) + " |",
         "|---|" + "---|" * len(st.targets)]
    for o in st.done:
        L.append(f"| {o.optimizer} | " + " | ".join(
            f"{share:.0%} / {_g(med, '.0f')}" for share, med in o.to_target) + " |")
    return L


def _gaps_md(st: TaskStats) -> list[str]:
    L = ["", "### train vs held-out", "", "| optimizer | median final | median held-out | "
                                          "median held-out / final |", "|---|---|---|---|"]
    L += [f"| {o.optimizer} | {o.median_final:.4g} | {o.median_heldout:.4g} | {o.gap:.3g} |"
          for o in st.done]
    return L + [""]


def _policies_md(policies, refs) -> list[str]:
    L = ["## policies (evaluate-agent)", "",
         "Deterministic policies scored on the same held-out scenarios as the leaderboard "
         "task (same bank derivation). Budget in env steps and training episodes.", "",
         "| task | agent | mode | requested steps | env steps | train episodes | held-out "
         "cost | paper gains | status |", "|---|---|---|---|---|---|---|---|---|"]
    L += [f"| {p['task']} | {p['agent']} | {p['mode']} | {p['timesteps']} | "
          f"{p['train_steps']} | {p['train_episodes']} | {_g(p['heldout_cost'])} | "
          f"{_g(refs.get(p['task']))} | {p['status']} |" for p in policies]
    return L + [""]


# ------------------------------------------------------------------------------------------------
def write_report(rows, refs, out_dir, header_lines, policies=(), plan_seed_of=None,
                 with_figures=True) -> dict:
    """Write runs.csv, summary.csv, leaderboard.md and the figures into ``out_dir``."""
    os.makedirs(out_dir, exist_ok=True)
    write_csv(os.path.join(out_dir, "runs.csv"), RUN_FIELDS, runs_table(rows))
    stats = stats_of(rows, refs)
    summary = [summary_row(st, o) for st in stats for o in st.optimizers]
    write_csv(os.path.join(out_dir, "summary.csv"), SUMMARY_FIELDS, summary)
    seeds = plan_seed_of or {r["task"]: r["plan_seed"] for r in rows}
    figs = write_figures(stats, out_dir, seeds) if with_figures else []
    md = markdown(stats, header_lines, list(policies), figs, refs)
    with open(os.path.join(out_dir, "leaderboard.md"), "w") as fh:
        fh.write(md)
    return {"summary": summary, "figures": figs}
