"""The leaderboard's attitude figure draws the episodes simulated before any panel
(:func:`experiments.leaderboard.figures.attitude_episodes`); its plot function only draws."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.figure import Figure

from experiments.leaderboard import figures as F
from experiments.leaderboard.specs import TASKS, heldout_scenarios
from quad_att_env.sim import EpisodeResult, Simulator
from quad_att_env.tasks import Task, make_task


def _episode(scale: float) -> EpisodeResult:
    t = np.linspace(0.0, 0.2, 5)
    k = scale * (np.arange(3) + 1.0)
    return EpisodeResult({"t": t, "reference": np.outer(np.ones_like(t), k),
                          "angle": np.outer(t, k)}, {}, scale, False, None)


def test_plot_attitude_draws_the_episodes_it_is_given(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("a plot function simulated")
    monkeypatch.setattr(Task, "simulate", boom)
    monkeypatch.setattr(Simulator, "simulate", boom)
    st = SimpleNamespace(task="paper-step", done=(SimpleNamespace(optimizer="b"),
                                                  SimpleNamespace(optimizer="a")))
    at = F.Attitude(3, _episode(1.0), {"a": _episode(2.0), "b": _episode(3.0)})
    look = F.Look({"a": "tab:blue", "b": "tab:red"}, {"paper-step": at})
    axes = Figure().subplots(1, 3)     # no pyplot: nothing to close
    F.plot_attitude(list(axes), st, look)
    for c, ax in enumerate(axes):
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        assert list(lines) == ["reference", "paper gains", "b", "a"]   # st.done's order
        np.testing.assert_array_equal(lines["reference"].get_ydata(),
                                      at.paper.traces["reference"][:, c])
        np.testing.assert_array_equal(lines["paper gains"].get_ydata(),
                                      at.paper.traces["angle"][:, c])
        for o in "ab":
            np.testing.assert_array_equal(lines[o].get_ydata(), at.best[o].traces["angle"][:, c])
            assert lines[o].get_color() == look.color[o]
        assert ax.get_title() == f"paper-step: {('roll', 'pitch', 'yaw')[c]}"


def test_attitude_episodes_are_the_first_held_out_scenario():
    spec = TASKS["paper-step"].with_horizon(0.2)
    task = make_task(spec.base, **dict(spec.overrides))
    gains = tuple(float(g) for g in task.paper_gains() * 1.1)
    st = SimpleNamespace(spec=spec, done=(SimpleNamespace(optimizer="a", best_gains=gains),))
    at = F.attitude_episodes(st, 2)
    gust = heldout_scenarios(spec, 2).gusts[0]
    assert at.gust == gust and list(at.best) == ["a"]
    # the episodes are the task's own: their cost is what the objective scores on that gust
    for g, res in ((task.paper_gains(), at.paper), (np.array(gains), at.best["a"])):
        assert res.cost == pytest.approx(task.evaluate(g[None], seeds=(gust,))[0], rel=1e-12)
    assert at.paper.cost != at.best["a"].cost
