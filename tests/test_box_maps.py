"""The core's unit-cube map (quad_att_env.boxmap) and the optimizers' (optimizers.box) are two
copies of one formula (the core imports nothing from the optimizers): they must give the same
floats, bit for bit, or a gain vector would depend on which package mapped it."""
import numpy as np
import pytest

from optimizers import box as ob
from quad_att_env import CONTROLLERS, Space, gain_layout
from quad_att_env import boxmap as qb


def _boxes(rng, n):
    """n boxes of 1 to 12 coordinates: linear ones anywhere, log-scaled ones with lower > 0 over
    1 to 6 decades; one coordinate in four linear with a negative lower bound."""
    for _ in range(n):
        d = int(rng.integers(1, 13))
        log = rng.random(d) < 0.5
        lo = np.where(log, 10.0 ** rng.uniform(-4, 2, d), rng.uniform(-50, 50, d))
        span = np.where(log, 10.0 ** rng.uniform(0, 6, d), 10.0 ** rng.uniform(-3, 3, d))
        hi = np.where(log, lo * span, lo + span)
        yield lo, hi, log


def _points(rng, d, n=200):
    """In-range, out-of-range and edge points: exact 0 and 1, just past them, +-inf, NaN."""
    u = rng.uniform(-0.5, 1.5, (n, d))
    u[: n // 2] = rng.random((n // 2, d))
    edges = np.array([0.0, 1.0, -0.0, np.nextafter(0.0, -1.0), np.nextafter(1.0, 2.0), np.inf,
                      -np.inf, np.nan, 0.5, 1e-300])
    u[-len(edges):] = edges[:, None]
    return u


def _same_bits(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    assert a.tobytes() == b.tobytes()


def test_the_two_maps_give_the_same_floats():
    rng = np.random.default_rng(20)
    nlog = 0
    for lo, hi, log in _boxes(rng, 60):
        nlog += int(log.sum())
        u = _points(rng, lo.size)
        v = qb.units_to_values(u, lo, hi, log)
        _same_bits(v, ob.units_to_values(u, lo, hi, log))
        inside = np.isfinite(v)
        assert np.all((v[inside] >= np.broadcast_to(lo, v.shape)[inside])
                      & (v[inside] <= np.broadcast_to(hi, v.shape)[inside]))
        _same_bits(qb.value_to_unit(v, lo, hi, log), ob.value_to_unit(v, lo, hi, log))
        ro = u.copy()
        ro.setflags(write=False)  # an optimizer's asked points may be read-only
        _same_bits(qb.units_to_values(ro, lo, hi, log), v)
        _same_bits(ob.units_to_values(ro, lo, hi, log), v)
        for i in range(0, u.shape[0], 37):  # the scalar map as compiled code calls it
            for j in range(lo.size):
                a = qb.unit_to_value(u[i, j], lo[j], hi[j], log[j])
                _same_bits(a, ob.unit_to_value(u[i, j], lo[j], hi[j], log[j]))
                _same_bits(a, v[i, j])
    assert nlog > 50  # the log-scaled branch was exercised


def test_space_and_box_map_the_gain_boxes_alike():
    rng = np.random.default_rng(21)
    for controller in CONTROLLERS:
        space = Space.from_layout(gain_layout(controller))
        box = ob.Box(space.names, space.lower, space.upper, space.log)
        u = _points(rng, space.dim)
        _same_bits(space.from_unit(u), box.from_unit(u))
        x = box.from_unit(rng.random((50, space.dim)))
        _same_bits(space.to_unit(x), box.to_unit(x))
        a = rng.uniform(-1, 1, (50, space.dim))
        _same_bits(space.from_symmetric(a), box.from_unit((a + 1.0) / 2.0))


@pytest.mark.parametrize("shape", [(12,), (3, 12), (2, 3, 12)])
def test_the_maps_keep_the_shape_and_refuse_a_wrong_last_axis(shape):
    lo, hi, log = np.ones(12), np.full(12, 10.0), np.zeros(12, dtype=bool)
    u = np.full(shape, 0.25)
    _same_bits(qb.units_to_values(u, lo, hi, log), ob.units_to_values(u, lo, hi, log))
    assert qb.units_to_values(u, lo, hi, log).shape == shape
    with pytest.raises(ValueError, match="12 coordinates"):
        qb.units_to_values(np.zeros(shape[:-1] + (11,)), lo, hi, log)
