"""The paper report's figures read what they show: Fig. 3 on the channel-mean cost with the
paper's values marked, Figs. 4-7 with the angular-velocity panel (Fig. 6), the torque-limit
sweeps with the roll/pitch-only panel and the settings where every seed failed marked, and
every PNG at 150 dpi; the response figures draw the episodes the analysis simulated (a
figure that simulates raises here). Synthetic inputs; only the last test simulates (the
analysis's Figs. 9-10 episodes)."""
from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np
import pytest

from experiments.paper import analysis as A
from experiments.paper import cases as C
from experiments.paper import figures as F
from experiments.paper.claims import FIG3, TABLE3
from quad_att_env.params import CHANNELS
from quad_att_env.sim import EpisodeResult, Simulator
from quad_att_env.tasks import Task
from tests.experiments.test_report_paper import case3_payload

CFG = C.get_config(True, 4)


def _close(fig):
    F._plt().close(fig)


def test_fig3_is_the_channel_mean_with_the_papers_values_marked():
    grid = np.array([1.0, 10.0, 100.0])
    # best-so-far task costs (sums of three channel ITSEs) of 4 runs per optimizer
    runs = np.array([[0.9, 0.3, 0.012], [0.6, 0.3, 0.006], [0.6, 0.06, 0.0066], [1.2, 0.3, 0.03]])
    curves = {"afoa": runs, "foa": 7 * runs, "cmaes": runs / 2}
    case1 = SimpleNamespace(curves=curves, grid=grid, ref_train_median=0.021)
    fig = F.fig3_figure(case1, SimpleNamespace(runs=4))
    ax = fig.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    # the median of the channel mean (sum / 3) at each grid point
    np.testing.assert_allclose(lines["afoa"].get_ydata(), np.median(runs, axis=0) / 3)
    np.testing.assert_allclose(lines["foa"].get_ydata(), 7 * np.median(runs, axis=0) / 3)
    assert lines["afoa"].get_linestyle() == "-" and lines["cmaes"].get_linestyle() == ":"
    # a dashed line at each printed minimum whose optimizer is drawn, in its colour; IGA is
    # not in the curves, so its 0.005 is not marked
    marks = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    assert sorted(float(ln.get_ydata()[0]) for ln in marks) == [float(FIG3["afoa"]),
                                                                  float(FIG3["foa"])]
    for ln in marks:
        o = "afoa" if float(ln.get_ydata()[0]) == float(FIG3["afoa"]) else "foa"
        assert ln.get_color() == lines[o].get_color()
    notes = sorted(t.get_text() for t in ax.texts)
    assert notes == [f"paper AFOA {FIG3['afoa']}", f"paper FOA {FIG3['foa']}"]
    # the Table 2 gains' reference on the same (channel-mean) scale
    ref = lines["Table 2 gains (median training cost)"]
    assert float(ref.get_ydata()[0]) == pytest.approx(0.007)
    assert "channel mean" in ax.get_ylabel()
    _close(fig)


def test_episode_panels_have_the_angular_velocity_row():
    t = np.linspace(0.0, 1.0, 11)
    k = np.arange(3)
    traces = {"t": t, "reference": np.outer(t, k + 1.0), "angle": np.outer(t, k + 2.0),
              "rate": np.outer(np.cos(t), k + 3.0), "torque": np.outer(t, k + 4.0),
              "disturbance": np.outer(t, k + 5.0),
              "observer": np.stack([np.outer(t, k + 6.0)] * 3, axis=2)}
    fig = F.episode_panels(SimpleNamespace(traces=traces), "title")
    axes = np.array(fig.axes).reshape(4, 3)
    assert [axes[r, 0].get_ylabel() for r in range(4)] == [
        "angle [rad] (Fig. 5)", "rate [rad/s] (Fig. 6)", "torque [N m] (Fig. 7)",
        "disturbance [rad/s^2] (Fig. 4)"]
    assert [axes[0, c].get_title() for c in range(3)] == list(CHANNELS)
    for c in range(3):
        (rate,) = axes[1, c].get_lines()
        np.testing.assert_array_equal(rate.get_ydata(), traces["rate"][:, c])
        true_f, x3 = axes[3, c].get_lines()
        np.testing.assert_array_equal(x3.get_ydata(), traces["observer"][:, c, 2])
    _close(fig)


def _failed(payload, controller):
    pay = payload["controllers"]
    pay[controller] = [{**r, "diverged": True, "channel": "yaw", "t_div": 0.4}
                       for r in pay[controller]]
    return payload


