"""The leaderboard's PNGs: one short plot function per figure, reading a task's
:class:`~.analysis.TaskStats` (rliable's ``plot_utils``); nothing here computes a statistic.

:data:`FIGURES` registers each figure: file name, caption, the layout of its panels and the
plot function, called once per task with ``(ax, stats, look)`` (``ax``: one Axes, or for the
attitude figure the task's row of three). :func:`write_figures` lays the panels out (one per
task, side by side; the attitude figure one row per task) and saves. The report's only
simulation is the attitude figure's episodes (:func:`attitude_episodes`: the paper's gains and
one episode per optimizer on the task's first held-out scenario), run once into an
:class:`Attitude` before any panel is drawn; no plot function simulates.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from quad_att_env.sim import EpisodeResult

from .analysis import TaskStats
from .specs import Objective, Scenarios, heldout_scenarios

DPI = 150   # at least 150 dpi: a reader zooms into the panels


@dataclass(frozen=True)
class Attitude:
    """The attitude figure's episodes of one task, on its first held-out gust (and inertia)
    scenario: the paper's gains and each done optimizer's best run (lowest held-out cost)."""

    gust: int                  # the gust seed of the episodes
    paper: EpisodeResult       # the task's paper gains
    best: dict                 # optimizer -> EpisodeResult of its best gains


def attitude_episodes(st: TaskStats, plan_seed: int) -> Attitude:
    """The :class:`Attitude` of one task, on the held-out bank of ``plan_seed``."""
    held = heldout_scenarios(st.spec, plan_seed)
    core = Objective(st.spec, Scenarios(held.gusts[:1],
                                        None if held.inertia is None else held.inertia[:1]))
    sim_task = core.nominal_task()
    gust = held.gusts[0]
    return Attitude(gust, sim_task.simulate(sim_task.paper_gains(), seed=gust),
                    {o.optimizer: sim_task.simulate(np.array(o.best_gains), seed=gust)
                     for o in st.done})


@dataclass(frozen=True)
class Look:
    """What every panel shares: a colour per optimizer (same in every figure) and, for the
    attitude figure, each task's :class:`Attitude` (simulated before any panel is drawn)."""

    color: dict
    attitude: dict             # task name -> Attitude


@dataclass(frozen=True)
class Panels:
    """One row of panels, one per task (inches per panel, margins as subplots_adjust's)."""

    w: float = 5.0
    h: float = 3.6
    bottom: float = 0.14
    right: float = 0.98
    wspace: float = 0.3

    def make(self, plt, nt: int):
        fig, axes = plt.subplots(1, nt, figsize=(self.w * nt, self.h), squeeze=False, dpi=DPI)
        # fixed margins: tight_layout costs as much as drawing the figure
        fig.subplots_adjust(left=0.6 / (self.w * nt) + 0.04, right=self.right,
                            bottom=self.bottom, top=0.9, wspace=self.wspace)
        return fig, list(axes[0])


@dataclass(frozen=True)
class Rows:
    """One row of ``cols`` panels per task (the attitude figure: roll, pitch, yaw)."""

    cols: int = 3
    w: float = 13.0
    h: float = 3.0

    def make(self, plt, nt: int):
        fig, axes = plt.subplots(nt, self.cols, figsize=(self.w, self.h * nt), squeeze=False,
                                 dpi=DPI)
        fig.subplots_adjust(left=0.06, right=0.98, bottom=0.5 / (self.h * nt) + 0.04, top=0.93,
                            hspace=0.5, wspace=0.25)
        return fig, list(axes)


@dataclass(frozen=True)
class Figure:
    caption: str
    plot: Callable     # (ax or row of axes, TaskStats, Look) -> None
    layout: Panels | Rows = Panels()
    legend: bool = False   # a legend on the last panel


