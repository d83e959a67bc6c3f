"""Lockstep groups (experiments/leaderboard/lockstep.py): several runs of sequential optimizers
stepped together, their asks priced in one kernel call, store exactly what the per-cell path
stores; a raising run fails alone; serial, pool and Dask agree."""
from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

from experiments import leaderboard as L
from experiments.leaderboard import cell as cell_run
from experiments.leaderboard import lockstep as LS
from experiments.leaderboard import plan as P
from experiments.leaderboard import specs as T
from experiments.leaderboard import timemodel
from experiments.runtime.cluster import connect_dask
from experiments.runtime.executor import Deadline, Executor
from tests.experiments import fault_helpers as F

SEQUENTIAL = ["nelder-mead", "one-plus-one-es"]
RAISES = "tests.experiments.test_lockstep:raises_in_one_run"
RAISE_SEED = "QUADATT_TEST_LOCKSTEP_RAISE_SEED"


class _RaisesAtAsk5:
    """The (1+1)-ES (one point per ask), whose 5th ask raises in the run whose optimizer seed
    the environment variable RAISE_SEED names."""

    def __init__(self, dim, budget, seed):
        import optimizers

        self.inner = optimizers.make("one-plus-one-es", dim=dim, budget=budget, seed=seed)
        self.batch_size, self.seed, self.asks = 1, seed, 0

    def ask(self):
        self.asks += 1
        if self.asks == 5 and str(self.seed) == os.environ.get(RAISE_SEED):
            raise RuntimeError(f"raised at ask 5 of the run with seed {self.seed}")
        return self.inner.ask()

    def tell(self, U, costs):
        self.inner.tell(U, costs)


def raises_in_one_run(dim, budget, seed):
    """A plug-in factory (``module:attr``): :class:`_RaisesAtAsk5`."""
    return _RaisesAtAsk5(dim, budget, seed)


def _plan(opts, runs=3, budget=40):
    return L.build_plan("quick", tasks=["paper-step"], optimizers=opts, runs=runs, budget=budget)


@pytest.fixture(scope="module")
def per_cell(tmp_path_factory):
    """``(plan, rows)``: two sequential optimizers and random, 3 runs of budget 40 on the quick
    plan's paper-step (2 s horizon), run cell by cell (no lockstep)."""
    plan = _plan(SEQUENTIAL + ["random"])
    db = str(tmp_path_factory.mktemp("percell") / "p.db")
    res = L.run(plan, db, lockstep=False)
    assert (res.done, res.failed) == (9, 0)
    return plan, F.rows_of(db)


# ------------------------------------------------------------------------------------------------
# the rule and the objective split
# ------------------------------------------------------------------------------------------------
def test_the_rule_groups_one_point_asks_of_tasks_without_inertia_variants(monkeypatch):
    plan = L.build_plan("quick", tasks=["paper-step", "robust"],
                        optimizers=SEQUENTIAL + ["random", "cmaes"], runs=3, budget=20)
    step = plan.tasks[0]
    assert [LS.ask_episodes(o, step) for o in plan.optimizers] == [1, 1, 50, 11]
    jobs = LS.jobs(plan.cells)
    groups = [j for j in jobs if isinstance(j, LS.Group)]
    assert [(g.cells[0].optimizer, [c.run for c in g.cells]) for g in groups] == \
        [("nelder-mead", [0, 1, 2]), ("one-plus-one-es", [0, 1, 2])]
    assert all(c.task == step for g in groups for c in g.cells)    # robust: 4 variants, alone
    assert sorted(c.id for j in jobs for c in getattr(j, "cells", [j])) == \
        sorted(c.id for c in plan.cells)
    monkeypatch.setattr(LS, "GROUP_MAX", 2)                  # chunks of 2; a lone cell is a Cell
    nm = [c for c in plan.cells if c.optimizer == "nelder-mead" and c.task == step]
    assert LS.jobs(nm) == [LS.Group(tuple(nm[:2])), nm[2]]


def test_evaluate_together_equals_separate_calls():
    spec = T.get_spec("paper-step").with_horizon(1.0)
    objs = [T.Objective(spec, T.train_scenarios(spec, 0, r)) for r in range(3)]
    alone = [T.Objective(spec, T.train_scenarios(spec, 0, r)) for r in range(3)]
    rng = np.random.default_rng(1)
    gains = [objs[0].from_unit(rng.random((k, objs[0].space.dim))) for k in (1, 3, 2)]
    together = T.evaluate_together(objs, gains)
    for o, a, g, c in zip(objs, alone, gains, together, strict=True):
        assert np.array_equal(c, a(g)) and c.shape == (len(g),)     # bit for bit
        assert o.episodes == a.episodes == len(g)
    robust = T.get_spec("robust").with_horizon(1.0)
    with pytest.raises(ValueError, match="inertia variants"):
        T.evaluate_together([T.Objective(robust, T.train_scenarios(robust, 0, 0))], gains[:1])


