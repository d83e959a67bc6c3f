"""The pipeline's library parts: the executor, the store's blocks and hashes, the time model,
``--dry-run``, and the paper's jobs going through the one executor."""
from __future__ import annotations

import os
import re

import pytest

from experiments.cli import main
from experiments.leaderboard import lockstep as L
from experiments.leaderboard import plan, timemodel
from experiments.leaderboard import specs as T
from experiments.leaderboard.cell import run_cell
from experiments.runtime import store
from experiments.runtime.executor import Executor
from tests.experiments.lb_helpers import pid_and_square, table


# ------------------------------------------------------------------------------------------------
# executor
# ------------------------------------------------------------------------------------------------
def test_serial_executor_runs_in_order_here_and_refuses_bad_workers():
    ex = Executor()
    assert ex.kind == "serial" and ex.workers == 1
    out = list(ex.map_unordered(pid_and_square, [3, 1, 2]))
    assert out == [(3, (os.getpid(), 9)), (1, (os.getpid(), 1)), (2, (os.getpid(), 4))]
    assert list(ex.map_unordered(pid_and_square, [])) == []
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match=re.escape(f"got {bad!r}")):
            Executor(bad)


def test_pool_executor_yields_every_job_once_and_is_reused_until_closed():
    with Executor(2) as ex:
        assert ex.kind == "pool"
        first = dict(ex.map_unordered(pid_and_square, range(6)))
        pool = ex._pool
        second = dict(ex.map_unordered(pid_and_square, range(6, 9)))
        assert ex._pool is pool                      # one pool for every map of a run
    assert ex._pool is None
    both = {**first, **second}
    assert sorted(both) == list(range(9)) and all(v[1] == k * k for k, v in both.items())
    pids = {v[0] for v in both.values()}
    assert 1 <= len(pids) <= 2 and os.getpid() not in pids


def test_dask_unreachable_is_a_value_error_naming_the_address():
    pytest.importorskip("dask.distributed")
    with pytest.raises(ValueError, match="tcp://127.0.0.1:9"):
        Executor.dask("tcp://127.0.0.1:9", timeout=0.5)


# ------------------------------------------------------------------------------------------------
# store
# ------------------------------------------------------------------------------------------------
def test_store_holds_the_paper_blocks(tmp_path):
    db = str(tmp_path / "b.db")
    s = store.Store(db)
    try:
        assert s.block_stats() == (0, 0.0) and s.get_block("k1") is None
        s.put_block("k1", "case3", "printed", {"n_seeds": 3}, {"x": [1.5, None]}, 2.5)
        s.put_block("k2", "case2", "sign", {"n_seeds": 1}, {"y": 1}, 1.0)
        assert s.get_block("k1") == {"x": [1.5, None]}
        assert s.block_stats() == (2, 3.5)
        s.put_block("k1", "case3", "printed", {"n_seeds": 3}, {"x": [2.0]}, 4.0)  # replaced
        assert s.block_stats() == (2, 5.0) and s.get_block("k1") == {"x": [2.0]}
    finally:
        s.close()
    assert table(db, "SELECT key, cas, setting FROM paper_evals ORDER BY key") == [
        ("k1", "case3", "printed"), ("k2", "case2", "sign")]


def test_scenario_hash_keeps_the_stored_values():
    # golden: the heldout_hash values the previous code (report.heldout_hash) wrote into the
    # refs of the quick plan's store; existing stores stay valid only if these do not move
    step = T.heldout_scenarios(T.get_spec("paper-step").with_horizon(2.0), 0)
    robust = T.heldout_scenarios(T.get_spec("robust").with_horizon(2.0), 0)
    assert step.hash == T.digest(step.to_json()) == "b01132f6a20e7c37"
    assert robust.hash == "21453869488cf3de"
    assert T.heldout_scenarios(T.get_spec("paper-step"), 1).hash != step.hash


def test_put_result_stores_the_cell_identity_beside_the_result(tmp_path):
    p = plan.build_plan("quick", tasks=["paper-step"], optimizers=["random"], runs=1, budget=4)
    cell = p.cells[0]
    res = run_cell(cell)
    s = store.Store(str(tmp_path / "r.db"))
    try:
        s.put_result(cell, res, {"version": "v", "git_commit": None, "git_dirty": 0})
        (row,) = s.runs()
    finally:
        s.close()
    assert row.cell_id == cell.id and row.heldout_hash == cell.heldout.hash
    assert row.train_seeds == list(cell.train.gusts) and row.budget == 4
    assert row.final_cost == res["final_cost"] and row.status == "done"
    assert row.version == cell.version      # the cell's version wins over the provenance's


# ------------------------------------------------------------------------------------------------
# time model and dry run
# ------------------------------------------------------------------------------------------------
def test_time_model_is_measured_once_and_says_what_it_does(monkeypatch):
    import quad_att_env

    spec = T.get_spec("paper-step").with_horizon(0.5)
    monkeypatch.setattr(timemodel, "_EPISODE_S", {})          # as in a fresh process
    lines = []
    m = timemodel.time_model([spec], ["random"], log=lines.append)
    assert lines[0].startswith("time model: loading the kernel") and "compiles" in lines[0]
    assert any("ms of CPU per episode" in line for line in lines)
    assert m.episode_s[spec.hash] > 0 and m.overhead_s["random"] >= 0

    def boom(*a, **k):
        raise AssertionError("measured twice")

    monkeypatch.setattr(quad_att_env, "make_task", boom)
    again = []
    assert timemodel.time_model([spec], ["random"], log=again.append) == m and again == []
    cell = plan.make_cells([spec], ["random"], 1, 50, 0)[0]
    over, call = m.overhead_s["random"], m.call_s[spec.hash]
    assert m.lane_s(spec, 8) == m.episode_s[spec.hash] + call / 8
    assert m.lane_s(spec, 128) == pytest.approx(m.lane_s(spec, 64))   # two full lane groups
    ask = L.ask_episodes("random", spec)
    assert m.cell_s(cell) == pytest.approx(50 * (m.lane_s(spec, ask) + over)
                                           + plan.HELDOUT_SCORES * 32 * m.lane_s(spec, 32))


