"""Episode lanes (kernel ``_advance_lanes``) give exactly the numbers of one episode at a time.

The baseline is :func:`kernel.advance_sequential`, which runs every episode through
``_advance_one``: state, accumulators, step reached and status must match bit for bit, for every
configuration family the lanes handle (NFTSMC fast path with tanh and sign, the general pow
path, SMC, LADRC, LESO and ESO, RK4 and Euler, continuous, sampled and torque modes, torque
limits, every gust kind), with runs that lose control or diverge inside a group, with episodes
resumed in chunks, with groups split by different steps, over chunks on a thread pool, and
through ``run_traced`` (the same compiled entry point, recording).
"""
import numpy as np
import pytest

from quad_att_env import GustSpec, SimConfig, Simulator, crew, paper_gains
from quad_att_env import kernel as K
from quad_att_env.sim import n_chunks

FIELDS = ("x", "uh", "acc", "k", "status")

CONFIGS = {
    "default": {},
    "sign": dict(sig="sign"),
    "pow": dict(gamma=1.7, p=0.6),
    "smc": dict(controller="smc-leso"),
    "ladrc": dict(controller="ladrc"),
    "eso": dict(observer="eso"),
    "euler": dict(integrator="euler"),
    "sampled": dict(control="sampled"),
    "limited": dict(torque_limit="paper"),
    "filtered": dict(gust="filtered"),
    "sine": dict(gust="sine"),
    "cosine": dict(reference="paper-cosine"),
    "rank": dict(failure="rank"),
    # the actuator lag (docs/model.md #28): runs that keep and that lose control, per-channel
    # taus with limits and the sampled law, Euler, another controller
    "lag": dict(motor_tau=0.004),
    "lag-limited-sampled": dict(motor_tau=(0.002, 0.01, 0.005), torque_limit="paper",
                                control="sampled"),
    "lag-ladrc-euler": dict(motor_tau=0.02, controller="ladrc", integrator="euler"),
    "lag-smc-eso": dict(motor_tau=0.002, controller="smc-leso", observer="eso"),
    # the transport delay (docs/model.md #29): its queue shifted at every sample, with the lag
    # and limits, a full queue, Euler and a delay the paper's gains do not survive
    "delay": dict(control="sampled", control_period=0.001, delay_steps=3),
    "delay-lag-limited": dict(control="sampled", control_period=0.002, delay_steps=2,
                              motor_tau=0.003, torque_limit="paper"),
    "delay-max-smc-eso": dict(control="sampled", control_period=0.001,
                              delay_steps=K.DELAY_MAX, controller="smc-leso", observer="eso"),
    "delay-ladrc-euler": dict(control="sampled", delay_steps=1, controller="ladrc",
                              integrator="euler"),
    # the sensor noise (docs/model.md #30): per channel, with the ESO, the sampled law and the
    # delay, a gust law without a seed, runs that lose control
    "noise": dict(sensor_noise=0.005),
    "noise-eso-sampled-delay": dict(sensor_noise=(0.01, 0.0, 0.003), observer="eso",
                                    control="sampled", control_period=0.002, delay_steps=1),
    "noise-sine-limited": dict(sensor_noise=0.05, gust="sine", torque_limit="paper"),
    # the dryden law (docs/model.md #31): interpolated nodes of its own; severe and scaled up
    # with the lag and another controller
    "dryden": dict(gust="dryden"),
    "dryden-severe-x100-lag-ladrc": dict(gust=GustSpec(law="dryden", intensity="severe"),
                                         amplitude=100.0, motor_tau=0.002, controller="ladrc"),
    # the randomized plant (docs/model.md #32): each lane its own inertia and actuator gains,
    # with the lag, the delay, the noise and limits, Euler, inertia only and gains only
    "randomize": dict(randomize=(0.2, 0.1)),
    "randomize-lag-delay-noise-limited": dict(randomize=(0.5, 0.3), motor_tau=0.003,
                                              control="sampled", control_period=0.002,
                                              delay_steps=1, sensor_noise=0.002,
                                              torque_limit="paper"),
    "randomize-inertia-smc-euler": dict(randomize=(0.4, 0.0), controller="smc-leso",
                                        integrator="euler", inertia_scale=(1.1, 0.9, 1.0)),
    "randomize-gain-ladrc-delay": dict(randomize=(0.0, 0.3), controller="ladrc",
                                       control="sampled", control_period=0.001, delay_steps=1),
}


