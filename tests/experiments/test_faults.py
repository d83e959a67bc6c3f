"""Faults a night run meets, on the local pool and serially: a worker killed -9 while it runs a
cell, a cell that kills every worker it runs on, a cell that hangs, a cell that runs out of
memory. The plan completes, every cell is stored once, and the store equals the serial run's.
(The store's own faults: test_faults_store.py; a real Dask cluster: test_faults_dask.py.)"""
from __future__ import annotations

import os
import re
import signal
import threading

import pytest

from experiments import leaderboard as L
from experiments.cli import main
from experiments.leaderboard.lockstep import run_cells
from experiments.runtime.executor import Executor, Fault, JobFailed
from tests.experiments import fault_helpers as F
from tests.experiments.lb_helpers import table

PRELOAD = [F.MODULE]
pytestmark = pytest.mark.usefixtures("plugins")


@pytest.fixture(autouse=True)
def no_worker_left():
    """Every pool worker a test starts is gone when it ends (checked by pid)."""
    assert F.spawned_children() == [], "a pool worker of an earlier test is alive"
    yield
    F.wait_for(lambda: F.spawned_children() == [], 30, "the pool workers to end")


# ------------------------------------------------------------------------------------------------
# the executor alone (plain jobs: no kernel)
# ------------------------------------------------------------------------------------------------
def test_a_job_that_kills_its_worker_is_rerun_then_given_up_and_the_others_finish():
    with Executor(2, attempts=2) as ex:
        got = dict(ex.map_unordered(F.die_on_3, range(6),
                                    on_fault=lambda job, fault: fault))
        assert {k: v for k, v in got.items() if k != 3} == {k: k * k for k in (0, 1, 2, 4, 5)}
        assert got[3] == Fault("died", "signal 9", 2, wall_s=got[3].wall_s)
        assert got[3].reason("cell") == "worker died (signal 9) 2 times running this cell"
        assert sum("died (signal 9) running job 3" in e for e in ex.events) == 2
        assert len(ex.worker_pids()) <= 2
        # without on_fault the given-up job raises, naming the fault; the pool is still usable
        with pytest.raises(JobFailed, match=r"worker died \(signal 9\) 2 times"):
            list(ex.map_unordered(F.die_on_3, [3]))
        assert dict(ex.map_unordered(F.die_on_3, [4])) == {4: 16}
        with pytest.raises(KeyError, match="job 7 raised"):   # fn's own exception: re-raised
            list(ex.map_unordered(F.raises, [7]))


def test_a_job_past_its_time_limit_has_its_worker_killed_and_replaced():
    with Executor(2) as ex:
        warm = dict(ex.map_unordered(F.sleep_then_pid, [0.0, 0.001]))   # workers started
        out = dict(ex.map_unordered(F.sleep_then_pid, [3600.0, 0.5],
                                    time_limit=lambda s: 2.0 if s > 100 else None,
                                    on_fault=lambda job, fault: fault))
        fault = out[3600.0]
        assert fault.kind == "timeout" and fault.reason() == "timed out after 2 s"
        assert 2.0 <= fault.wall_s < 60
        assert out[0.5] in warm.values()
        hung = set(warm.values()) - {out[0.5]}
        assert hung and not any(F.alive(p) for p in hung)       # killed and replaced
        assert len(ex.worker_pids()) == 1                        # refilled at the next job
        again = dict(ex.map_unordered(F.sleep_then_pid, [0.0, 0.01]))
        assert len(set(again.values()) - set(warm.values())) >= 1
    assert not any(F.alive(p) for p in list(warm.values()) + list(again.values()))


def test_bad_limits_are_refused():
    for bad in (0, -1, True):
        with pytest.raises(ValueError, match=re.escape(repr(bad))):
            list(Executor().map_unordered(F.sleep_then_pid, [0], time_limit=bad))
    for bad in (0, 1, 32, True):
        with pytest.raises(ValueError, match="memory_mb"):
            Executor(2, memory_mb=bad)
    with pytest.raises(ValueError, match="needs a local pool"):
        Executor(1, memory_mb=1000)
    with pytest.raises(ValueError, match="no_such_plugin_xyz"):
        Executor(2, preload=["no_such_plugin_xyz"])


