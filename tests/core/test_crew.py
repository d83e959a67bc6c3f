"""The kernel's helper threads (quad_att_env.crew): every helper and the caller run the job,
errors reach the caller, a busy crew leaves a call to its own thread with the same numbers."""
import threading
import time

import numpy as np
import pytest
from numba import njit

from quad_att_env import SimConfig, Simulator, paper_gains
from quad_att_env import crew as C
from quad_att_env import kernel as K
from quad_att_env.env.compiled import ticket


def test_every_helper_and_the_caller_run_the_job_once():
    c = C.Crew(3)
    seen, lock = [], threading.Lock()

    def job():
        with lock:
            seen.append(threading.get_ident())

    for _ in range(20):
        seen.clear()
        c.run(job)
        assert len(seen) == 4 and len(set(seen)) == 4 and threading.get_ident() in seen


def test_a_helper_error_reaches_the_caller_and_the_crew_goes_on():
    c = C.Crew(2)

    def job():
        if threading.current_thread().name.startswith("quad-kernel"):
            raise ValueError("helper failed")

    with pytest.raises(ValueError, match="helper failed"):
        c.run(job)
    count = []
    c.run(lambda: count.append(1))
    assert len(count) == 3


def test_the_callers_error_waits_for_the_helpers():
    c = C.Crew(1)
    done = []

    def job():
        if threading.current_thread().name.startswith("quad-kernel"):
            time.sleep(0.05)
            done.append(True)
        else:
            raise KeyError("caller failed")

    with pytest.raises(KeyError, match="caller failed"):
        c.run(job)
    assert done == [True]  # run returned only after the helper had finished


def test_one_call_at_a_time_and_a_busy_crew_leaves_the_call_to_its_thread():
    """While another call holds the process's crew, crew.advance runs all its chunks on the
    calling thread: the numbers of the sequential kernel."""
    c = C.crew(1)
    assert c is C.crew(1) and c.claim()
    try:
        assert not c.claim()
        sim = Simulator(SimConfig(horizon=0.3))
        rng = np.random.default_rng(5)
        g0 = np.asarray(paper_gains(sim.config.controller), float)
        gains = g0[None] * rng.uniform(0.8, 1.2, (12, g0.size))
        a, b = sim.reset_batch(gains, list(range(12))), sim.reset_batch(gains, list(range(12)))
        C.advance(a.batch(sim.ref, sim.cfg, sim.icfg), sim.config.n_steps, 4, 2)
        K.advance_sequential(b.batch(sim.ref, sim.cfg, sim.icfg), sim.config.n_steps)
        for f in ("x", "uh", "acc", "k", "status"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    finally:
        c.release()
    assert c.claim()
    c.release()


@njit(nogil=True)
def _take_all(counter, owner, who):
    """Take tickets of ``counter`` until they reach owner's size, marking each as ``who``'s."""
    while True:
        i = ticket(counter)
        if i >= owner.shape[0]:
            return
        owner[i] = who[0] if owner[i] == -1 else -2  # -2: handed out twice


def test_tickets_go_one_to_a_thread():
    """Two threads (on_threads: the caller and a helper), meeting at a barrier first, take
    10^6 tickets of one counter without the GIL: each value is taken once, both threads take
    some, and each takes one past the end."""
    owner = np.full(1_000_000, -1, dtype=np.int64)
    counter = np.zeros(1, dtype=np.int64)
    meet = threading.Barrier(2, timeout=60)

    def job():
        meet.wait()
        helper = threading.current_thread().name.startswith("quad-kernel")
        _take_all(counter, owner, np.array([int(helper)]))

    C.on_threads(job, 2)
    assert (owner >= 0).all()  # none left, none handed out twice (-2)
    assert sorted(np.unique(owner)) == [0, 1]
    assert counter[0] == owner.size + 2