def _batch(sim, b, seed=0):
    """b gain vectors: the paper's, log-normal around them and uniform in the box (many of the
    uniform ones lose control or diverge at different steps)."""
    rng = np.random.default_rng(seed)
    g0 = np.asarray(paper_gains(sim.config.controller), float)
    lo, hi = np.asarray(sim.layout.lower, float), np.asarray(sim.layout.upper, float)
    near = np.clip(g0 * np.exp(0.4 * rng.standard_normal((b // 2, g0.size))), lo, hi)
    far = lo + (hi - lo) * rng.random((b - 1 - b // 2, g0.size))
    return np.vstack([g0[None], near, far])


def _run(sim, gains, seeds, fn, chunks=(None,), icfg=None, torque=None):
    st = sim.reset_batch(gains, seeds)
    if torque is not None:
        st.uh[:] = torque
    icfg = sim.icfg if icfg is None else icfg
    for n in chunks:
        n = sim.config.n_steps if n is None else n
        fn(st.batch(sim.ref, sim.cfg, icfg), n)
    return st


def _assert_same(a, b):
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_lanes_equal_one_at_a_time(name):
    sim = Simulator(SimConfig(horizon=2.0, **CONFIGS[name]))
    b = K.LANES + 13  # two groups, of sizes no multiple of 4 (padded lanes)
    gains = _batch(sim, b)
    seeds = list(range(b))
    lanes = _run(sim, gains, seeds, K.advance_serial)
    one = _run(sim, gains, seeds, K.advance_sequential)
    _assert_same(lanes, one)
    assert np.all(one.k > 0)


def test_lanes_with_losses_inside_a_group_and_resumed_chunks():
    sim = Simulator(SimConfig(horizon=3.0, torque_limit="paper"))
    gains = _batch(sim, 40, seed=3)  # one group that loses lanes at different steps
    seeds = [s % 7 for s in range(40)]  # shared gust rows
    chunks = (1, 7, 333, 1000, 1659)  # sums to N = 3000
    lanes = _run(sim, gains, seeds, K.advance_serial, chunks)
    one = _run(sim, gains, seeds, K.advance_sequential, (None,))
    _assert_same(lanes, one)
    st = one.status
    # the group really lost lanes at different steps, and others ran to the end
    ended = one.k[(st == K.LOST) | (st == K.DIVERGED)]
    assert ended.size >= 5 and np.unique(ended).size >= 3
    assert np.sum(st == K.DONE) >= 15


def test_lanes_with_the_delay_resumed_in_chunks_that_split_periods():
    """The delay's queue goes in and out of the lanes with the episodes: chunks of steps that
    split control periods, groups that lose lanes, shared gust rows."""
    sim = Simulator(SimConfig(horizon=3.0, torque_limit="paper", control="sampled",
                              control_period=0.005, delay_steps=2))
    gains = _batch(sim, 40, seed=3)
    seeds = [s % 7 for s in range(40)]
    chunks = (1, 7, 333, 1000, 1659)
    lanes = _run(sim, gains, seeds, K.advance_serial, chunks)
    one = _run(sim, gains, seeds, K.advance_sequential, (None,))
    _assert_same(lanes, one)
    assert np.sum(one.status == K.DONE) >= 10 and np.sum(one.status == K.LOST) >= 5
    assert np.any(one.x[:, K.X_Q:K.X_Q + 6] != 0.0) and np.all(one.x[:, K.X_Q + 6:] == 0.0)


def test_lanes_split_by_step_and_torque_mode():
    """Episodes at different steps form separate groups; torque mode holds st.uh."""
    sim = Simulator(SimConfig(horizon=1.0, torque_limit=2.0))
    gains = _batch(sim, 30, seed=5)
    seeds = list(range(30))
    rng = np.random.default_rng(1)
    torque = rng.uniform(-0.5, 0.5, (30, 3))

    def staggered(fn):
        st = sim.reset_batch(gains, seeds)
        st.k[10:20] = 0
        fn(K.Batch(st.x[:10], st.uh[:10], st.acc[:10], st.k[:10], st.status[:10],
                   st.gains[:10], st.gidx[:10], sim.ref, st.gust, st.noise, st.plant, sim.cfg,
                   sim.icfg),
           17)  # rows 0-9 ahead by 17 steps
        fn(st.batch(sim.ref, sim.cfg, sim.icfg), 400)
        return st

    _assert_same(staggered(K.advance_serial), staggered(K.advance_sequential))
    a = _run(sim, gains, seeds, K.advance_serial, (250, 250), sim.icfg_torque, torque)
    b = _run(sim, gains, seeds, K.advance_sequential, (250, 250), sim.icfg_torque, torque)
    _assert_same(a, b)
    assert np.sum(a.k == 500) >= 20 and np.all(a.k[a.status == K.RUNNING] == 500)
    # and with the actuator lag on, the applied torque lagging the held one
    lag = Simulator(sim.config.with_(motor_tau=0.05))
    a = _run(lag, gains, seeds, K.advance_serial, (250, 250), lag.icfg_torque, torque)
    b = _run(lag, gains, seeds, K.advance_sequential, (250, 250), lag.icfg_torque, torque)
    _assert_same(a, b)
    run = a.status == K.RUNNING
    assert run.sum() >= 20
    # 0.5 s = 10 time constants: the applied torque has reached the held one to 1 - e^-10
    np.testing.assert_allclose(a.x[run, K.X_TAU:K.X_TAU + 3], torque[run], rtol=1e-4)


def test_parallel_chunks_equal_serial():
    """advance: chunks over a thread pool, any number of chunks and threads, the same numbers."""
    sim = Simulator(SimConfig(horizon=1.0))
    gains = _batch(sim, 100, seed=2)
    seeds = list(range(100))
    one = _run(sim, gains, seeds, K.advance_sequential)
    for nchunks, nthreads in ((1, 2), (3, 2), (8, 2), (8, 3), (5, 1)):
        st = sim.reset_batch(gains, seeds)
        crew.advance(st.batch(sim.ref, sim.cfg, sim.icfg), sim.config.n_steps, nchunks, nthreads)
        _assert_same(st, one)


def test_parallel_calls_from_several_threads_equal_serial():
    """Four Python threads advancing their own batches at once, one holding the kernel's
    helper threads and the others running their chunks on their own thread: every batch gets
    the serial numbers."""
    import threading

    sim = Simulator(SimConfig(horizon=0.5))
    gains = _batch(sim, 80, seed=4)
    seeds = list(range(80))
    one = _run(sim, gains, seeds, K.advance_sequential)
    states = [sim.reset_batch(gains, seeds) for _ in range(4)]

    def go(st):
        for _ in range(sim.config.n_steps // 25):
            crew.advance(st.batch(sim.ref, sim.cfg, sim.icfg), 25, 2, 2)

    threads = [threading.Thread(target=go, args=(st,)) for st in states]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for st in states:
        _assert_same(st, one)


def test_traced_run_is_the_batch_run():
    """run_traced (the same entry point, recording) gives the numbers of the batch, lost runs
    included, and records every grid point it reached."""
    sim = Simulator(SimConfig(horizon=3.0, torque_limit="paper"))
    gains = _batch(sim, 40, seed=3)
    one = _run(sim, gains, list(range(40)), K.advance_sequential)
    ended = np.flatnonzero(one.status != K.DONE)[:6]
    assert ended.size == 6
    for b in [0, 1, 2, *ended]:
        st = sim.reset_batch(gains[b:b + 1], [b])
        rec = np.full((sim.config.n_steps + 1, K.NREC), np.nan)
        K.run_traced(st.batch(sim.ref, sim.cfg, sim.icfg), rec)
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(st, f)[0], getattr(one, f)[b], err_msg=f)
        kb = int(st.k[0])
        last = kb if st.status[0] == K.DONE else kb - 1  # t_N is recorded, a lost step not
        assert np.all(np.isfinite(rec[:last + 1])) and np.all(np.isnan(rec[last + 1:]))
        np.testing.assert_array_equal(rec[:last + 1, K.R_T], np.arange(last + 1) * 1e-3)


def test_chunking_keeps_lane_groups():
    assert n_chunks(20, 2) == 2  # two groups of 10 lanes
    assert n_chunks(64, 2) == 2
    assert n_chunks(1000, 2) == 8
    assert n_chunks(200, 2) == 2 and n_chunks(260, 2) == 4  # whole multiples of the threads
    assert n_chunks(10, 2) == 2
    assert n_chunks(6, 2) == 6  # too few for lanes: small chunks, handed out dynamically
    assert n_chunks(1, 4) == 1
    assert n_chunks(1000, 2, per_thread=1) == 2  # the vector env's step: one chunk per thread
    assert n_chunks(1000, 4, per_thread=2) == 8 and n_chunks(10, 2, per_thread=1) == 2
    for b in range(1, 300, 7):
        for t in (1, 2, 4, 8):
            c = n_chunks(b, t)
            assert 1 <= c <= max(b, 1)
            if b >= K.LANES_MIN * t:
                assert b // c >= K.LANES_MIN


@pytest.mark.parametrize("name", ["default", "limited", "smc", "sign"])
def test_residual_mode_zero_is_the_law_and_lanes_agree(name):
    """MODE_RESIDUAL (the law plus a held torque) with uh = 0 is the continuous law to the
    last bit, lost runs included; with a nonzero residual, lanes equal one at a time."""
    sim = Simulator(SimConfig(horizon=2.0, **CONFIGS[name]))
    gains = _batch(sim, 40, seed=7)
    seeds = list(range(40))
    law = _run(sim, gains, seeds, K.advance_sequential)
    for fn in (K.advance_sequential, K.advance_serial):
        _assert_same(_run(sim, gains, seeds, fn, (700, 1300), sim.icfg_residual,
                          np.zeros((40, 3))), law)
    torque = np.random.default_rng(3).uniform(-0.3, 0.3, (40, 3))
    a = _run(sim, gains, seeds, K.advance_serial, (500, 1500), sim.icfg_residual, torque)
    b = _run(sim, gains, seeds, K.advance_sequential, (None,), sim.icfg_residual, torque)
    _assert_same(a, b)
    assert not np.array_equal(a.acc, law.acc)
