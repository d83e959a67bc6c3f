"""The leaderboard tasks as IOH problems: an ioh-style algorithm runs one through IOH's own
Analyzer logger; costs equal the leaderboard objective's; the log is IOHanalyzer data."""
from __future__ import annotations

import glob
import json

import numpy as np
import pytest

ioh = pytest.importorskip("ioh")

from experiments.leaderboard import specs as T  # noqa: E402
from experiments.leaderboard.ioh import attach_analyzer, function_id, task_problem  # noqa: E402


def random_search(func, budget, rng):
    """The random search of ioh's documentation (seeded Generator instead of np.random)."""
    for _ in range(budget):
        func(rng.uniform(func.bounds.lb, func.bounds.ub))


def test_ioh_random_search_on_paper_step_is_logged_by_the_analyzer(tmp_path):
    p = task_problem("paper-step", run=2, plan_seed=0, horizon=0.3)
    assert isinstance(p, ioh.problem.RealSingleObjective)
    assert p.meta_data.n_variables == 12 and p.meta_data.instance == 3
    assert p.meta_data.problem_id == function_id(p.spec)
    assert np.all(p.bounds.lb == 0) and np.all(p.bounds.ub == 1)
    log = attach_analyzer(p, tmp_path, "ioh-docs-random-search")
    random_search(p, 10, np.random.default_rng(0))
    rng = np.random.default_rng(0)                     # the same draws, again
    X = np.array([rng.uniform(p.bounds.lb, p.bounds.ub) for _ in range(10)])
    assert p.state.evaluations == 10
    best_y, best_x = p.state.current_best.y, np.array(p.state.current_best.x)
    p.reset()
    log.close()
    # the leaderboard's own objective on the run's training scenarios, independently
    obj = T.Objective(p.spec, T.train_scenarios(p.spec, 0, 2))
    costs = obj(obj.from_unit(np.array(X)))
    assert best_y == costs.min()
    held = T.Objective(p.spec, T.heldout_scenarios(p.spec, 0))
    assert p.heldout(best_x) == held(held.from_unit(best_x[None]))[0]
    # what the Analyzer wrote
    (js,) = glob.glob(str(tmp_path / "ioh_data" / "IOHprofiler_f*_quadatt-paper-step.json"))
    meta = json.load(open(js))
    (run,) = meta["scenarios"][0]["runs"]
    assert run["evals"] == 10 and run["best"]["y"] == best_y and run["instance"] == 3
    attrs = {k: v for d in meta["experiment_attributes"] for k, v in d.items()}
    assert attrs["task"] == "paper-step" and attrs["horizon"] == "0.3"
    assert attrs["train_seeds"] == " ".join(map(str, T.train_scenarios(p.spec, 0, 2).gusts))
    dat = glob.glob(str(tmp_path / "ioh_data" / "data_f*" / "*DIM12.dat"))
    rows = [ln.split() for ln in open(dat[0]).read().splitlines()[1:]]
    assert int(rows[0][0]) == 1 and int(rows[-1][0]) == 10
    # and it is IOHanalyzer data: an independent reader loads it
    iohinspector = pytest.importorskip("iohinspector")
    dm = iohinspector.DataManager()
    dm.add_folder(str(tmp_path / "ioh_data"))
    assert dm.overview["evals"].to_list() == [10]
    assert dm.overview["best_y"].to_list() == [best_y]


def test_gains_coordinates_and_bad_input():
    p = task_problem("paper-step", horizon=0.2, coordinates="gains")
    obj = T.Objective(p.spec, T.train_scenarios(p.spec, 0, 0))
    g = obj.paper_gains()
    assert p(g) == obj(g[None])[0]
    assert np.allclose(p.bounds.lb, obj.space.lower) and np.allclose(p.bounds.ub, obj.space.upper)
    for kw, msg in ((dict(task="nope"), "unknown task 'nope'"),
                    (dict(task="robust", run=-1), "run must be an int >= 0"),
                    (dict(task="robust", coordinates="x"), "coordinates must be"),
                    (dict(task="robust", horizon=0), "horizon must be a number > 0")):
        with pytest.raises(ValueError, match=msg):
            task_problem(**kw)
