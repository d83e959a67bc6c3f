"""The kernel reads gusts as the law's nodes (O(holds) memory) and samples them itself; what it
sees must be today's step-grid tables (``gusts.gust_table``): bit for bit for zoh, none and
sine, to 1e-12 relative for the interpolated filtered law."""
from __future__ import annotations

import numpy as np
import pytest

from quad_att_env import kernel as K
from quad_att_env.gusts import GUST_DENSE, GUST_HOLD, GUST_LINEAR, GustSpec, gust_nodes, gust_table
from quad_att_env.sim import Simulator

# (law, amplitude, n_steps, dt): holds on the grid (1 ms), holds inside steps (3 ms, 2.5 ms)
GRIDS = [(10000, 1e-3), (3000, 3e-3), (4000, 2.5e-3), (701, 1e-3)]


def _sampled(spec, seed, n, dt):
    kind, step, nodes = gust_nodes(spec, seed, n, dt)
    return kind, nodes, K.sample_gust(nodes[None], 0, kind, step, dt, n)


@pytest.mark.parametrize("n,dt", GRIDS)
@pytest.mark.parametrize("seed", [0, 7, 123456])
def test_zoh_is_bit_identical_to_the_table(n, dt, seed):
    for amp in (1.0, 10.0, 0.37):
        spec = GustSpec(amplitude=amp)
        kind, nodes, seen = _sampled(spec, seed, n, dt)
        assert kind == GUST_HOLD and nodes.shape == (int(np.ceil(n * dt / 0.1 - 1e-9)) + 1, 3)
        ref = gust_table(spec, seed, n, dt)
        assert np.array_equal(seen, ref)
        assert np.abs(ref).max() > 0


@pytest.mark.parametrize("n,dt", GRIDS)
def test_filtered_matches_the_interpolated_table(n, dt):
    spec = GustSpec(law="filtered", amplitude=3.0)
    kind, nodes, seen = _sampled(spec, 5, n, dt)
    assert kind == GUST_LINEAR and nodes.shape[0] == int(np.ceil(n * dt / 0.01 - 1e-9)) + 1
    ref = gust_table(spec, 5, n, dt)
    np.testing.assert_allclose(seen, ref, rtol=1e-12, atol=1e-15)


def test_sine_and_none_are_seed_independent_and_exact():
    n, dt = 2000, 1e-3
    kind, nodes, seen = _sampled(GustSpec(law="sine"), 1, n, dt)
    assert kind == GUST_DENSE and np.array_equal(seen, gust_table(GustSpec(law="sine"), 99, n, dt))
    kind, nodes, seen = _sampled(GustSpec(law="none"), 1, n, dt)
    assert kind == GUST_HOLD and nodes.shape == (1, 3) and not seen.any()
    kind, nodes, seen = _sampled(GustSpec(amplitude=0.0), 1, n, dt)
    assert nodes.shape == (1, 3) and not seen.any()


def test_simulator_memory_scales_with_holds_and_shares_seedless_laws():
    sim = Simulator()
    assert sim.gust_for(3).nbytes == 101 * 3 * 8          # 10 s of 0.1 s holds, not 720 kB
    assert np.array_equal(sim.gust_table(3), gust_table(GustSpec(), 3, 10000, 1e-3))
    sine = Simulator(gust="sine")
    assert sine.gust_for(1) is sine.gust_for(2)           # one shared realization
    with pytest.raises(ValueError):
        sim.gust_for(-1)
