"""The RL report (experiments/rl_report.py): the gain schedule's base is the tuned set, its
rewards are relative to it, and the committed per-seed scores recompute the published
figures."""
from __future__ import annotations

import csv
import json
from dataclasses import replace

import numpy as np
import pytest

from experiments import rl_report as R


def test_a_zero_correction_scores_the_tuned_set_exactly():
    """score_policy of the schedule with a zero correction is the tuned set (its float32 env
    action) as Task.evaluate scores it, bit for bit, and the float32 rounding moves the cost
    by less than 1e-6 of the tuned set's own."""
    from experiments.headroom import TASKS, task_of
    from quad_att_env import tuned
    from quad_att_env.env.score import score_policy

    seeds = (1000, 1001, 1002)
    a0 = R.tuned_action("robust")
    res = score_policy(R.scheduled(lambda o: np.zeros((len(o), 12)), a0, 0.25, 2.0), seeds,
                       **R.env_kwargs("robust"))
    task = task_of({t.name: t for t in TASKS}["robust"], (0,))
    g32 = task.space.from_symmetric(a0.astype(np.float64))
    want = [task.evaluate(g32, seeds=(s,))[0] for s in seeds]
    np.testing.assert_array_equal(res.cost, want)
    exact = [task.evaluate(tuned.task_tuned_gains("robust"), seeds=(s,))[0] for s in seeds]
    np.testing.assert_allclose(res.cost, exact, rtol=1e-6)
    assert not res.lost.any()


def test_scheduled_gates_and_clips_the_correction():
    a0 = np.array([0.9, -0.5], np.float32)
    obs = np.zeros((2, 13), np.float32)
    obs[1, 12] = 0.5  # t = 5 s
    act = R.scheduled(lambda o: np.ones((len(o), 2)), a0, 0.25, 2.0)(obs)
    np.testing.assert_array_equal(act, np.array([[1.0, -0.25], [0.9, -0.5]], np.float32))
    only = R.scheduled(lambda o: np.ones((len(o), 1)), a0, 0.25, None, rows=[1])(obs)
    np.testing.assert_array_equal(only, np.array([[0.9, -0.25], [0.9, -0.25]], np.float32))
    assert R.CONFIG.gain_rows().tolist() == [0, 1, 2, 3, 4, 5, 6, 7]  # roll and pitch gains


def test_push_keeps_the_last_observations_and_restarts_at_an_episodes_first():
    """The stacked history: oldest first, the newest last; an observation at t = 0 (an
    episode's first, obs[12]) fills its whole row, in training (push) and scoring (stacked)."""
    o = [np.full((2, 13), float(i + 1), np.float32) for i in range(3)]
    for x in o:
        x[:, 12] = 0.1
    o[0][:, 12] = 0.0
    h = R.push(None, o[0], 3)
    np.testing.assert_array_equal(h, np.tile(o[0], (1, 3)))
    h = R.push(R.push(h, o[1], 3), o[2], 3)
    np.testing.assert_array_equal(h, np.concatenate(o, axis=1))
    new = np.full((2, 13), 7.0, np.float32)
    new[0, 12] = 0.2
    new[1, 12] = 0.0  # env 1 starts a new episode: its row is that observation alone
    h = R.push(h, new, 3)
    np.testing.assert_array_equal(h[0], np.concatenate([o[1][0], o[2][0], new[0]]))
    np.testing.assert_array_equal(h[1], np.tile(new[1], 3))
    seen = []
    act = R.stacked(lambda x: seen.append(x.copy()) or np.zeros((len(x), 1)), 3)
    for x in (o[0], o[1], o[2], new):
        act(x)
    np.testing.assert_array_equal(seen[-1], h)
    assert R.stacked(len, 1) is len  # no stacking: the policy itself


def test_env_kwargs_keep_a_sampled_tasks_own_period():
    assert R.env_kwargs("robust")["control_period"] == R.CONTROL_PERIOD
    assert R.env_kwargs("realistic")["control_period"] is None


@pytest.mark.rl
def test_rl_report_runs_end_to_end(tmp_path):
    cfg = replace(R.CONFIG, steps=256, n_envs=4, n_steps=32, batch_size=64,
                  train_steps_per_episode=20, stack=3)
    out = R.run(cfg, "robust", seeds=(2000, 2001, 2002))
    R.write(out, tmp_path, "test")
    rows = list(csv.DictReader(open(tmp_path / "heldout.csv")))
    assert [r["controller"] for r in rows] == ["tuned"] * 3 + ["policy"] * 3
    assert json.loads((tmp_path / "result.json").read_text())["command"] == "test"
    assert "PPO gain schedule" in R.format_table(out)


@pytest.mark.parametrize("sub", ["", "paper-step-limited", "realistic"])
def test_committed_heldout_scores_recompute_the_report(root, sub):
    """docs/rl-report/heldout.csv (and each other task's, the headroom table's causal
    references): >= 20 held-out seeds, both controllers on each; the median improvement and
    the Wilcoxon p the README states recompute from it (scipy.stats), and its tuned rows are
    what Task.evaluate gives the tuned set on each seed."""
    from scipy.stats import wilcoxon

    d = root / "docs" / "rl-report" / sub
    rows = list(csv.DictReader(open(d / "heldout.csv")))
    by = {c: {int(r["seed"]): (float(r["cost"]), int(r["lost"])) for r in rows
              if r["controller"] == c} for c in ("tuned", "policy")}
    seeds = sorted(by["tuned"])
    assert len(seeds) >= 20 and sorted(by["policy"]) == seeds
    assert not set(seeds) & set(R.VALIDATION)
    c0 = np.array([by["tuned"][s][0] for s in seeds])
    c1 = np.array([by["policy"][s][0] for s in seeds])
    res = json.loads((d / "result.json").read_text())
    from experiments.headroom import spec_of, task_of  # the tuned rows: Task.evaluate's costs
    task = task_of(spec_of(res["task"]), (0,))
    g32 = task.space.from_symmetric(R.tuned_action(res["task"]).astype(np.float64))
    np.testing.assert_array_equal(c0, [task.evaluate(g32, seeds=(s,))[0] for s in seeds])
    assert res["median_improvement"] == pytest.approx(np.median((c0 - c1) / c0), rel=1e-12)
    assert res["wilcoxon"]["p"] == pytest.approx(wilcoxon(c1 - c0).pvalue, rel=1e-9)
    text = (d / "README.md").read_text()
    assert f"{100 * res['median_improvement']:.2f} %" in text
    assert f"{res['wilcoxon']['p']:.2g}" in text