# ------------------------------------------------------------------------------------------------
# plot functions, one per figure
# ------------------------------------------------------------------------------------------------
def _band(ax, x, Y, color, label) -> None:
    q1, med, q3 = np.nanpercentile(Y, [25, 50, 75], axis=0)
    ax.plot(x, med, color=color, label=label, lw=1.2)
    ax.fill_between(x, q1, q3, color=color, alpha=0.15, lw=0)


def _paper_line(ax, st: TaskStats, label) -> None:
    if st.paper is not None:
        ax.axhline(st.paper, color="k", ls="--", lw=0.8, label=label)


def plot_convergence(ax, st: TaskStats, look: Look) -> None:
    for o in st.done:
        _band(ax, st.grid, o.curves.best, look.color[o.optimizer], o.optimizer)
    _paper_line(ax, st, "paper gains (held out)")
    ax.set_yscale("log")
    ax.set_title(st.task)
    ax.set_xlabel("evaluations")
    ax.set_ylabel("best-so-far cost")


def plot_heldout_anytime(ax, st: TaskStats, look: Look) -> None:
    for o in st.done:
        _band(ax, o.curves.heldout_x, o.curves.heldout, look.color[o.optimizer], o.optimizer)
    _paper_line(ax, st, "paper gains (held out)")
    ax.set_yscale("log")
    ax.set_xscale("log")
    ax.set_title(st.task)
    ax.set_xlabel("evaluations")
    ax.set_ylabel("held-out cost")


def plot_ecdf(ax, st: TaskStats, look: Look) -> None:
    for o in st.done:
        m, lo, hi = o.curves.ecdf
        c = look.color[o.optimizer]
        ax.step(st.grid, m, where="post", color=c, label=o.optimizer, lw=1.2)
        ax.fill_between(st.grid, lo, hi, step="post", color=c, alpha=0.15, lw=0)
    ax.set_xscale("log")
    ax.set_ylim(0, 1.02)
    ax.set_title(f"{st.task}: {len(st.targets)} targets")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("share of (run, target) reached")


def plot_cd(ax, st: TaskStats, look: Look) -> None:
    ax.set_title(st.task)
    ax.set_yticks([])
    if not st.compared:
        ax.text(0.5, 0.5, "fewer than 2 paired runs", ha="center", transform=ax.transAxes)
        return
    names, ranks, cd, k = st.names, st.ranks, st.cd, len(st.names)
    for i, j in enumerate(np.argsort(ranks)):
        y = 1.0 + 0.35 * i
        ax.plot([ranks[j], ranks[j]], [0, y], color=look.color[names[j]], lw=0.8)
        ax.text(ranks[j], y, f" {names[j]} ({ranks[j]:.2f})", fontsize=7, va="center")
    for g, grp in enumerate(st.groups):
        rr = [ranks[names.index(o)] for o in grp]
        ax.plot([min(rr), max(rr)], [-0.25 - 0.15 * g] * 2, color="k", lw=2.5)
    y_cd = -0.25 - 0.15 * (k + 1)
    ax.plot([1, 1 + cd], [y_cd] * 2, color="r", lw=1.5)
    ax.text(1 + cd, y_cd, f" CD = {cd:.2f}", fontsize=7, va="center", color="r")
    ax.set_xlim(0.8, k + 0.6)
    ax.set_xlabel("mean rank (1 = best)")


def plot_box(ax, st: TaskStats, look: Look) -> None:
    """Held-out costs of the done runs; an optimizer with failed runs says how many."""
    opts = sorted(st.done, key=lambda o: (o.median_heldout, o.optimizer))
    ax.boxplot([list(o.heldout) for o in opts],
               tick_labels=[o.optimizer + (f" ({o.failed} failed)" if o.failed else "")
                            for o in opts])
    if st.paper is not None:
        _paper_line(ax, st, "paper gains")
        ax.legend(fontsize=7)
    ax.set_yscale("log")
    ax.tick_params(axis="x", rotation=60, labelsize=7)
    ax.set_title(st.task)
    ax.set_ylabel("held-out cost")


