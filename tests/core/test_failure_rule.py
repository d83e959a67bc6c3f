"""The loss-of-control rule (kernel status LOST) and the two failure prices, 'bounded' and 'rank'.

Most cases push roll with a constant external torque u, no gust and a zero reference: the plant
is then a double integrator phi = u t^2 / (2 Ixx), which RK4 integrates exactly, so the step
where |e| = |phi| first passes the bound is known in closed form.
"""
import math

import numpy as np
import pytest

from quad_att_env import SimConfig, Simulator, make_task, paper_gains, pyref
from quad_att_env import kernel as K
from quad_att_env import metrics as M

DT = 1e-3
IXX = 0.094  # kg m^2, Table 1


def push(u=1.0, steps=1000, **kw):
    """Roll pushed by u [N m] in torque mode for ``steps`` steps; returns (simulator, state)."""
    cfg = SimConfig(gust="none", reference=(0.0, 0.0, 0.0), horizon=1.0, **kw)
    sim = Simulator(cfg)
    st = sim.reset_batch(paper_gains(), [0])
    sim.advance(st, steps, torque=[[u, 0.0, 0.0]])
    return sim, st


def phi(u, k):
    return 0.5 * (u / IXX) * (k * DT) ** 2


def test_constant_torque_loses_control_at_the_first_step_past_pi_over_2():
    k_loss = math.ceil(math.sqrt(2 * (math.pi / 2) * IXX / 1.0) / DT)  # 544
    assert phi(1.0, k_loss - 1) < math.pi / 2 < phi(1.0, k_loss)
    _, before = push(steps=k_loss - 1)
    assert before.status[0] == K.RUNNING
    assert before.x[0, K.X_ANGLE] == pytest.approx(phi(1.0, k_loss - 1), rel=1e-12)
    _, st = push()
    assert st.status[0] == K.LOST and st.k[0] == k_loss
    assert st.acc[0, K.A_TDIV] == pytest.approx(k_loss * DT, rel=1e-15)
    assert abs(st.x[0, K.X_ANGLE]) > math.pi / 2  # the state that ended the run


@pytest.mark.parametrize("side, k_expected", [(+1, 544), (-1, 543)])
def test_error_bound_just_above_or_below_the_state(side, k_expected):
    e543 = phi(1.0, 543)
    bound = (e543 + side * 1e-9, math.pi / 2, math.pi / 2)
    _, st = push(error_bound=bound)
    assert st.status[0] == K.LOST and st.k[0] == k_expected


def test_error_rate_bound_ends_the_run_when_the_rate_passes_it():
    alpha = 1.0 / IXX
    bound = alpha * 0.3005  # the rate u t / Ixx passes it between t = 0.300 and 0.301 s
    _, st = push(error_rate_bound=(bound, 500.0, 500.0))
    assert st.status[0] == K.LOST and st.k[0] == 301
    assert abs(st.x[0, K.X_RATE]) > bound and abs(st.x[0, K.X_ANGLE]) < math.pi / 2


def test_bounded_penalty_against_a_hand_computation():
    w = np.array([1.0, 2.0, 3.0])
    bound = np.array([math.pi / 2, 1.0, 0.5])
    sim, st = push(error_bound=bound)
    T, t = 1.0, float(st.acc[0, K.A_TDIV])
    itse = st.acc[0, [K.NA * c + K.A_ITSE for c in range(3)]]
    # the roll ITSE of the double integrator, int_0^t s (alpha s^2 / 2)^2 ds = alpha^2 t^6 / 24
    assert itse[0] == pytest.approx((1.0 / IXX) ** 2 * t ** 6 / 24, rel=1e-9)
    assert itse[1] == itse[2] == 0.0
    hand = w @ itse + np.sum(w * bound ** 2) * (T ** 2 - t ** 2) / 2
    got = M.cost(st.acc, st.status, w, T, "bounded", bound)[0]
    assert got == pytest.approx(hand, rel=1e-15)
    assert sim.cost(st.acc, st.status, w)[0] == got  # the simulator passes its own bounds
    # bounded by C_max = sum_c w_c E_c^2 T^2 / 2; the 'rank' price of the same run
    assert got < M.tail_weight(w, bound) * T ** 2
    assert M.cost(st.acc, st.status, w, T, "rank")[0] == M.PENALTY * (2 - t / T)