def test_dry_run_prints_the_plan_its_estimate_and_cells_and_runs_nothing(tmp_path, capsys):
    db, out = tmp_path / "d.db", tmp_path / "o"
    assert main(["leaderboard", "--plan", "quick", "--dry-run", "--store", str(db),
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "plan 'quick', seed 0: 2 tasks x 4 optimizers x 3 runs = 24 cells" in text
    assert re.search(r"estimated \d+\.\d min on 2 worker", text)
    for task in ("paper-step", "robust"):
        for opt in ("random", "cmaes", "afoa", "de"):
            assert re.search(rf"{task}\s+{opt}\s+3 cells\s+~\d", text), (task, opt)
    assert "nothing was run or written" in text
    assert not db.exists() and os.listdir(out) == []


# ------------------------------------------------------------------------------------------------
# the paper: Case 2/3 blocks and Case 1 cells through the one executor
# ------------------------------------------------------------------------------------------------
def test_paper_jobs_go_through_the_executor(tmp_path, monkeypatch):
    from experiments.paper import cases as C
    from experiments.paper.run import run_paper

    cfg = C.PaperConfig(**{**C.CONFIGS["quick"].__dict__, "runs": 1, "budget": 4,
                           "horizon": 0.2, "seeds2": 1, "seeds3": 1, "amplitudes": (1.0,),
                           "uniform_limits": ()})
    monkeypatch.setattr(C, "settings", lambda cfg: [C.Setting("printed", "as printed")])
    monkeypatch.setattr(C, "case1_optimizers", lambda: (["afoa"], []))
    seen = []
    real = Executor.map_unordered

    def spy(self, fn, jobs, key=None, **kw):
        jobs = list(jobs)
        seen.append((fn.__name__, len(jobs)))
        return real(self, fn, jobs, key, **kw)

    monkeypatch.setattr(Executor, "map_unordered", spy)
    db = str(tmp_path / "p.db")
    lines = []
    res = run_paper(cfg, db, Executor(), log=lines.append)
    assert seen == [("ref_cost", 2), ("run_block", 2), ("run_job", 1)]
    assert (res.blocks_run, res.cells_run) == (2, 1) and res.estimate_s > 0
    assert table(db, "SELECT cas FROM paper_evals ORDER BY cas") == [("case2",), ("case3",)]
    assert table(db, "SELECT optimizer, status FROM runs") == [("afoa", "done")]
    assert set(res.refs["main"]) == {"heldout", "train"} and set(res.refs["main"]["train"]) == {0}
    seen.clear()
    again = run_paper(cfg, db, Executor())              # everything is stored
    assert seen == [] and again.refs == res.refs           # nothing submitted


def test_an_ask_cost_that_grows_with_the_history_is_priced_by_its_growth():
    import optimizers

    # marks of a run whose n-th evaluation costs 5e-3 + 1.5e-5 n seconds (TPE's shape at dim 12)
    def t(n):
        return sum(5e-3 + 1.5e-5 * i for i in range(1, n + 1))

    a, b = timemodel._growth([(n, t(n)) for n in range(0, timemodel.PROBE_EVALS_GROWING + 1, 8)])
    assert a == pytest.approx(5e-3, rel=0.02) and b == pytest.approx(1.5e-5, rel=0.02)
    assert timemodel._growth([(n, 1e-3 * n) for n in range(0, 257, 8)]) == pytest.approx((1e-3, 0))
    # a cost growing faster than a line: never a negative intercept
    a3, b3 = timemodel._growth([(n, 1e-6 * n ** 3) for n in range(0, 257, 8)])
    assert a3 >= 0 and b3 > 0
    spec = T.get_spec("paper-step")
    m = timemodel.TimeModel({spec.hash: 0.0}, {"grows": (a, b), "flat": 1e-3})
    assert m.run_s(spec, "grows", 2000) == pytest.approx(t(2000), rel=0.02)
    assert m.run_s(spec, "flat", 2000) == pytest.approx(2.0 + plan.HELDOUT_SCORES * 0)
    assert not optimizers.make("cmaes", dim=3, budget=10, seed=0).ask_cost_grows
    if "optuna:tpe" in optimizers.available():
        assert optimizers.make("optuna:tpe", dim=3, budget=10, seed=0).ask_cost_grows


def test_the_probe_fits_the_growth_only_of_an_optimizer_that_declares_it(monkeypatch):
    # the probe's runs replaced by marks of a known clock (no timing in a test)
    grown = [(n, sum(5e-3 + 1.5e-5 * i for i in range(1, n + 1))) for n in range(0, 257, 8)]
    calls = []

    def fake_run(name, dim, budget):
        calls.append(budget)
        return grown[: budget // 8 + 1], name == "grows"

    monkeypatch.setattr(timemodel, "_timed_run", fake_run)
    a, b = timemodel.probe_overhead("grows")
    assert b == pytest.approx(1.5e-5, rel=0.02) and calls == [timemodel.PROBE_WARMUP,
                                                                timemodel.PROBE_EVALS_GROWING]
    calls.clear()
    flat = timemodel.probe_overhead("flat")
    assert calls == [timemodel.PROBE_WARMUP, timemodel.PROBE_EVALS]
    assert flat == pytest.approx(grown[8][1] / 64)    # the mean over its 64 evaluations