def plot_poi(ax, st: TaskStats, look: Look) -> None:
    k = len(st.names)
    im = ax.imshow(st.poi, vmin=0, vmax=1, cmap="RdBu")
    ax.set_xticks(range(k), st.names, rotation=70, fontsize=6)
    ax.set_yticks(range(k), st.names, fontsize=6)
    ax.set_title(f"{st.task}: P(row < col)")
    ax.figure.colorbar(im, ax=ax, fraction=0.046)


def plot_attitude(row_axes, st: TaskStats, look: Look) -> None:
    """Roll, pitch, yaw of the paper's gains and of each optimizer's best run (lowest
    held-out cost): the task's :class:`Attitude` episodes."""
    at = look.attitude[st.task]
    res = at.paper
    for c, ax in enumerate(row_axes):
        ax.plot(res.traces["t"], res.traces["reference"][:, c], "k:", lw=1.0, label="reference")
        ax.plot(res.traces["t"], res.traces["angle"][:, c], "k--", lw=0.8, label="paper gains")
    for o in st.done:
        res = at.best[o.optimizer]
        for c, ax in enumerate(row_axes):
            ax.plot(res.traces["t"], res.traces["angle"][:, c], color=look.color[o.optimizer],
                    lw=0.9, label=o.optimizer)
    for c, ax in enumerate(row_axes):
        ax.set_title(f"{st.task}: {('roll', 'pitch', 'yaw')[c]}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("angle [rad]")
    row_axes[-1].legend(fontsize=6, ncol=2)


FIGURES: dict[str, Figure] = {
    "convergence.png": Figure(
        "median best-so-far training cost vs evaluations, IQR band (Fig. 3 style)",
        plot_convergence, legend=True),
    "heldout_anytime.png": Figure(
        "median held-out cost of the incumbent vs evaluations, IQR band",
        plot_heldout_anytime, legend=True),
    "ecdf_targets.png": Figure(
        "share of (run, target) pairs reached vs evaluations, bootstrap 95% band",
        plot_ecdf, legend=True),
    "cd_diagram.png": Figure(
        "mean ranks (held-out) with Nemenyi critical difference groups", plot_cd, Panels(h=3.0)),
    "boxplot_heldout.png": Figure(
        "held-out costs per optimizer", plot_box, Panels(h=4.4, bottom=0.3)),
    "poi_heatmap.png": Figure(
        "P(row optimizer's run ends below column optimizer's run), held out", plot_poi,
        Panels(w=4.8, h=4.6, bottom=0.25, right=0.93, wspace=0.5)),
    "attitude.png": Figure(
        "attitude response of each optimizer's best gains, held-out gust 0 (Fig. 5 style)",
        plot_attitude, Rows()),
}


def colors(stats: list[TaskStats]) -> dict:
    """A colour per optimizer of any task: tab20's dark shades first, then the light ones, so
    neighbours in name order differ."""
    import matplotlib.pyplot as plt

    cmap = plt.get_cmap("tab20")
    names = sorted({o.optimizer for st in stats for o in st.optimizers})
    shade = [*range(0, 20, 2), *range(1, 20, 2)]
    return {o: cmap(shade[i % 20]) for i, o in enumerate(names)}


def write_figures(stats: list[TaskStats], out_dir, plan_seed_of) -> list[str]:
    """Every figure of :data:`FIGURES` for the tasks with a done run (``plan_seed_of``: task
    name -> plan seed, whose held-out bank the attitude episodes use); the file names written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stats = [st for st in stats if st.done]
    if not stats:
        return []
    look = Look(colors(stats), {st.task: attitude_episodes(st, plan_seed_of[st.task])
                                for st in stats})
    for name, f in FIGURES.items():
        fig, targets = f.layout.make(plt, len(stats))
        for target, st in zip(targets, stats, strict=True):
            f.plot(target, st, look)
        if f.legend:
            targets[-1].legend(fontsize=6, ncol=2)
        fig.savefig(os.path.join(out_dir, name), dpi=DPI)
        plt.close(fig)
    return list(FIGURES)
