"""The C port of the kernel (experiments/bench/loop.c) against the compiled numba kernel.

An independent implementation of the same scheme (NFTSMC-LESO, sqrt fast path, tanh, LESO,
RK4 at 1 ms, continuous law, no torque limit) on the default configuration (2 s horizon, two
gust seeds): compiled with the kernel's tanh (``-DQUAD_OWN_TANH``) state and accumulators must
equal the kernel's to the last bit; with libm's tanh (the bench's baseline, as a C programmer
would write it) per-channel ITSE, max|e| and max|u| agree to 1e-10 relative (the two tanh
differ in their last bits).
"""
from __future__ import annotations

import shutil

import numpy as np
import pytest

from experiments.bench.baselines import C_FLAGS, OWN_TANH, CLoop, c_vs_kernel, compile_c_loop
from quad_att_env import kernel as K
from quad_att_env.params import paper_gains
from quad_att_env.sim import SimConfig, Simulator

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not found")

RTOL = 1e-10


@pytest.fixture(scope="module")
def cloop():
    c = compile_c_loop()
    assert c is not None and not c.own_tanh
    return c


@pytest.fixture(scope="module")
def cloop_own():
    c = compile_c_loop(C_FLAGS + OWN_TANH)
    assert c is not None and c.own_tanh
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
def test_c_loop_with_the_kernels_tanh_is_bit_identical(cloop_own, sim, seed):
    d = c_vs_kernel(cloop_own, sim, paper_gains("nftsmc-leso"), seed)
    assert d["status_equal"] == 1.0  # both DONE after the same number of steps
    assert d["bits"] == 0.0, d
    assert np.all(d["itse_kernel"] > 0)


@pytest.mark.parametrize("seed", [0, 7])
def test_c_loop_with_libm_tanh_agrees_to_rounding(cloop, sim, seed):
    d = c_vs_kernel(cloop, sim, paper_gains("nftsmc-leso"), seed)
    assert d["status_equal"] == 1.0
    assert d["itse"] <= RTOL, d
    assert d["me"] <= RTOL, d
    assert d["max_abs_u"] <= RTOL, d
    assert d["bits"] > 0.0  # libm's tanh is another function: the last bits move


def test_c_loop_run_is_repeatable_and_complete(cloop, sim):
    run = cloop.episode(sim, paper_gains("nftsmc-leso"), 0)
    status, k, _, acc1 = run()
    first = acc1.copy()
    status2, k2, _, acc2 = run()
    assert (status, k) == (status2, k2) == (K.DONE, sim.config.n_steps)
    np.testing.assert_array_equal(first, acc2)
    assert acc2[K.A_TDIV] == pytest.approx(sim.config.horizon)


def test_c_loop_batch_runs_each_episode_from_rest(cloop_own, sim):
    g = np.asarray(paper_gains("nftsmc-leso"), float)
    gains = np.stack([g, g * 1.1, g])
    status, k, x, acc = cloop_own.episodes(sim, gains, [3, 5, 0])()
    one = cloop_own.episode(sim, g, 0)()  # the last of the three, alone
    assert (status, k) == (one[0], one[1]) == (K.DONE, sim.config.n_steps)
    np.testing.assert_array_equal(acc, one[3])
    with pytest.raises(ValueError, match="2 gain rows for 3 seeds"):
        cloop_own.episodes(sim, gains[:2], [0, 1, 2])
