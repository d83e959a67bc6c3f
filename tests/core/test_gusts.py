"""Crosswind gust law eq. (3)-(7): seeding, laws, and the physics of the formula."""
import math

import numpy as np
import pytest

from quad_att_env import PAPER_PARAMS, GustSpec, SimConfig, Simulator, make_task, paper_gains
from quad_att_env.gusts import gust_table, gust_torque


def test_hover_induced_velocity_matches_reading():
    assert PAPER_PARAMS.v_hover == pytest.approx(12.71, abs=0.005)


def test_gust_torque_formula_against_direct_evaluation():
    rng = np.random.default_rng(1)
    vw = rng.normal(2.5, 1.0, size=(50, 4))
    vp = rng.normal(12.7, 0.5, size=50)
    p = PAPER_PARAMS
    fm = 2 * p.rho * p.A * vp ** 2  # docs/model.md #2
    fw = 2 * p.rho * p.A * vp[:, None] ** 2 * np.sqrt(1 + vw ** 2 / vp[:, None] ** 2) - fm[:, None]
    drag = p.rho * p.A * vw ** 2 / 2  # eq. (6)
    expected = np.stack([(fw[:, 3] - fw[:, 1]) * p.l, (fw[:, 2] - fw[:, 0]) * p.l,
                         drag.sum(axis=1)], axis=1)  # eq. (7)
    np.testing.assert_allclose(gust_torque(vw, vp), expected, rtol=1e-9, atol=1e-15)
    assert np.all(gust_torque(vw, vp)[:, 2] > 0)  # docs/model.md #5: yaw sees a positive mean


def test_same_seed_same_gust_different_seed_different_gust():
    spec = GustSpec()
    a = gust_table(spec, 7, 10000, 1e-3)
    b = gust_table(spec, 7, 10000, 1e-3)
    c = gust_table(spec, 8, 10000, 1e-3)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3


def test_zoh_gust_is_held_for_a_tenth_of_a_second_and_independent_of_the_step():
    fine = gust_table(GustSpec(), 3, 10000, 1e-3)
    coarse = gust_table(GustSpec(), 3, 4000, 2.5e-3)
    seg = fine[::100, 0]  # one value per 0.1 s
    assert np.all(fine[:, 0] == fine[:, 1]) and np.all(fine[:, 0] == fine[:, 2])
    np.testing.assert_array_equal(fine[:, 0].reshape(100, 100, 3), np.repeat(seg[:, None], 100, 1))
    np.testing.assert_array_equal(coarse[::40, 0], seg)
    assert len(np.unique(seg[:, 0])) == 100  # a fresh draw every segment


def _gust_seen_by_plant(result, inertia):
    """True lumped disturbance minus the coupling of eq. (2), times I: the gust torque."""
    w = result.traces["rate"][:-1]
    I = inertia
    coupling = np.stack([w[:, 1] * w[:, 2] * (I[1] - I[2]) / I[0],
                         w[:, 0] * w[:, 2] * (I[2] - I[0]) / I[1],
                         w[:, 0] * w[:, 1] * (I[0] - I[1]) / I[2]], axis=1)
    return (result.traces["disturbance"][:-1] - coupling) * I


def test_gust_does_not_depend_on_controller_or_gains():
    t1 = make_task("paper-step", seed=5, horizon=1.0)
    t2 = make_task("paper-step", seed=5, horizon=1.0, controller="ladrc")
    r1 = t1.simulate(paper_gains())
    r2 = t2.simulate(paper_gains("ladrc"))
    assert not np.allclose(r1.traces["torque"], r2.traces["torque"])  # different loops
    # ... driven by the same wind: what each plant saw equals the seed's gust table
    I = PAPER_PARAMS.inertia
    seen1, seen2 = _gust_seen_by_plant(r1, I), _gust_seen_by_plant(r2, I)
    np.testing.assert_allclose(seen1, seen2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(seen1, t1.simulator.gust_table(5)[:, 0], rtol=0, atol=1e-9)


def test_amplitude_scales_the_torque_not_the_wind():
    a1 = gust_table(GustSpec(amplitude=1.0), 2, 1000, 1e-3)
    a10 = gust_table(GustSpec(amplitude=10.0), 2, 1000, 1e-3)
    np.testing.assert_allclose(a10, 10 * a1, rtol=1e-15)


def test_filtered_law_is_continuous_and_sine_law_is_deterministic():
    f = gust_table(GustSpec(law="filtered"), 4, 2000, 1e-3)
    # continuity: end of one step equals the start of the next
    np.testing.assert_allclose(f[:-1, 2], f[1:, 0], rtol=0, atol=1e-15)
    s1 = gust_table(GustSpec(law="sine"), 1, 2000, 1e-3)
    s2 = gust_table(GustSpec(law="sine"), 99, 2000, 1e-3)
    np.testing.assert_array_equal(s1, s2)
    assert np.abs(gust_table(GustSpec(law="none"), 1, 100, 1e-3)).max() == 0.0


def test_zoh_statistics_follow_the_documented_law():
    # the mean yaw torque is 4 rho A E[V_w^2] / 2 = 2 rho A (2.5^2 + 1)
    tab = gust_table(GustSpec(), 11, 1000000, 1e-3)[::100, 0]
    p = PAPER_PARAMS
    assert tab[:, 2].mean() == pytest.approx(2 * p.rho * p.A * (2.5 ** 2 + 1), rel=0.01)
    assert abs(tab[:, 0].mean()) < 3 * tab[:, 0].std() / math.sqrt(len(tab))


def test_true_disturbance_in_trace_equals_gust_plus_coupling():
    cfg = SimConfig(horizon=0.5)
    sim = Simulator(cfg)
    r = sim.simulate(paper_gains(), seed=2)
    np.testing.assert_allclose(_gust_seen_by_plant(r, cfg.params.inertia), sim.gust_table(2)[:, 0],
                               rtol=1e-9, atol=1e-12)
