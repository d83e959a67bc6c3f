"""The C port of the kernel (experiments/bench/loop.c) against the compiled numba kernel.

An independent implementation of the same scheme (NFTSMC-LESO, sqrt fast path, tanh, LESO,
RK4 at 1 ms, continuous law, no torque limit): per-channel ITSE, max|e| and max|u| must agree
to 1e-10 relative on the default configuration (2 s horizon, two gust seeds).
"""
from __future__ import annotations

import shutil

import numpy as np
import pytest

from experiments.bench.kernel import CLoop, c_vs_kernel, compile_c_loop
from quad_att_env import kernel as K
from quad_att_env.params import paper_gains
from quad_att_env.sim import SimConfig, Simulator

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not found")

RTOL = 1e-10


@pytest.fixture(scope="module")
def cloop():
    c = compile_c_loop()
    assert c is not None
    return c


@pytest.fixture(scope="module")
def sim():
    return Simulator(SimConfig(horizon=2.0))


def test_default_config_is_the_c_scheme(sim):
    assert CLoop.supports(SimConfig())
    assert CLoop.supports(sim.config)
    assert not CLoop.supports(SimConfig(torque_limit="paper"))
    assert not CLoop.supports(SimConfig(observer="eso"))


@pytest.mark.parametrize("seed", [0, 7])
def test_c_loop_equals_kernel(cloop, sim, seed):
    d = c_vs_kernel(cloop, sim, paper_gains("nftsmc-leso"), seed)
    assert d["status_equal"] == 1.0  # both DONE after the same number of steps
    assert d["itse"] <= RTOL, d
    assert d["me"] <= RTOL, d
    assert d["max_abs_u"] <= RTOL, d
    assert np.all(d["itse_kernel"] > 0)


def test_c_loop_run_is_repeatable_and_complete(cloop, sim):
    run = cloop.episode(sim, paper_gains("nftsmc-leso"), 0)
    status, k, _, acc1 = run()
    first = acc1.copy()
    status2, k2, _, acc2 = run()
    assert (status, k) == (status2, k2) == (K.DONE, sim.config.n_steps)
    np.testing.assert_array_equal(first, acc2)
    assert acc2[K.A_TDIV] == pytest.approx(sim.config.horizon)
