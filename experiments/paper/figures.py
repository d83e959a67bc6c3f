"""The paper report's PNGs, drawn from a :class:`.analysis.PaperAnalysis` (nothing here decides
a claim or simulates: the response figures, Figs. 4-7 and 9-10, draw the episodes of
:attr:`.analysis.PaperAnalysis.episodes`). Each writer returns the file names it wrote.
"""
from __future__ import annotations

import os

import numpy as np

from . import cases
from .analysis import Case1, Case2, PaperAnalysis, Response
from .claims import FIG3, TABLE3

DPI = 150   # at least 150 dpi: the panels are read, not glanced at


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out_dir, name, dpi: int = DPI) -> list[str]:
    plt = _plt()
    fig.savefig(os.path.join(out_dir, name), dpi=dpi)
    plt.close(fig)
    return [name]


def fig3_figure(case1: Case1, cfg):
    """Fig. 3 rerun on the cost the summary compares (the channel mean, the task cost / 3):
    median best-so-far training cost per optimizer, IQR band, the paper's values marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8.6, 4.4))
    colors = {}
    for o, H in case1.curves.items():
        ls = "-" if o in cases.PAPER_OPTIMIZERS else ":"
        H = H / 3.0
        (line,) = ax.plot(case1.grid, np.nanmedian(H, axis=0), ls, label=o)
        colors[o] = line.get_color()
        ax.fill_between(case1.grid, np.nanpercentile(H, 25, axis=0),
                        np.nanpercentile(H, 75, axis=0), alpha=0.15, color=colors[o])
    for o, printed in FIG3.items():
        if o in colors:
            ax.axhline(float(printed), color=colors[o], lw=0.9, ls="--")
            ax.annotate(f"paper {o.upper()} {printed}", (case1.grid[-1], float(printed)),
                        fontsize=6, color=colors[o], va="bottom", ha="right")
    ax.axhline(case1.ref_train_median / 3.0, color="k", lw=0.6, ls="-.",
               label="Table 2 gains (median training cost)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("best training cost, channel mean of ITSE")
    ax.set_title(f"Fig. 3 rerun: median best-so-far over {cfg.runs} runs (band: IQR); dotted: "
                 "our readings; dashed: the paper's minima", fontsize=8)
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.subplots_adjust(left=0.1, right=0.76, bottom=0.12, top=0.92)
    return fig


def fig3(case1: Case1, cfg, out_dir) -> list[str]:
    """Fig. 3 rerun (:func:`fig3_figure`) as fig3_iteration.png."""
    return _save(fig3_figure(case1, cfg), out_dir, "fig3_iteration.png")


def episode_panels(res, title: str):
    """Figs. 4-7 of one episode, one column per channel: attitude and reference (Fig. 5),
    angular velocity (Fig. 6), torque (Fig. 7), true and estimated lumped disturbance
    (Fig. 4)."""
    from quad_att_env.params import CHANNELS

    plt = _plt()
    tr = res.traces
    t = tr["t"]
    fig, axes = plt.subplots(4, 3, figsize=(11, 8.4), sharex=True)
    for c, ch in enumerate(CHANNELS):
        axes[0, c].plot(t, tr["reference"][:, c], "k--", lw=0.8, label="reference")
        axes[0, c].plot(t, tr["angle"][:, c], lw=1.0, label="angle")
        axes[0, c].set_title(ch, fontsize=8)
        axes[1, c].plot(t, tr["rate"][:, c], lw=0.8)
        axes[2, c].plot(t, tr["torque"][:, c], lw=0.8)
        axes[3, c].plot(t, tr["disturbance"][:, c], lw=0.8, label="true f")
        axes[3, c].plot(t, tr["observer"][:, c, 2], lw=0.8, ls=":", label="x3_hat")
        axes[3, c].set_xlabel("t [s]", fontsize=7)
    for r, lab in enumerate(("angle [rad] (Fig. 5)", "rate [rad/s] (Fig. 6)",
                             "torque [N m] (Fig. 7)", "disturbance [rad/s^2] (Fig. 4)")):
        axes[r, 0].set_ylabel(lab, fontsize=7)
    for ax in axes.ravel():
        ax.tick_params(labelsize=6)
    axes[0, 0].legend(fontsize=6)
    axes[3, 0].legend(fontsize=6)
    fig.suptitle(title, fontsize=9)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.06, top=0.93, hspace=0.15,
                        wspace=0.25)
    return fig


def response_figure(resp: Response):
    """Figs. 4-7 of one best Case 1 run (:func:`episode_panels`), its gust seed and cost in the
    title."""
    return episode_panels(resp.result, f"Figs. 4-7 rerun: best {resp.run.optimizer} gains, "
                                       f"held-out gust seed {resp.seed} (ITSE sum "
                                       f"{resp.result.cost:.4g})")


def fig4_7(responses: tuple[Response, ...], out_dir) -> list[str]:
    """Figs. 4-7 rerun: one PNG per best run of :attr:`.analysis.Case1.responses`, from its
    episode (:attr:`.analysis.Episodes.responses`)."""
    written = []
    for resp in responses:
        written += _save(response_figure(resp), out_dir, f"fig4-7_best_{resp.run.label}.png")
    return written


def fig8(an: Case2, cfg, out_dir) -> list[str]:
    """Fig. 8 rerun: median pitch robustness of LESO and ESO vs gust amplitude, IQR band."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    for s, lab in ((an.leso, "LESO"), (an.eso, "ESO")):
        ax.plot(an.amps, [x.median for x in s], "o-", ms=3, label=f"{lab} (median)")
        ax.fill_between(an.amps, [x.q25 for x in s], [x.q75 for x in s], alpha=0.25)
    for c in an.cross:
        ax.axvline(c, color="k", lw=0.6, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("gust amplitude (x eq. (7) torque)")
    ax.set_ylabel("pitch robustness [%]")
    ax.set_title(f"Fig. 8 rerun: median over {cfg.seeds2} gust seeds (band: IQR), as printed",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.15, top=0.9)
    return _save(fig, out_dir, "fig8_robustness.png")


def case3_figure(results: dict, seed: int):
    """Figs. 9-10 rerun: roll and roll torque of each controller's episode (``results``:
    controller -> EpisodeResult, their table gains on eq. (52)'s reference), as printed."""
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
    a1.set_title(f"Figs. 9-10 rerun: gust seed {seed}, as printed", fontsize=9)
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.1, top=0.93, hspace=0.08)
    return fig


