"""The LESO against closed-form responses (eq. 13-15)."""
import math

import numpy as np
import pytest

from quad_att_env import SimConfig, Simulator


@pytest.mark.parametrize("w_o", [20.0, 80.0])
def test_leso_estimates_constant_disturbance_like_the_analytic_step(w_o):
    # Constant torque u0 into a plant whose inertia is 1.25x the nominal one: the lumped
    # disturbance seen by the LESO (b = 1/I nominal) is the constant f = u0/I (1/1.25 - 1).
    # With z_hat(0) = 0 the estimation error obeys e' = (A - L C) e, e(0) = (0, 0, f), whose
    # third component gives x3_hat(t) = f (1 - exp(-w t) (1 + w t + (w t)^2 / 2)).
    cfg = SimConfig(gust="none", reference=(0.0, 0.0, 0.0), inertia_scale=(1.25, 1.0, 1.0),
                    horizon=1.0, dt=1e-3)
    sim = Simulator(cfg)
    gains = np.array([w_o, 0.05, 10.0, 10.0] * 3)
    st = sim.reset_batch(gains, [0])
    u0 = 0.05
    f = u0 / cfg.params.Ixx * (1 / 1.25 - 1)
    for k in range(1, 101):
        sim.advance(st, 10, torque=[[u0, 0.0, 0.0]])
        t = 10 * k * cfg.dt
        wt = w_o * t
        expected = f * (1 - math.exp(-wt) * (1 + wt + wt * wt / 2))
        assert st.x[0, 8] == pytest.approx(expected, abs=2e-6 * abs(f))
    assert st.x[0, 0] == pytest.approx(u0 / (1.25 * cfg.params.Ixx) / 2, rel=1e-9)


def test_leso_tracks_sinusoidal_disturbance_with_the_analytic_gain():
    # A sinusoidal torque into a plant of twice the nominal roll inertia: the LESO sees
    # f = (1/(2 I) - 1/I) u. Steady-state amplitude ratio of x3_hat / f = w^3 / (s + w)^3 at
    # s = j omega is (w^2 / (w^2 + omega^2))^(3/2).
    w_o, omega, dt = 40.0, 6.0, 1e-3
    cfg = SimConfig(gust="none", reference=(0.0, 0.0, 0.0), horizon=6.0, dt=dt,
                    inertia_scale=(2.0, 1.0, 1.0))
    sim = Simulator(cfg)
    st = sim.reset_batch(np.array([w_o, 0.05, 10.0, 10.0] * 3), [0])
    est = []
    for k in range(6000):
        u = 0.01 * math.sin(omega * (k + 0.5) * dt)  # held over the step
        sim.advance(st, 1, torque=[[u, 0.0, 0.0]])
        est.append(st.x[0, 8])
    est = np.array(est[3000:])
    amp_f = 0.01 / cfg.params.Ixx * 0.5
    ratio = (est.max() - est.min()) / 2 / amp_f
    expected = (w_o ** 2 / (w_o ** 2 + omega ** 2)) ** 1.5
    assert ratio == pytest.approx(expected, rel=2e-3)