def test_limit_sweep_has_the_roll_pitch_panel_and_marks_all_failed_settings():
    s = C.settings(CFG)[0]
    limits = (1.0, 5.0)
    # uniform 1 N m: SMC-LESO fails on every seed; at 5 N m LADRC on one seed of 10; the
    # roll/pitch-only sweep tracks
    part = case3_payload()
    part["controllers"]["ladrc"][0] = {**part["controllers"]["ladrc"][0], "diverged": True,
                                       "channel": "yaw", "t_div": 0.4}
    case3 = {"uniform-1": A.analyse_case3(_failed(case3_payload(), "smc-leso"), s),
             "uniform-5": A.analyse_case3(part, s),
             "rp-uniform-1": A.analyse_case3(case3_payload(rmse=(0.004, 0.008, 0.006)), s),
             "rp-uniform-5": A.analyse_case3(case3_payload(), s)}
    an = SimpleNamespace(cfg=SimpleNamespace(uniform_limits=limits), case3=case3)
    fig = F.limits_figure(an)
    uni, rp = fig.axes
    assert "yaw included" in uni.get_title() and "yaw free" in rp.get_title()
    by = {ln.get_label(): ln for ln in uni.get_lines()}
    # the failed setting: an x at limit 1 for smc-leso alone, and no median there
    (dead,) = [ln for lab, ln in by.items() if lab.endswith("all failed")]
    assert dead.get_label() == "smc-leso: all failed" and list(dead.get_xdata()) == [1.0]
    assert dead.get_marker() == "x" and dead.get_color() == by["smc-leso"].get_color()
    assert np.isnan(by["smc-leso"].get_ydata()[0])
    med = {c: case3["uniform-5"].numbers[("rmse", c)].ours.median for c in C.CONTROLLERS}
    for c in C.CONTROLLERS:
        assert by[c].get_ydata()[1] == pytest.approx(med[c])
    # the partial failure is said beside LADRC's median of the 9 seeds that finished
    (note,) = uni.texts
    assert note.get_text() == "1/10 failed" and note.xy == (5.0, pytest.approx(med["ladrc"]))
    assert case3["uniform-5"].numbers[("rmse", "ladrc")].ours.n == 9
    assert not rp.texts
    rp_by = {ln.get_label(): ln for ln in rp.get_lines()}
    assert not any(lab.endswith("all failed") for lab in rp_by)
    assert rp_by["nftsmc-leso"].get_ydata()[0] == pytest.approx(
        case3["rp-uniform-1"].numbers[("rmse", "nftsmc-leso")].ours.median)
    # Table 3's RMSE values as dotted references on both panels
    for ax in (uni, rp):
        refs = sorted(float(ln.get_ydata()[0]) for ln in ax.get_lines()
                      if ln.get_linestyle() == ":")
        assert refs == sorted(float(p) for p in TABLE3["rmse"])
    _close(fig)
    # one limit in the store: no sweep; no roll/pitch settings: one panel
    assert F.limits_figure(SimpleNamespace(cfg=an.cfg, case3={"uniform-1": case3["uniform-1"]})
                           ) is None
    one = F.limits_figure(SimpleNamespace(cfg=an.cfg, case3={
        k: v for k, v in case3.items() if k.startswith("uniform")}))
    assert len(one.axes) == 1
    _close(one)


def test_pngs_are_written_at_150_dpi(tmp_path):
    from PIL import Image

    fig = F._plt().figure(figsize=(8.6, 4.4))
    assert F._save(fig, str(tmp_path), "x.png") == ["x.png"]
    with Image.open(tmp_path / "x.png") as im:
        assert im.size == (1290, 660)
        # PNG stores whole pixels per metre: 5906 px/m is 150.012 dpi
        assert im.info["dpi"] == pytest.approx((150, 150), abs=0.02)


def _episode(scale: float, cost: float = 1.5) -> EpisodeResult:
    """A synthetic episode: traces of 11 steps, channel c scaled by ``scale`` x (c + 1)."""
    t = np.linspace(0.0, 1.0, 11)
    k = scale * (np.arange(3) + 1.0)
    traces = {"t": t, "reference": np.outer(np.ones_like(t), k), "angle": np.outer(t, k),
              "rate": np.outer(np.cos(t), k), "torque": np.outer(t - 0.5, k),
              "disturbance": np.outer(t, -k), "observer": np.stack([np.outer(t, k)] * 3, axis=2)}
    return EpisodeResult(traces, {}, cost, False, None)


@pytest.fixture
def no_simulation(monkeypatch):
    """Every simulation path raises: what still runs only draws."""
    def boom(*a, **k):
        raise AssertionError("a figure simulated")
    monkeypatch.setattr(Task, "simulate", boom)
    monkeypatch.setattr(Simulator, "simulate", boom)
    monkeypatch.setattr(Task, "evaluate", boom)


