"""Batch, resumable and single-episode paths agree; divergence; bad input; convergence."""
import numpy as np
import pytest

from quad_att_env import SimConfig, Simulator, make_task, paper_gains
from quad_att_env import kernel as K
from quad_att_env.metrics import PENALTY, from_traces


def _gain_batch(task, n, seed=0):
    rng = np.random.default_rng(seed)
    return task.space.from_unit(rng.random((n, task.space.dim)))


def test_batch_equals_one_at_a_time():
    task = make_task("paper-step", horizon=2.0)
    G = _gain_batch(task, 9)
    batch = task.evaluate(G, parallel=True)
    single = np.array([task.evaluate(g, parallel=False)[0] for g in G])
    np.testing.assert_array_equal(batch, single)


def test_seed_bank_cost_is_the_mean_over_seeds():
    task = make_task("paper-cosine", seeds=(0, 1, 2), horizon=2.0)
    g = paper_gains()
    per_seed = [make_task("paper-cosine", seed=s, horizon=2.0).evaluate(g)[0] for s in (0, 1, 2)]
    assert task.evaluate(g)[0] == pytest.approx(np.mean(per_seed), rel=1e-14)
    assert len(set(per_seed)) == 3


def test_resumable_advance_equals_one_call():
    sim = Simulator(SimConfig(horizon=1.0))
    g = np.stack([paper_gains(), paper_gains() * 0.9])
    whole = sim.run_batch(g, [4, 5])
    st = sim.reset_batch(g, [4, 5])
    for _ in range(100):
        sim.advance(st, 10)
    np.testing.assert_array_equal(st.acc, whole.acc)
    np.testing.assert_array_equal(st.x, whole.x)
    assert np.all(st.status == K.DONE) and np.all(st.k == 1000)


def test_simulate_metrics_equal_evaluate_and_trace_metrics():
    task = make_task("paper-step", seed=3)
    g = paper_gains()
    r = task.simulate(g)
    assert r.cost == task.evaluate(g)[0]
    tr = from_traces(r.traces)
    for ch in ("roll", "pitch", "yaw"):
        # trapezoid on the 1 ms grid vs the kernel's RK4 quadrature
        assert tr[ch]["itse"] == pytest.approx(r.metrics[ch]["itse"], rel=2e-3)
        assert tr[ch]["me"] == r.metrics[ch]["me"]
        assert tr[ch]["max_abs_u"] == r.metrics[ch]["max_abs_u"]
        assert tr[ch]["tv_u"] == pytest.approx(r.metrics[ch]["tv_u"], rel=1e-12)
        assert tr[ch]["robustness"] == pytest.approx(r.metrics[ch]["robustness"], abs=1.0)


def test_diverging_gains_give_the_finite_penalty_and_no_nan():
    task = make_task("paper-step", failure="rank")  # v0's rule
    bad = task.space.upper
    costs = task.evaluate(np.stack([bad, paper_gains()]))
    assert np.all(np.isfinite(costs))
    assert PENALTY <= costs[0] <= 2 * PENALTY
    assert costs[1] < 1.0
    r = task.simulate(bad)
    assert r.diverged and 0 < r.t_div < task.horizon
    assert r.cost == costs[0] == pytest.approx(PENALTY * (2 - r.t_div / task.horizon))
    assert np.all(np.isfinite(r.traces["angle"]))
    # earlier divergence ranks lower: Euler at w_o = 2000 (unstable, dt >= 2 / w_o) blows up
    # later than the RK4 upper corner but still diverges
    g = paper_gains().copy()
    g[[0, 4, 8]] = 2000.0
    late = make_task("paper-step", integrator="euler", failure="rank").evaluate(g)[0]
    assert PENALTY <= late <= 2 * PENALTY


@pytest.mark.parametrize("case", [
    ("paper-step", dict(), "nftsmc-leso"), ("paper-step", dict(), "smc-leso"),
    ("paper-step", dict(), "ladrc"), ("paper-step", dict(observer="eso"), "nftsmc-leso"),
    ("paper-cosine", dict(), "nftsmc-leso"), ("paper-cosine", dict(), "smc-leso"),
    ("paper-cosine", dict(), "ladrc"),
], ids=lambda c: f"{c[0]}-{c[2]}-{c[1].get('observer', 'leso')}")
def test_default_step_gives_itse_to_three_figures(case):
    # RK4 at 1 ms against a 10x finer step, on the paper's cases (1, 2 with the ESO, and 3)
    name, kw, ctrl = case
    g = paper_gains(ctrl)
    coarse = make_task(name, controller=ctrl, **kw)
    fine = make_task(name, controller=ctrl, dt=1e-4, **kw)
    assert coarse.config.dt == 1e-3
    a, b = coarse.evaluate(g)[0], fine.evaluate(g)[0]
    assert abs(a - b) / b < 5e-4, (a, b)


def test_two_millisecond_step_is_not_enough_for_ladrc():
    # the coarsest default that passes: 2 ms already misses 3 figures on Case 1 with LADRC
    g = paper_gains("ladrc")
    a = make_task("paper-step", controller="ladrc", dt=2e-3).evaluate(g)[0]
    b = make_task("paper-step", controller="ladrc", dt=2e-4).evaluate(g)[0]
    assert abs(a - b) / b > 5e-4
