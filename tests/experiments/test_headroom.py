"""`quadatt headroom`: the oracle against the tuned set, the bounds count, the committed table."""
from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest

from experiments import headroom as H
from quad_att_env import tuned

SPECS = {t.name: t for t in H.TASKS}


def test_bounds_report_counts_gains_within_one_percent_of_a_bound():
    names = [f"g{i}" for i in range(6)]
    u = np.array([0.0, 0.01, 0.0101, 0.5, 0.99, 1.0])
    assert H.bounds_report(u, names) == {"n": 4, "lower": ["g0", "g1"], "upper": ["g4", "g5"]}


def test_episode_costs_are_the_tasks_own_costs_per_seed():
    """One batch of points, each on its own seed, costs what ``Task.evaluate`` says of each
    point on its seed alone (the same kernel, bit for bit), with the lost flags of a point
    that loses control."""
    task = H.task_of(SPECS["robust"], (0,))
    rng = np.random.default_rng(0)
    U = rng.uniform(0, 1, (5, 12))
    seeds = [3, 7, 3, 1000, 11]
    cost, lost = H.episode_costs(task, U, seeds)
    want = [task.evaluate(task.space.from_unit(U[i]), seeds=(s,))[0]
            for i, s in enumerate(seeds)]
    np.testing.assert_array_equal(cost, want)
    assert lost.dtype == bool and lost.shape == (5,)
    assert np.all(cost[lost] > np.max(cost[~lost], initial=0.0))


def test_oracle_never_costs_more_than_the_tuned_set_and_its_points_recompute():
    spec = SPECS["paper-step-limited"]
    u0 = np.full(12, 0.5)
    seeds = (1000, 1001, 1002)
    o = H.oracle(spec, u0, seeds, budget=40, restarts=2)
    c0, c1 = np.array(o["tuned_cost"]), np.array(o["oracle_cost"])
    assert np.all(c1 <= c0) and np.any(c1 < c0)
    task = H.task_of(spec, seeds[:1])
    cost, lost = H.episode_costs(task, np.array(o["oracle_unit"]), seeds)
    np.testing.assert_array_equal(cost, c1)
    np.testing.assert_array_equal(lost, o["oracle_lost"])
    np.testing.assert_array_equal(H.episode_costs(task, np.tile(u0, (3, 1)), seeds)[0], c0)


@pytest.mark.parametrize("name", ["robust", "realistic"])
def test_task_tuned_sets_keep_their_training_costs(name):
    """quad_att_env.tuned.TASK_TUNED: the recorded training cost of each tuned set (a golden
    value of this code, recorded by the headroom run)."""
    task = H.task_of(SPECS[name], H.TRAIN)
    got = task.evaluate(tuned.task_tuned_gains(name))[0]
    assert got == pytest.approx(tuned.TASK_TUNED_COST[name], rel=1e-12)


def test_tuned_set_of_an_unknown_task_is_refused():
    with pytest.raises(ValueError, match="no tuned set for task 'nope'"):
        tuned.task_tuned_gains("nope")


def _committed(root):
    d = root / "docs" / "headroom"
    rows = list(csv.DictReader(open(d / "headroom.csv")))
    return d, rows


def test_committed_table_recomputes_from_headroom_csv(root):
    """docs/headroom/README.md's medians and ranges recompute from its headroom.csv."""
    d, rows = _committed(root)
    text = (d / "README.md").read_text()
    for name in ("paper-step-limited", "robust", "realistic"):
        r = [x for x in rows if x["task"] == name]
        assert len(r) == 20
        c0 = np.array([float(x["tuned_cost"]) for x in r])
        c1 = np.array([float(x["oracle_cost"]) for x in r])
        assert np.all(c1 <= c0)
        rel = 100 * (c0 - c1) / c0
        line = next(ln for ln in text.splitlines() if ln.startswith(f"| {name} |"))
        assert f"{np.median(rel):.1f} % [{rel.min():.1f}, {rel.max():.1f}]" in line
        assert f"| {np.median(c0):.5g} | {np.median(c1):.5g} |" in line


def test_committed_tuned_costs_recompute_from_the_tuned_sets(root):
    """The committed per-seed tuned costs are those of TASK_TUNED's sets (two seeds a task),
    and tuned.json's gains are TASK_TUNED's."""
    d, rows = _committed(root)
    saved = json.loads((d / "tuned.json").read_text())["tuned"]
    for name in ("paper-step-limited", "robust", "realistic"):
        np.testing.assert_array_equal(list(saved[name]["gains"].values()),
                                      tuned.task_tuned_gains(name))
        task = H.task_of(SPECS[name], (0,))
        for x in [x for x in rows if x["task"] == name][:2]:
            c = task.evaluate(tuned.task_tuned_gains(name), seeds=(int(x["seed"]),))[0]
            assert c == float(x["tuned_cost"])


def test_committed_bounds_table_matches_tuned_json(root):
    d, _ = _committed(root)
    saved = json.loads((d / "tuned.json").read_text())["tuned"]
    text = (d / "README.md").read_text()
    for name, t in saved.items():
        b = H.bounds_report(np.array(t["unit"]), list(t["gains"]))
        assert b == t["at_bounds"]
        assert re.search(rf"^\| {re.escape(name)} \| {b['n']} \|", text, re.M)


def test_cli_quick_run_writes_its_files(tmp_path):
    from experiments.cli import main

    assert main(["headroom", "--quick", "--tasks", "paper-step-limited", "--out",
                 str(tmp_path)]) == 0
    rows = list(csv.DictReader(open(tmp_path / "headroom.csv")))
    assert [int(r["seed"]) for r in rows] == list(H.HELD_OUT[:4])
    assert "quadatt headroom --out" in (tmp_path / "README.md").read_text()
    assert main(["headroom", "--tasks", "nope", "--out", str(tmp_path)]) == 2
