"""Fixtures of the fault tests: the serial store of a small plan (the reference every
executor's store must equal) and real Dask clusters, stopped by pid when the test ends."""
from __future__ import annotations

import pytest

from tests.experiments import fault_helpers as F


@pytest.fixture(scope="session")
def small_serial(tmp_path_factory):
    """``(plan, rows)``: random + fault-slow (random, slower in workers) on paper-step, 2 runs
    of budget 30, run serially here; rows by cell id without the volatile columns."""
    from experiments import leaderboard as L

    with F.plugins():
        plan = F.small_plan()
        db = str(tmp_path_factory.mktemp("serial") / "serial.db")
        res = L.run(plan, db)
    assert (res.done, res.failed) == (4, 0)
    return plan, F.rows_of(db)


@pytest.fixture
def plugins():
    """The misbehaving plug-ins registered here for one test (gone after it)."""
    with F.plugins():
        yield


@pytest.fixture(autouse=True)
def no_plugin_left():
    """No test of this folder leaves the fault plug-ins registered (a ``--preload`` run
    outside :func:`plugins` would): the optimizer tests run every registered name."""
    yield
    from optimizers import registry

    left = [n for n in F.PLUGINS if n in registry._REGISTRY]
    for n in left:
        registry._REGISTRY.pop(n)
    assert not left, f"plug-ins {left} were left registered"


@pytest.fixture
def dask_cluster(tmp_path):
    """``start(workers=2, nanny=False) -> Cluster``: a scheduler and workers as separate
    processes on 127.0.0.1 (random free ports); every process is stopped by pid at the end,
    also when the test fails."""
    pytest.importorskip("dask.distributed")
    started = []

    def start(workers: int = 2, nanny: bool = False) -> F.Cluster:
        d = tmp_path / f"cluster{len(started)}"
        d.mkdir()
        started.append(F.Cluster(d, workers, nanny))
        return started[-1]

    yield start
    for c in started:
        c.stop()
