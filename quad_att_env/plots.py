"""Figures in the style of the paper's Figs. 4-7 and the env's render (matplotlib, imported
lazily). Nothing here simulates: a plot function draws an episode already run
(:class:`~quad_att_env.sim.EpisodeResult`, from :meth:`~quad_att_env.tasks.Task.simulate`) or
the env's recorded history."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .params import CHANNELS

if TYPE_CHECKING:  # pragma: no cover
    from .sim import EpisodeResult


def _plt():
    try:
        import matplotlib
        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - matplotlib is a core dependency
        raise ImportError("plotting needs matplotlib: pip install matplotlib") from exc
    return plt


def episode_figure(result: EpisodeResult, title: str = ""):
    """Attitude vs reference, torques, and true vs estimated lumped disturbance per channel of
    one simulated episode."""
    plt = _plt()
    tr = result.traces
    t = tr["t"]
    fig, axes = plt.subplots(3, 3, figsize=(13, 8), sharex=True)
    for c, ch in enumerate(CHANNELS):
        ax = axes[0, c]
        ax.plot(t, tr["reference"][:, c], "k--", lw=1, label="reference")
        ax.plot(t, tr["angle"][:, c], lw=1.2, label="angle")
        ax.set_title(f"{ch} (Fig. 5)")
        ax.set_ylabel("rad")
        ax = axes[1, c]
        ax.plot(t, tr["torque"][:, c], lw=1)
        ax.set_ylabel("torque [N m] (Fig. 7)")
        ax = axes[2, c]
        ax.plot(t, tr["disturbance"][:, c], lw=1, label="true f")
        ax.plot(t, tr["observer"][:, c, 2], lw=1, ls=":", label="LESO x3_hat")
        ax.set_ylabel("rad/s^2 (Fig. 4)")
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[2, 0].legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def save_episode_figure(result: EpisodeResult, path: str, title: str = "") -> None:
    """:func:`episode_figure` of ``result`` saved as ``path`` (110 dpi)."""
    fig = episode_figure(result, title)
    fig.savefig(path, dpi=110)
    _plt().close(fig)


def render_history(hist: np.ndarray, horizon: float) -> np.ndarray:
    """The env's ``rgb_array`` render: attitude (with reference) and torque traces as an
    (H, W, 3) uint8 image. ``hist`` rows: t, angle (3), reference (3), torque (3)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as e:  # pragma: no cover
        raise ImportError("rendering needs matplotlib: pip install matplotlib") from e
    fig = Figure(figsize=(6.4, 4.8), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    colors = ("tab:blue", "tab:orange", "tab:green")
    for c, (ch, col) in enumerate(zip(CHANNELS, colors)):
        if len(hist):
            ax1.plot(hist[:, 0], hist[:, 1 + c], color=col, label=ch)
            ax1.plot(hist[:, 0], hist[:, 4 + c], color=col, ls="--", lw=0.8)
            ax2.step(hist[:, 0], hist[:, 7 + c], where="post", color=col, label=ch)
    ax1.set_ylabel("angle [rad]")
    ax1.legend(loc="upper right", fontsize=7)
    ax2.set_ylabel("torque [N m]")
    ax2.set_xlabel("t [s]")
    ax2.set_xlim(0.0, horizon)
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