def test_earlier_loss_costs_more():
    costs, times = [], []
    for u in (0.5, 1.0, 2.0, 4.0):
        sim, st = push(u=u)
        assert st.status[0] == K.LOST
        times.append(st.acc[0, K.A_TDIV])
        costs.append(sim.cost(st.acc, st.status, (1.0, 1.0, 1.0))[0])
    assert np.all(np.diff(times) < 0) and np.all(np.diff(costs) > 0)
    assert max(costs) < 3 * (math.pi / 2) ** 2 / 2  # C_max at T = 1 s


def test_numerical_guard_costs_c_max_under_the_bounded_rule():
    task = make_task("paper-step", weights=(1.0, 2.0, 3.0))
    r = task.simulate(task.space.upper)
    assert r.diverged and not r.lost
    c_max = 6 * (math.pi / 2) ** 2 * 10.0 ** 2 / 2
    assert r.cost == pytest.approx(c_max, rel=1e-15)
    assert task.evaluate(task.space.upper)[0] == r.cost


def test_bank_cost_is_the_mean_of_scenario_costs():
    # Table 2's gains under the Table-1-derived limits lose yaw control on gust seed 13
    task = make_task("paper-step", torque_limit="paper")
    g = task.paper_gains()
    lost = task.simulate(g, seed=13)
    assert lost.lost and lost.t_div == pytest.approx(1.958)
    singles = [task.evaluate(g, seeds=(s,))[0] for s in (13, 0)]
    assert singles[0] == pytest.approx(lost.cost, rel=1e-15) and singles[1] < 10
    assert task.evaluate(g, seeds=(13, 0))[0] == pytest.approx(np.mean(singles), rel=1e-15)
    # the rank rule keeps the run (no loss rule), and prices banks as before
    rank = make_task("paper-step", torque_limit="paper", failure="rank")
    assert rank.evaluate(g, seeds=(13,))[0] < 20


def test_rank_rule_gives_the_numbers_of_v0():
    # golden values computed with quad-att-env before the loss-of-control rule
    task = make_task("paper-step", seeds=(0, 1), failure="rank")
    G = task.space.from_unit(np.random.default_rng(0).uniform(0, 1, (8, 12)))
    np.testing.assert_allclose(task.evaluate(G), [
        17.809414466309942, 0.4628232860696315, 0.02208045752341406, 0.12715741284359858,
        12.19651657181721, 0.6955138305699125, 0.1756419359040907, 0.030668545954697056],
        rtol=1e-13)
    costs = task.evaluate(np.stack([task.space.upper, task.paper_gains()]))
    assert costs[0] == 1999800000.0  # PENALTY (2 - t_div / T), t_div = 2 ms
    assert costs[1] == pytest.approx(0.006912067283270392, rel=1e-13)
    t2 = make_task("paper-step", torque_limit="paper", seed=2, failure="rank")
    assert t2.evaluate(t2.paper_gains())[0] == pytest.approx(9.842682820287479, rel=1e-13)


def test_plain_python_reference_loses_control_like_the_kernel():
    cfg = SimConfig(horizon=0.3, amplitude=50.0, torque_limit=0.1)
    w = (1.0, 2.0, 3.0)
    ref = pyref.simulate(cfg, paper_gains(), seed=3, weights=w)
    ker = Simulator(cfg).simulate(paper_gains(), seed=3, weights=w)
    assert ref["lost"] and ker.lost and not ker.diverged
    assert ref["t_div"] == pytest.approx(ker.t_div, rel=1e-15) and ker.t_div == pytest.approx(0.186)
    assert ref["cost"] == pytest.approx(ker.cost, rel=1e-10)


@pytest.mark.parametrize("kw, match", [
    (dict(failure="never"), r"unknown failure rule 'never'; allowed: \['bounded', 'rank'\]"),
    (dict(error_bound=0.0), "error_bound must be > 0"),
    (dict(error_rate_bound=(1.0, -1.0, 1.0)), "error_rate_bound must be > 0"),
    (dict(error_bound=(1.0, 1.0)), "error_bound must be a number or 3 numbers"),
])
def test_bad_failure_options_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        SimConfig(**kw)


def test_reference_jump_at_the_bound_is_refused():
    with pytest.raises(ValueError, match="reach error_bound"):
        Simulator(SimConfig(reference=(2.0, 0.0, 0.0)))
    Simulator(SimConfig(reference=(2.0, 0.0, 0.0), failure="rank"))  # no loss rule: accepted
    Simulator(SimConfig(reference=(2.0, 0.0, 0.0), error_bound=2.5))
