"""The yaw reading of eq. (7): printed (default, docs/model.md #5) or signed with eq. (1)."""
import numpy as np
import pytest

from quad_att_env import PAPER_PARAMS, GustSpec, SimConfig, Simulator, make_task, paper_gains
from quad_att_env.gusts import gust_nodes, gust_torque


def test_signed_yaw_torque_by_hand():
    p = PAPER_PARAMS
    vw = np.array([1.0, 2.0, 3.0, 4.0])  # m/s on rotors 1..4
    vp = 12.0
    # eq. (6): m_i = rho A V_w,i^2 / 2; eq. (1): U4 = k_M (W2^2 + W4^2 - W1^2 - W3^2)
    signed = p.rho * p.A / 2.0 * (-1.0 + 4.0 - 9.0 + 16.0)
    printed = p.rho * p.A / 2.0 * (1.0 + 4.0 + 9.0 + 16.0)
    assert signed == pytest.approx(0.072885, rel=1e-12)  # 1.29 * 0.0113 / 2 * 10
    t_s = gust_torque(vw, vp, yaw="signed")
    t_p = gust_torque(vw, vp)
    assert t_s[2] == pytest.approx(signed, rel=1e-12)
    assert t_p[2] == pytest.approx(printed, rel=1e-12)
    np.testing.assert_array_equal(t_s[:2], t_p[:2])  # roll and pitch do not depend on it


def test_identical_rotor_winds_cancel_only_when_signed():
    vw = np.full((5, 4), 2.5)
    vp = np.full(5, 12.7)
    np.testing.assert_allclose(gust_torque(vw, vp, yaw="signed")[:, 2], 0.0, atol=1e-15)
    printed = gust_torque(vw, vp, yaw="printed")[:, 2]
    np.testing.assert_allclose(printed, 4 * 1.29 * 0.0113 / 2 * 6.25)


def test_printed_default_unchanged_and_signed_yaw_mean_near_zero():
    spec = GustSpec()
    assert spec.yaw == "printed"
    _, _, n_p = gust_nodes(spec, 3, 1000, 1e-3)
    _, _, n_d = gust_nodes(GustSpec(yaw="printed"), 3, 1000, 1e-3)
    _, _, n_s = gust_nodes(GustSpec(yaw="signed"), 3, 1000, 1e-3)
    np.testing.assert_array_equal(n_p, n_d)
    np.testing.assert_array_equal(n_p[:, :2], n_s[:, :2])  # same draws
    assert n_p[:, 2].mean() == pytest.approx(0.21, abs=0.03)  # docs/model.md #5
    assert abs(n_s[:, 2].mean()) < 0.05
    assert not np.allclose(n_p[:, 2], n_s[:, 2])


def test_signed_yaw_through_simconfig_and_task():
    g = paper_gains("nftsmc-leso")
    a = Simulator(SimConfig(horizon=1.0)).simulate(g, 0)
    b = Simulator(SimConfig(horizon=1.0, gust=GustSpec(yaw="signed"))).simulate(g, 0)
    # roll sees yaw only through the small eq. (2) coupling terms
    assert b.metrics["roll"]["itse"] == pytest.approx(a.metrics["roll"]["itse"], rel=1e-5)
    assert a.metrics["yaw"]["itse"] != b.metrics["yaw"]["itse"]
    da, db = a.traces["disturbance"][:, 2], b.traces["disturbance"][:, 2]
    assert da.mean() > 5 * abs(db.mean())  # b = 1/Izz scales both
    t = make_task("paper-cosine", gust=GustSpec(yaw="signed"), horizon=1.0)
    assert t.config.gust_spec.yaw == "signed" and t.config.gust_spec.amplitude == 10.0


@pytest.mark.parametrize("bad", ["Printed", "abs", "", None])
def test_bad_yaw_reading_is_refused(bad):
    with pytest.raises(ValueError, match="yaw reading"):
        GustSpec(yaw=bad)
    with pytest.raises(ValueError, match="yaw reading"):
        gust_torque(np.ones(4), 12.0, yaw=bad)
