"""``recommend()``: the point each method would return (optimizers/base.py's table), kept apart
from ``best_seen()`` (the best evaluated point, the base class's record)."""

from __future__ import annotations

import numpy as np
import pytest

import optimizers
from tests.optimizers.opt_helpers import DIM, SLOW_NAMES, budget_for, run, shifted_sphere

OWN = ("cmaes", "cmaes-ipop")              # recommend their mean
NG = [n for n in optimizers.available() if n.startswith("ng:")]
BEST_SEEN = [n for n in optimizers.available()
             if n not in OWN and n not in NG and n not in SLOW_NAMES]


def _run(name, budget=None, seed=4):
    opt = optimizers.make(name, dim=DIM, budget=budget or budget_for(name), seed=seed)
    asks = run(opt, shifted_sphere)
    return opt, np.concatenate(asks)


@pytest.mark.parametrize("name", OWN)
def test_cmaes_recommends_its_mean_in_the_cube_with_no_cost_when_never_evaluated(name):
    opt, allU = _run(name, budget=60)
    try:
        mean = np.clip(np.array(opt.es.result.xfavorite, dtype=float), 0.0, 1.0)
        u, c = opt.recommend()
        np.testing.assert_array_equal(u, mean)
        assert not any(np.array_equal(u, r) for r in allU) and c is None
        b, cb = opt.best_seen()               # the best evaluated point is kept apart
        assert cb == shifted_sphere(allU).min() and not np.array_equal(b, u)
    finally:
        opt.close()


def test_cmaes_recommendation_follows_the_mean_during_the_run():
    opt = optimizers.make("cmaes", dim=DIM, budget=80, seed=1)
    means = []
    while not opt.stop():
        U = opt.ask()
        opt.tell(U, shifted_sphere(U))
        means.append(opt.recommend()[0])
    assert len({m.tobytes() for m in means}) > 3          # it moves with the distribution
    # the last full generation's mean, pycma's own after its tell
    np.testing.assert_array_equal(means[-1], np.clip(opt.es.result.xfavorite, 0, 1))


def test_cmaes_after_a_restart_recommends_the_mean_the_last_distribution_ended_with():
    opt = optimizers.make("cmaes", dim=2, budget=5000, seed=0)
    while not opt.stop():
        U = opt.ask()
        es = opt.es
        opt.tell(U, np.sum((U - 0.5) ** 2, axis=1))     # converges: pycma's tolx restarts it
        if opt.es is None:
            break
    assert opt.restarts == 1 and opt.es is None and not opt.stop()
    u, c = opt.recommend()
    np.testing.assert_array_equal(u, np.clip(es.result.xfavorite, 0.0, 1.0))
    assert np.abs(u - 0.5).max() < 1e-4 and c is None
    # the new distribution (centred on a random x0) is no answer until it has been told: after
    # its first ask, and after a last batch the budget cuts short (never told), the old mean
    opt.ask()
    assert opt.es is not None and not np.allclose(opt.es.mean, 0.5, atol=1e-3)
    np.testing.assert_array_equal(opt.recommend()[0], u)


def test_cmaes_whose_only_batch_the_budget_cut_recommends_its_best_seen():
    opt = optimizers.make("cmaes", dim=3, budget=4, seed=0)      # popsize 7 > budget
    U = opt.ask()
    assert len(U) == 4
    opt.tell(U, np.sum((U - 0.3) ** 2, axis=1))                  # not told to pycma
    u, c = opt.recommend()
    bu, bc = opt.best_seen()
    np.testing.assert_array_equal(u, bu)
    assert c == bc


@pytest.mark.parametrize("name", NG)
def test_nevergrad_recommends_provide_recommendation(name):
    pytest.importorskip("nevergrad")
    opt, allU = _run(name, budget=60, seed=2)
    with opt._library_call():
        direct = np.clip(opt.ng.provide_recommendation().value, 0.0, 1.0)
    u, c = opt.recommend()
    np.testing.assert_array_equal(u, direct)
    hit = [i for i, r in enumerate(allU) if np.array_equal(r, u)]
    assert c == (shifted_sphere(allU[hit[:1]])[0] if hit else None)


@pytest.mark.parametrize("name", BEST_SEEN)
def test_every_other_builtin_recommends_its_best_seen(name):
    opt, allU = _run(name, seed=3)
    try:
        u, c = opt.recommend()
        costs = shifted_sphere(allU)
        assert c == costs.min()
        np.testing.assert_array_equal(u, allU[np.argmin(costs)])
    finally:
        opt.close()


class _ClaimsAPoint:
    """A plug-in whose own recommend() names a point it never asked."""

    def __init__(self, dim, budget, seed):
        self.inner = optimizers.make("random", dim=dim, budget=budget, seed=seed)
        self.batch_size = self.inner.batch_size

    def ask(self):
        return self.inner.ask()

    def tell(self, U, costs):
        self.inner.tell(U, costs)

    def recommend(self):
        return np.full(self.inner.dim, 0.5), -1.0


def claims_a_point(dim, budget, seed):
    return _ClaimsAPoint(dim, budget, seed)


def test_a_plugin_is_recommended_by_the_guard_on_its_best_seen():
    opt = optimizers.make("tests.optimizers.test_recommend:claims_a_point", dim=DIM, budget=30,
                          seed=0)
    allU = np.concatenate(run(opt, shifted_sphere))
    u, c = opt.recommend()
    costs = shifted_sphere(allU)
    assert c == costs.min() and c != -1.0
    np.testing.assert_array_equal(u, allU[np.argmin(costs)])


def test_told_cost_is_the_mean_of_the_told_costs_or_none():
    opt = optimizers.make("random", dim=2, budget=4, seed=0, batch=2)
    U = opt.ask()
    opt.tell(U, [1.0, 2.0])
    assert opt.told_cost(U[0]) == 1.0 and opt.told_cost(U[1]) == 2.0
    assert opt.told_cost([0.123, 0.456]) is None
    opt.log.append((U, np.array([3.0, 4.0])))               # the same points told again
    assert opt.told_cost(U[0]) == 2.0 and opt.told_cost(U[1]) == 3.0


def test_recommend_before_any_tell_raises():
    for name in ("random", "cmaes"):
        opt = optimizers.make(name, dim=2, budget=10, seed=0)
        with pytest.raises(RuntimeError, match="before any tell"):
            opt.recommend()
        with pytest.raises(RuntimeError, match="before any tell"):
            opt.best_seen()