def test_the_time_model_prices_groups_in_lanes_and_lone_one_point_asks_one_at_a_time():
    plan = _plan(SEQUENTIAL + ["random"], runs=3, budget=100)
    h = plan.tasks[0].hash
    m = timemodel.TimeModel({h: 1.0}, {o: 0.0 for o in plan.optimizers}, {h: 3.0})
    held = P.HELDOUT_SCORES * 32
    nm = [c for c in plan.cells if c.optimizer == "nelder-mead"]
    assert m.cell_s(nm[0]) == 100 * 1.0 + held                        # grouped: in lanes
    off = timemodel.TimeModel(m.episode_s, m.overhead_s, m.single_s, lockstep=False)
    assert off.cell_s(nm[0]) == 100 * 3.0 + held                      # alone: one at a time
    rnd = [c for c in plan.cells if c.optimizer == "random"][0]
    assert off.cell_s(rnd) == m.cell_s(rnd) == 100 * 1.0 + held        # 50 a batch: lanes
    assert sorted(m.jobs_s(plan.cells)) == sorted([3 * m.cell_s(nm[0])] * 2 + [m.cell_s(rnd)] * 3)
    assert sorted(off.jobs_s(plan.cells)) == sorted([off.cell_s(nm[0])] * 6
                                                    + [m.cell_s(rnd)] * 3)


# ------------------------------------------------------------------------------------------------
# grouped runs store what per-cell runs store
# ------------------------------------------------------------------------------------------------
def test_a_grouped_run_stores_the_per_cell_rows(per_cell, tmp_path):
    plan, rows = per_cell
    assert sum(isinstance(j, LS.Group) for j in LS.jobs(plan.cells)) == 2
    db = str(tmp_path / "g.db")
    res = L.run(plan, db)                                  # lockstep is the default
    assert (res.done, res.failed) == (9, 0)
    got = F.rows_of(db)
    assert got == rows                                     # every column but timing/provenance
    assert {r.evaluations for r in got.values()} == {40}
    assert all(r.wall_s > 0 for r in res.rows)


def test_grouping_through_the_pool_equals_the_per_cell_rows(per_cell, tmp_path):
    plan, rows = per_cell
    db = str(tmp_path / "pool.db")
    with Executor(workers=2) as ex:
        res = L.run(plan, db, executor=ex)
    assert (res.done, res.failed) == (9, 0) and F.rows_of(db) == rows


def test_grouping_on_dask_equals_the_per_cell_rows(per_cell, tmp_path):
    pytest.importorskip("dask.distributed")
    plan, rows = per_cell
    db = str(tmp_path / "dask.db")
    with Executor(client=connect_dask(local=1)) as ex:
        res = L.run(plan, db, executor=ex)
    assert (res.done, res.failed) == (9, 0) and F.rows_of(db) == rows


def test_plug_ins_run_alone():
    plan = _plan([RAISES, "nelder-mead"], runs=2, budget=20)
    assert LS.ask_episodes(RAISES, plan.tasks[0]) == 1 and LS.plugin(RAISES)
    assert [type(j).__name__ for j in LS.jobs(plan.cells)] == ["Cell", "Cell", "Group"]


def test_a_raising_run_fails_its_cell_and_the_others_of_its_group_go_on(monkeypatch, tmp_path):
    plan = _plan([RAISES], runs=3, budget=30)
    bad = plan.cells[1]
    monkeypatch.setenv(RAISE_SEED, str(bad.optimizer_seed))
    monkeypatch.setattr(LS, "plugin", lambda name: False)     # grouped as a built-in would be
    (group,) = LS.jobs(plan.cells)
    assert isinstance(group, LS.Group) and len(group.cells) == 3
    dbs = {}
    for lockstep in (False, True):
        dbs[lockstep] = str(tmp_path / f"{lockstep}.db")
        res = L.run(plan, dbs[lockstep], lockstep=lockstep)
        assert (res.done, res.failed) == (2, 1)
    per, grp = F.rows_of(dbs[False]), F.rows_of(dbs[True])
    assert grp[bad.id].status == "failed"
    assert grp[bad.id].error.splitlines()[0] == per[bad.id].error.splitlines()[0]
    assert "raised at ask 5 of the run with seed" in grp[bad.id].error
    assert {k: dataclasses.replace(r, error=None) for k, r in grp.items()} == \
        {k: dataclasses.replace(r, error=None) for k, r in per.items()}
    assert all(grp[c.id].status == "done" for c in plan.cells if c is not bad)


def test_a_group_given_up_on_is_rerun_cell_by_cell(monkeypatch):
    plan = _plan(["nelder-mead"], runs=2, budget=20)
    calls, run_cell = [], cell_run.run_cell

    def group_times_out(job):               # the group's job (the only one) never returns
        calls.append(job)
        raise Deadline()

    def counted(cell):
        calls.append(cell)
        return run_cell(cell)

    monkeypatch.setattr(LS, "run_group", group_times_out)
    monkeypatch.setattr(cell_run, "run_cell", counted)
    ex = Executor()
    out = dict((c.id, r) for c, r in LS.run_cells(plan.cells, ex, time_limit=30.0))
    assert calls == [LS.Group(tuple(plan.cells)), *plan.cells]
    assert {r["status"] for r in out.values()} == {"done"} and set(out) == \
        {c.id for c in plan.cells}
    assert any("given up (timed out after 60 s)" in e and "rerun one by one" in e
               for e in ex.events)