def fig9_10(results: dict, seed: int, out_dir) -> list[str]:
    """Figs. 9-10 rerun (:func:`case3_figure`) as fig9-10_case3.png."""
    return _save(case3_figure(results, seed), out_dir, "fig9-10_case3.png")


def limit_sweep(an: PaperAnalysis) -> list[float]:
    """The uniform torque limits of the sweep whose Case 3 block is in the store."""
    return [u for u in an.cfg.uniform_limits if f"uniform-{u:g}" in an.case3]


def _sweep(ax, an, keys, limits, title) -> None:
    """RMSE medians and IQR per controller over one limit sweep; a setting where a controller
    failed on every seed is an x near the top of the panel (one row per controller), one where
    some seeds failed says how many beside its median (of the seeds that finished)."""
    from matplotlib.ticker import NullFormatter

    for i, c in enumerate(cases.CONTROLLERS):
        s = [an.case3[k].numbers[("rmse", c)].ours for k in keys]
        (line,) = ax.plot(limits, [x.median for x in s], "o-", ms=3, label=c)
        ax.fill_between(limits, [x.q25 for x in s], [x.q75 for x in s], alpha=0.2,
                        color=line.get_color())
        for u, x in zip(limits, s, strict=True):
            if x.n and x.n_div:
                ax.annotate(f"{x.n_div}/{x.n + x.n_div} failed", (u, x.median), fontsize=6,
                            color=line.get_color(), xytext=(3, 3), textcoords="offset points")
        dead = [u for u, x in zip(limits, s, strict=True) if x.n == 0]
        if dead:
            ax.plot(dead, [0.94 - 0.06 * i] * len(dead), "x", color=line.get_color(), ms=7,
                    mew=1.5, transform=ax.get_xaxis_transform(), label=f"{c}: all failed")
    for p in TABLE3["rmse"]:
        ax.axhline(float(p), lw=0.6, ls=":", color="k")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(limits, [f"{u:g}" for u in limits])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("torque limit [N m]")
    ax.set_title(title, fontsize=8)
    ax.legend(fontsize=6, loc="lower left")


def limits_figure(an: PaperAnalysis):
    """Case 3 roll RMSE per controller vs the torque limit: the uniform sweep (all channels)
    and the roll/pitch-only sweep (yaw free), failed settings marked; None below two limits."""
    limits = limit_sweep(an)
    if len(limits) < 2:
        return None
    rp = [u for u in limits if f"rp-uniform-{u:g}" in an.case3]
    plt = _plt()
    fig, axes = plt.subplots(1, 2 if len(rp) >= 2 else 1, figsize=(10, 3.8), squeeze=False,
                             sharey=True)
    _sweep(axes[0, 0], an, [f"uniform-{u:g}" for u in limits], limits,
           "uniform limit on all channels (yaw included)")
    if len(rp) >= 2:
        _sweep(axes[0, 1], an, [f"rp-uniform-{u:g}" for u in rp], rp,
               "limit on roll and pitch only, yaw free")
    axes[0, 0].set_ylabel("Case 3 roll RMSE [rad]")
    fig.suptitle("Case 3 roll RMSE vs torque limit (median, IQR of the seeds that finished); "
                 "dotted: Table 3; x: every seed failed; k/n failed: k of n seeds lost control",
                 fontsize=8)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.14, top=0.86, wspace=0.08)
    return fig


def fig_limits(an: PaperAnalysis, out_dir) -> list[str]:
    """The limit sweeps (:func:`limits_figure`) as sens_case3_limit.png, if there are two."""
    fig = limits_figure(an)
    return [] if fig is None else _save(fig, out_dir, "sens_case3_limit.png")


def write_figures(an: PaperAnalysis, out_dir) -> list[str]:
    """Every figure the analysis has data for; the file names written."""
    out = []
    ep = an.episodes
    if an.case1 is not None:
        out += fig3(an.case1, an.cfg, out_dir) + fig4_7(ep.responses, out_dir)
    if an.base in an.case2:
        out += fig8(an.case2[an.base], an.cfg, out_dir)
    if ep.case3:
        out += fig9_10(ep.case3, ep.case3_seed, out_dir)
    if an.case3:
        out += fig_limits(an, out_dir)
    return out
