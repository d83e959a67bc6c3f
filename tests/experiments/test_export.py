"""The IOHprofiler export read back by an independent reader (iohinspector): every stored
run's best-so-far history, final and held-out costs, and evaluate-agent policies."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

iohinspector = pytest.importorskip("iohinspector")

from experiments.leaderboard import agents, plan  # noqa: E402
from experiments.leaderboard.cell import run_cell  # noqa: E402
from experiments.leaderboard.export import export_ioh  # noqa: E402
from experiments.leaderboard.ioh import function_id  # noqa: E402
from experiments.leaderboard.specs import TASKS, heldout_scenarios  # noqa: E402
from experiments.runtime.store import Store  # noqa: E402


class Centre:
    def predict(self, obs, deterministic=True):
        return np.zeros(12, dtype=np.float32), None


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    spec = TASKS["paper-step"].with_horizon(0.2)
    cells = plan.make_cells([spec], ["random", "cmaes"], runs=2, budget=12, seed=0)
    s = Store(str(tmp_path_factory.mktemp("exp") / "lb.db"))
    prov = {"version": "test", "git_commit": None, "git_dirty": 0}
    for c in cells:
        s.put_result(c, run_cell(c), prov)
    cost, n = agents.heldout_cost(Centre(), spec, 0, "gains")
    s.put_policy({"policy_id": "p1", "agent": "tests:Centre", "mode": "gains",
                  "task": spec.name, "task_hash": spec.hash,
                  "heldout_hash": heldout_scenarios(spec, 0).hash, "plan_seed": 0,
                  "seed": 0, "timesteps": 0, "train_steps": 0, "train_episodes": 0,
                  "heldout_cost": cost, "heldout_episodes": n, "version": "test",
                  "status": "done"})
    s.put_policy({"policy_id": "p2", "agent": "tests:Broken", "mode": "gains",
                  "task": spec.name, "task_hash": spec.hash, "status": "failed",
                  "error": "boom"})
    return s, spec


def test_export_round_trips_through_iohinspector(store, tmp_path):
    s, spec = store
    rows, pols = s.runs(), s.policies()
    res = export_ioh(rows, tmp_path, pols)
    assert res["runs"] == 4 and res["policies"] == 1
    assert res["skipped"] == ["policy tests:Broken on paper-step: failed"]
    dm = iohinspector.DataManager()
    dm.add_folder(str(tmp_path))
    ov = dm.overview
    fid, hid = function_id(spec), function_id(spec, heldout=True)
    assert set(ov["function_id"].to_list()) == {fid, hid}
    assert set(ov["algorithm_name"].to_list()) == {"random", "cmaes", "agent:tests:Centre:gains"}
    data = dm.load(monotonic=False, include_meta_data=True)
    for r in rows:
        trace = data.filter((data["algorithm_name"] == r.optimizer)
                            & (data["function_id"] == fid) & (data["instance"] == r.run + 1))
        got = list(zip(trace["evaluations"].to_list(), trace["raw_y"].to_list()))
        assert got == [(n, y) for n, y in r.history]               # exactly the store's
        meta = ov.filter((ov["algorithm_name"] == r.optimizer) & (ov["function_id"] == fid)
                         & (ov["instance"] == r.run + 1))
        assert meta["best_y"].to_list() == [r.final_cost]
        assert meta["evals"].to_list() == [r.budget]
        held = ov.filter((ov["algorithm_name"] == r.optimizer) & (ov["function_id"] == hid)
                         & (ov["instance"] == r.run + 1))
        assert held["best_y"].to_list() == [r.heldout_cost]
    (pol,) = [p for p in pols if p.status == "done"]
    agent = ov.filter(ov["algorithm_name"] == "agent:tests:Centre:gains")
    assert agent["function_id"].to_list() == [hid]
    assert agent["best_y"].to_list() == [pol.heldout_cost]
    assert ov["horizon"].unique().to_list() == [0.2]                 # task attributes too


def test_runs_carry_their_scenarios_and_a_policy_on_another_bank_is_skipped(store, tmp_path):
    import json
    import pathlib

    s, spec = store
    rows = s.runs()
    other = dataclasses.replace(s.policies()[0], status="done", heldout_hash="0" * 16,
                                heldout_cost=1.0, policy_id="p3")
    res = export_ioh(rows, tmp_path, [other])
    assert res["policies"] == 0 and "scored on held-out bank 0000000000000000" in \
        res["skipped"][0]
    js = json.loads(next(pathlib.Path(tmp_path, "random").glob(
        f"IOHprofiler_f{function_id(spec)}_*.json")).read_text())
    runs = js["scenarios"][0]["runs"]
    by_run = {r.run: r for r in rows if r.optimizer == "random"}
    for run in runs:
        r = by_run[int(run["run"])]
        assert run["train_seeds"] == r.train_seeds and run["cell_id"] == r.cell_id
        assert run["heldout_curve"] == r.heldout_curve
        assert run["heldout_cost"] == r.heldout_cost
    assert js["task_spec"] == spec.to_json()
    assert set(js["run_attributes"]) <= set(runs[0])