def test_response_figures_draw_the_analysis_episodes(no_simulation, tmp_path):
    best = A.BestRun("overall", "cmaes", (1.0,) * 12, 0.01, "cell-7")
    resp = A.Response(best, 41, _episode(2.0, cost=0.01234))
    fig = F.response_figure(resp)
    assert fig._suptitle.get_text() == ("Figs. 4-7 rerun: best cmaes gains, held-out gust seed "
                                        "41 (ITSE sum 0.01234)")
    axes = np.array(fig.axes).reshape(4, 3)
    for c in range(3):
        ref, angle = axes[0, c].get_lines()
        np.testing.assert_array_equal(angle.get_ydata(), resp.result.traces["angle"][:, c])
        np.testing.assert_array_equal(ref.get_ydata(), resp.result.traces["reference"][:, c])
        (torque,) = axes[2, c].get_lines()
        np.testing.assert_array_equal(torque.get_ydata(), resp.result.traces["torque"][:, c])
    _close(fig)
    # one file per response, named by the run's label
    afoa = A.Response(A.BestRun("afoa", "afoa", (1.0,) * 12, 0.02, "cell-1"), 41, _episode(1.0))
    assert F.fig4_7((afoa, resp), str(tmp_path)) == ["fig4-7_best_afoa.png",
                                                      "fig4-7_best_overall.png"]
    assert F.fig4_7((), str(tmp_path)) == []
    assert sorted(os.listdir(tmp_path)) == ["fig4-7_best_afoa.png", "fig4-7_best_overall.png"]


def test_case3_figure_draws_roll_and_roll_torque_of_each_episode(no_simulation):
    results = {c: _episode(i + 1.0) for i, c in enumerate(C.CONTROLLERS)}
    fig = F.case3_figure(results, 3)
    a1, a2 = fig.axes
    assert a1.get_title() == "Figs. 9-10 rerun: gust seed 3, as printed"
    roll = {ln.get_label(): ln for ln in a1.get_lines()}
    torque = {ln.get_label(): ln for ln in a2.get_lines()}
    assert list(roll) == [*C.CONTROLLERS, "reference eq. (52)"] and list(torque) == list(results)
    for c, res in results.items():
        np.testing.assert_array_equal(roll[c].get_ydata(), res.traces["angle"][:, 0])
        np.testing.assert_array_equal(torque[c].get_ydata(), res.traces["torque"][:, 0])
    np.testing.assert_array_equal(roll["reference eq. (52)"].get_ydata(),
                                  results[C.CONTROLLERS[0]].traces["reference"][:, 0])
    assert a2.get_yscale() == "symlog"
    _close(fig)


def test_write_figures_draws_the_episodes_of_the_analysis(no_simulation, tmp_path):
    grid = np.array([1.0, 10.0])
    case1 = SimpleNamespace(curves={"afoa": np.array([[0.9, 0.3], [0.6, 0.2]])}, grid=grid,
                            ref_train_median=0.021)
    resp = A.Response(A.BestRun("afoa", "afoa", (1.0,) * 12, 0.02, "c"), 5, _episode(1.0))
    ep = A.Episodes((resp,), {c: _episode(1.0) for c in C.CONTROLLERS}, 0)
    an = SimpleNamespace(case1=case1, cfg=SimpleNamespace(runs=2), case2={}, case3={},
                         base="printed", episodes=ep)
    assert F.write_figures(an, str(tmp_path)) == ["fig3_iteration.png", "fig4-7_best_afoa.png",
                                                  "fig9-10_case3.png"]
    # without the baseline Case 3 block the analysis has no Figs. 9-10 episodes: no figure
    an = SimpleNamespace(**{**vars(an), "case1": None,
                            "episodes": A.Episodes((), {}, 0)})
    assert F.write_figures(an, str(tmp_path / "none")) == []


def test_the_case3_episodes_are_the_ones_the_task_scores():
    import quad_att_env as qa

    ep = A.episodes(None, with_case3=True)
    assert ep.responses == () and ep.case3_seed == A.CASE3_SEED == 0
    assert list(ep.case3) == list(C.CONTROLLERS)
    for c, res in ep.case3.items():
        task = qa.make_task("paper-cosine", controller=c)
        # the drawn episode is the one the task's objective scores (roll ITSE, gust seed 0)
        assert res.cost == pytest.approx(task.evaluate(qa.paper_gains(c)[None], seeds=(0,))[0],
                                         rel=1e-12)
        # eq. (52)'s reference: zero until 5 s, then 0.1 cos
        ref, t = res.traces["reference"][:, 0], res.traces["t"]
        assert np.all(ref[t < 4.99] == 0.0) and ref[np.searchsorted(t, 5.0) + 1] == \
            pytest.approx(0.1, abs=1e-4)
    assert A.episodes(None, with_case3=False).case3 == {}
