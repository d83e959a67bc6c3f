"""A real Dask cluster: ``dask scheduler`` and ``dask worker`` processes on loopback (random free
ports), started and stopped by pid in a fixture. The plan through ``--dask tcp://...`` equals
the serial run; a worker killed -9 while it runs a cell: Dask's retry reruns it elsewhere and
the store still equals the serial one; a hanging cell is cancelled at its time limit, its
worker retired, and the plan completes. Every process a test starts is gone when it ends."""
from __future__ import annotations

import os
import signal
import threading

import pytest

from experiments import leaderboard as L
from experiments.cli import main
from experiments.runtime.executor import ATTEMPTS, Executor, _executing
from tests.experiments import fault_helpers as F
from tests.experiments.lb_helpers import table

pytest.importorskip("dask.distributed")

pytestmark = pytest.mark.usefixtures("plugins")
START_S = 300   # a cold scheduler and workers on a loaded 2-core machine


def test_the_plan_on_a_real_cluster_equals_the_serial_run(small_serial, dask_cluster, tmp_path,
                                                          capsys):
    plan, serial = small_serial
    cluster = dask_cluster(workers=2)
    with cluster.client(2, START_S) as c:
        pids = cluster.worker_pids(c)
    assert len(pids) == 2 and set(pids.values()) <= set(cluster.pids)
    db = str(tmp_path / "dask.db")
    assert main(["leaderboard", "--plan", "quick", "--tasks", "paper-step", "--optimizers",
                 "random", "fault-slow", "--runs", "2", "--budget", "30", "--quiet",
                 "--dask", cluster.address, "--preload", F.MODULE, "--store", db,
                 "--out", str(tmp_path / "o")]) == 0, cluster.log_text()
    out = capsys.readouterr().out
    assert f"running on Dask, 2 worker(s) on the scheduler {cluster.address}" in out
    assert F.rows_of(db) == serial
    hosts = {h for (h,) in table(db, "SELECT DISTINCT host FROM runs")}
    assert len(hosts) == 1                     # every cell ran (on a worker of this machine)
    assert cluster.stop() == [] and not any(F.alive(p) for p in cluster.pids)


def _kill_a_worker_running(cluster, optimizer_of, stop, killed):
    """Watcher thread: SIGKILL the worker executing a fault-slow cell for < 2 s (it sleeps 3 s
    at its first ask, so it is mid-cell)."""
    with cluster.client(1, START_S) as c:
        while not killed and not stop.wait(0.05):
            for key, (addr, secs) in c.run_on_scheduler(_executing).items():
                if optimizer_of.get(key) == "fault-slow" and secs < 2.0:
                    pid = cluster.worker_pids(c)[addr]
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    break


def test_a_dask_worker_killed_mid_cell_its_cell_is_retried_the_store_equals_serial(
        small_serial, dask_cluster, tmp_path):
    plan, serial = small_serial
    cluster = dask_cluster(workers=2)
    cluster.client(2, START_S).close()
    optimizer_of = {f"cell-{c.id}": c.optimizer for c in plan.cells}
    killed, stop = [], threading.Event()
    db = str(tmp_path / "killed.db")
    with Executor.dask(cluster.address, preload=[F.MODULE]) as ex:
        assert ex.client.run_on_scheduler(_allowed_failures) == ATTEMPTS - 1
        watcher = threading.Thread(target=_kill_a_worker_running,
                                   args=(cluster, optimizer_of, stop, killed), daemon=True)
        watcher.start()
        try:
            res = L.run(plan, db, ex)
        finally:
            stop.set()
            watcher.join(60)
        assert killed, "no fault-slow cell was seen executing"
        assert F.wait_for(lambda: not F.alive(killed[0]), 30, "the killed worker to be gone")
        assert len(ex.client.scheduler_info()["workers"]) == 1
    assert (res.done, res.failed, res.ran) == (4, 0, 4)
    assert F.rows_of(db) == serial
    assert table(db, "SELECT COUNT(*), COUNT(DISTINCT cell_id) FROM runs") == [(4, 4)]
    assert cluster.stop() == []


def test_a_hanging_cell_on_dask_times_out_and_the_plan_completes(dask_cluster, tmp_path,
                                                                 capsys):
    cluster = dask_cluster(workers=2)
    with cluster.client(2, START_S) as c:
        before = cluster.worker_pids(c)
    db = str(tmp_path / "hang.db")
    assert main(["leaderboard", "--plan", "quick", "--tasks", "paper-step", "--optimizers",
                 "random", "fault-hang", "--runs", "1", "--budget", "20", "--quiet",
                 "--dask", cluster.address, "--preload", F.MODULE, "--cell-timeout", "20",
                 "--store", db, "--out", str(tmp_path / "o")]) == 0, cluster.log_text()
    rows = dict(table(db, "SELECT optimizer, status || ': ' || COALESCE(error, '') FROM runs"))
    assert rows == {"random": "done: ", "fault-hang": "failed: timed out after 20 s"}
    out = capsys.readouterr().out
    assert "timed out after 20 s: cancelled, worker tcp://127.0.0.1:" in out
    # the hung worker (no nanny) was retired: its process ends, the other one stays
    with cluster.client(1, START_S) as c:
        left = F.wait_for(lambda: len(cluster.worker_pids(c)) == 1 and cluster.worker_pids(c),
                          120, "one worker to be left")
    gone = set(before.values()) - set(left.values())
    assert len(gone) == 1
    F.wait_for(lambda: not any(F.alive(p) for p in gone), 120, "the retired worker to exit")
    assert cluster.stop() == []


def _allowed_failures(dask_scheduler=None):
    return dask_scheduler.allowed_failures


def test_a_cell_that_kills_every_dask_worker_is_stored_failed_after_allowed_failures(
        dask_cluster, tmp_path):
    cluster = dask_cluster(workers=2, nanny=True)       # nannies restart the killed workers
    with cluster.client(2, START_S) as c:
        default = c.run_on_scheduler(_allowed_failures)
    db = str(tmp_path / "kw.db")
    plan = F.small_plan("random", "fault-kill", runs=1, budget=20)
    with Executor.dask(cluster.address, preload=[F.MODULE], attempts=2) as ex:
        assert ex.client.run_on_scheduler(_allowed_failures) == 1
        res = L.run(plan, db, ex)
    with cluster.client(1, START_S) as c:                # ours was restored at close
        assert c.run_on_scheduler(_allowed_failures) == default
    assert (res.done, res.failed, res.missing) == (1, 1, 0)
    rows = dict(table(db, "SELECT optimizer, status || ': ' || COALESCE(error, '') FROM runs"))
    assert rows == {"random": "done: ", "fault-kill": "failed: worker died (Dask KilledWorker) "
                                                     "2 times running this cell"}
    assert cluster.stop() == []