# ------------------------------------------------------------------------------------------------
# leaderboard cells
# ------------------------------------------------------------------------------------------------
def test_pool_worker_killed_mid_cell_the_plan_completes_equal_to_serial(small_serial, tmp_path):
    plan, serial = small_serial
    db = str(tmp_path / "killed.db")
    killed, lines = [], []
    with Executor(2, preload=PRELOAD) as ex:
        def killer(stop):
            while not killed and not stop.wait(0.02):
                for pid, job, secs in ex.running():
                    if getattr(job, "optimizer", None) == "fault-slow" and 0.2 < secs < 2.5:
                        os.kill(pid, signal.SIGKILL)           # mid-cell: it sleeps 3 s
                        killed.append(pid)
                        break

        stop = threading.Event()
        watcher = threading.Thread(target=killer, args=(stop,), daemon=True)
        watcher.start()
        try:
            res = L.run(plan, db, ex, log=lines.append)
        finally:
            stop.set()
            watcher.join(10)
        assert killed, "no fault-slow cell was seen running"
        assert not F.alive(killed[0])
        assert any("died (signal 9)" in e and "rerun (attempt 1 of 3)" in e for e in ex.events)
    assert any(line.startswith("executor: a worker died (signal 9)") for line in lines)
    assert (res.done, res.failed, res.ran) == (4, 0, 4)
    assert F.rows_of(db) == serial
    assert table(db, "SELECT COUNT(*), COUNT(DISTINCT cell_id) FROM runs") == [(4, 4)]


def test_a_cell_that_kills_every_worker_is_stored_failed_with_its_reason(tmp_path, capsys):
    db = str(tmp_path / "kill.db")
    args = ["leaderboard", "--plan", "quick", "--tasks", "paper-step", "--optimizers",
            "random", "fault-kill", "--runs", "1", "--budget", "20", "--workers", "2",
            "--preload", F.MODULE, "--quiet", "--store", db, "--out", str(tmp_path / "o")]
    assert main(args) == 0
    st = dict(table(db, "SELECT optimizer, status FROM runs"))
    assert st == {"random": "done", "fault-kill": "failed"}
    (err,), = table(db, "SELECT error FROM runs WHERE optimizer='fault-kill'")
    assert err == "worker died (signal 9) 3 times running this cell"
    out = capsys.readouterr().out
    assert "1 done, 1 failed, 0 missing of 2 cells" in out
    assert out.count("executor: a worker died (signal 9)") == 3


def test_a_hanging_cell_times_out_its_worker_is_replaced_and_the_plan_completes(tmp_path):
    db = str(tmp_path / "hang.db")
    p = L.build_plan("quick", tasks=["paper-step"], optimizers=["random", "fault-hang"],
                     runs=1, budget=20)
    hung = set()
    with Executor(2, preload=PRELOAD) as ex:
        def progress(n, total, cell, result):
            hung.update(pid for pid, job, _ in ex.running()
                        if getattr(job, "optimizer", None) == "fault-hang")

        res = L.run(p, db, ex, progress=progress, cell_timeout=20)
        assert hung and not any(F.alive(pid) for pid in hung)
        assert any("timed out after 20 s: its worker was killed" in e for e in ex.events)
    assert (res.done, res.failed, res.missing) == (1, 1, 0)
    rows = table(db, "SELECT optimizer, status, error, wall_s FROM runs ORDER BY optimizer")
    for opt, status, err, wall in rows:
        if opt == "fault-hang":
            assert (status, err) == ("failed", "timed out after 20 s") and wall >= 20
        else:
            assert (status, err) == ("done", None)


def test_serial_time_limit_interrupts_a_hanging_cell():
    (cell,) = L.build_plan("quick", tasks=["paper-step"], optimizers=["fault-hang-here"],
                           runs=1, budget=10).cells
    ((c, res),) = run_cells([cell], Executor(), time_limit=2.0)
    assert c is cell and res["status"] == "failed"
    assert res["error"] == "timed out after 2 s" and 2.0 <= res["wall_s"] < 60
    assert signal.getsignal(signal.SIGALRM) is signal.SIG_DFL       # the handler restored


def test_a_cell_over_the_memory_limit_is_stored_out_of_memory(tmp_path, capsys):
    db = str(tmp_path / "mem.db")
    assert main(["leaderboard", "--plan", "quick", "--tasks", "paper-step", "--optimizers",
                 "random", "fault-alloc", "--runs", "1", "--budget", "20", "--workers", "2",
                 "--cell-memory", "4000", "--preload", F.MODULE, "--quiet", "--store", db,
                 "--out", str(tmp_path / "o")]) == 0
    st = dict(table(db, "SELECT optimizer, status FROM runs"))
    assert st == {"random": "done", "fault-alloc": "failed"}
    (err,), = table(db, "SELECT error FROM runs WHERE optimizer='fault-alloc'")
    assert err.startswith("out of memory (MemoryError: Unable to allocate 16.0 GiB")
    assert "4000 MiB each" in capsys.readouterr().out
