"""Search quality on analytic functions (seeds fixed; thresholds in docs/optimizers.md)."""

from __future__ import annotations

import numpy as np
import pytest

import optimizers
from tests.optimizers.opt_helpers import DIM, shifted_sphere

SEEDS = (0, 1, 2)


def best_costs(name, budget=2000, seeds=SEEDS, **kw):
    return np.array([optimizers.minimize(shifted_sphere, optimizers.make(
        name, dim=DIM, budget=budget, seed=s, **kw)).cost for s in seeds])


def test_cmaes_solves_sphere_to_1e8_within_4000_and_leaves_global_rng_alone():
    state = np.random.get_state()
    opt = optimizers.make("cmaes", dim=DIM, budget=4000, seed=1)
    res = optimizers.minimize(lambda X: np.sum((X - 0.3) ** 2, axis=1), opt)
    after = np.random.get_state()
    assert res.cost < 1e-8
    assert np.array_equal(state[1], after[1]) and state[2:] == after[2:]
    first = int(np.argmax(res.history < 1e-8))
    assert first < 4000
    assert np.allclose(res.x, 0.3, atol=1e-3)


# Thresholds on the 12-D shifted sphere (optimum linspace(0.2, 0.8, 12)), budget 2000, seeds
# 0-2, every seed must pass. Measured (5 seeds, budget 2000): cmaes 1e-12..3e-11, cmaes-ipop
# 1e-12..2.5e-11, de 6e-4..4e-3, foa-direct 2.5e-4..6.8e-4, afoa-direct 2.6e-4..5.7e-4,
# afoa-direct-scaled 3.5e-4..5.6e-4, foa-direct-shrink 2.6e-6..4.5e-6, iga 5.4e-4..2.4e-3,
# afoa 0.22..1.1, afoa-scaled 0.23..0.75, random 0.21..0.31.
THRESHOLDS = {"cmaes": 1e-9, "cmaes-ipop": 1e-9, "de": 1e-2, "afoa-direct": 2e-3,
              "foa-direct": 2e-3, "afoa-direct-scaled": 2e-3, "iga": 1e-2,
              "foa-direct-shrink": 1e-4, "one-plus-one-es": 1e-12, "nelder-mead": 1e-10}


@pytest.mark.parametrize("name", sorted(THRESHOLDS))
def test_reaches_documented_threshold_on_shifted_sphere(name):
    costs = best_costs(name)
    assert np.all(costs < THRESHOLDS[name]), costs


def test_afoa_faithful_encoding_is_weak_but_bounded_and_beaten_by_direct():
    # Pan's 1/Dist encoding with h_min = 1 cannot resolve u > ~0.5 (step in u ~ h/Dist^2):
    # documented threshold 1.5, and the direct encoding with the same step law is far better.
    afoa = best_costs("afoa")
    direct = best_costs("afoa-direct")
    assert np.all(afoa < 1.5), afoa
    assert np.all(direct < afoa / 100), (direct, afoa)


def test_cmaes_beats_random_search():
    cm = best_costs("cmaes")
    rnd = best_costs("random")
    assert np.all(rnd > 0.1), rnd                 # random search: ~0.2-0.3 at budget 2000
    assert np.all(cm < 1e-6 * rnd.min()), (cm, rnd)


def test_eq48_step_law_both_bestsmell_readings():
    from optimizers.foa import FOAParams, afoa_step

    inv, cost = FOAParams(step="adaptive"), FOAParams(step="adaptive", smell="cost")
    e100 = np.exp(-0.2)                      # exp(-tau (T/T_max)^mu) at T = T_max
    assert afoa_step(inv, 0.01, 100) == pytest.approx(0.8 * 0.01 * e100 + 1.0, rel=1e-14)
    assert afoa_step(cost, 0.01, 100) == pytest.approx(0.8 / 0.01 * e100 + 1.0, rel=1e-14)
    assert afoa_step(cost, 0.0, 100) == 1e3                  # capped at h_max
    assert afoa_step(inv, np.inf, 1) == pytest.approx(0.8 * np.exp(-0.2 * 0.01**10) + 1.0)
    # in a run, each ask uses h from the kept best after the previous iteration, T from 1
    for reading in ("inverse", "cost"):
        opt = optimizers.make("afoa", dim=DIM, budget=400, seed=4, smell=reading)
        for T in range(1, 11):
            U = opt.ask()
            c_best = opt.swarm_cost if T > 1 else np.inf
            assert opt.h == afoa_step(opt.params, c_best, T)
            opt.tell(U, shifted_sphere(U) * 0.1)
        assert opt.T == 10
