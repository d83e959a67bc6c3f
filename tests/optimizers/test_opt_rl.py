"""RL (SB3) bandit optimizers: threads end, global random state untouched, determinism."""

from __future__ import annotations

import random
import threading

import numpy as np
import pytest

import optimizers
from tests.optimizers.opt_helpers import DIM, run, shifted_sphere

RL = [n for n in ("ppo", "sac", "td3") if n in optimizers.available()]

pytest.importorskip("stable_baselines3")  # skipped only if SB3 is truly missing
pytestmark = pytest.mark.rl


def _global_states():
    import torch

    return random.getstate(), np.random.get_state(), torch.get_rng_state().clone()


def _same(a, b):
    return (a[0] == b[0] and np.array_equal(a[1][1], b[1][1]) and a[1][2:] == b[1][2:]
            and bool((a[2] == b[2]).all()))


@pytest.mark.parametrize("name", RL)
def test_thread_ends_at_budget_and_globals_untouched(name):
    n0 = threading.active_count()
    before = _global_states()
    opt = optimizers.make(name, dim=DIM, budget=40, seed=1)
    U = opt.ask()
    assert threading.active_count() == n0 + 1
    opt.tell(U, shifted_sphere(U))
    np.random.random(5)       # the caller's own global draws do not change the optimizer's asks
    before = _global_states()
    run(opt, shifted_sphere)
    assert opt.stop() == "budget"
    assert threading.active_count() == n0          # exhausting the budget joined the worker
    assert _same(before, _global_states())


@pytest.mark.parametrize("name", RL)
def test_close_mid_run_and_context_manager_end_the_thread(name):
    n0 = threading.active_count()
    opt = optimizers.make(name, dim=DIM, budget=100, seed=0)
    run(opt, shifted_sphere, n_evals_max=10)
    opt.ask()                                      # a pending ask, worker blocked in step
    opt.close()
    assert threading.active_count() == n0 and opt.stop() == "closed"
    opt.close()                                    # idempotent
    with optimizers.make(name, dim=DIM, budget=100, seed=0) as opt2:
        run(opt2, shifted_sphere, n_evals_max=5)
        assert threading.active_count() == n0 + 1
    assert threading.active_count() == n0
    # an exception in the caller's loop inside minimize still ends the thread
    with pytest.raises(ValueError, match="non-finite"):
        optimizers.minimize(lambda X: np.full(len(X), np.nan),
                            optimizers.make(name, dim=DIM, budget=100, seed=0))
    assert threading.active_count() == n0


def test_same_seed_same_asks_despite_caller_global_draws():
    a = optimizers.make("sac", dim=4, budget=30, seed=3)
    b = optimizers.make("sac", dim=4, budget=30, seed=3)
    A = []
    while not a.stop():
        U = a.ask()
        A.append(U.copy())
        a.tell(U, shifted_sphere(np.tile(U, 3)))
    B = []
    while not b.stop():
        np.random.seed(123)                        # hostile caller reseeding the globals
        random.seed(5)
        U = b.ask()
        B.append(U.copy())
        b.tell(U, shifted_sphere(np.tile(U, 3)))
    assert all(np.array_equal(x, y) for x, y in zip(A, B, strict=True)) and len(A) == len(B) == 4
    assert sum(len(U) for U in A) == 30                # batches of 8, the last one cut to 6


def test_ppo_rollout_is_scaled_to_the_budget_and_asks_batches():
    opt = optimizers.make("ppo", dim=DIM, budget=2000, seed=0)
    try:
        opt.tell(U := opt.ask(), shifted_sphere(U))
        assert U.shape == (8, DIM) and opt.model.n_envs == 8
        assert opt.model.n_steps * opt.model.n_envs == 32          # evaluations per rollout
        assert opt.model.batch_size == 16
    finally:
        opt.close()


def test_reward_is_standardised_log_cost_of_the_first_batch():
    from optimizers.rl import log_reward

    assert log_reward([np.e, 1.0], 0.5, 2.0) == pytest.approx([-0.25, 0.25])
    opt = optimizers.make("sac", dim=3, budget=100, seed=0)
    try:
        U = opt.ask()
        c = np.exp(np.arange(len(U), dtype=float))                 # log costs 0..7
        opt.tell(U, c)
        assert opt.reward_m == pytest.approx(3.5) and opt.reward_s == pytest.approx(np.std(
            np.arange(8.0)))
        U = opt.ask()
        opt.tell(U, np.full(len(U), 1e9))                          # penalised: reward ~ -5
        assert opt.reward_m == pytest.approx(3.5)                  # frozen after the first batch
    finally:
        opt.close()


@pytest.mark.slow
@pytest.mark.parametrize("name", RL)
def test_beats_random_search_on_a_smooth_12d_problem(name):
    # median of 5 seeds at budget 2000 on 4 x the shifted sphere (costs ~1e-2..10)
    def f(X):
        return 4.0 * shifted_sphere(X)

    def med(n):
        return np.median([optimizers.minimize(f, optimizers.make(
            n, dim=DIM, budget=2000, seed=s)).cost for s in range(5)])

    assert med(name) < 0.8 * med("random")


@pytest.mark.parametrize("name", RL)
def test_tiny_budgets_are_exact(name):
    for budget in (1, 2, 5, 20):
        res = optimizers.minimize(lambda X: np.sum(X**2, axis=1),
                                  optimizers.make(name, dim=3, budget=budget, seed=0))
        assert res.n_evals == budget and res.n_calls == -(-budget // 8)
