"""The ask/tell contract, parametrized over EVERY registered optimizer."""

from __future__ import annotations

import importlib.util
import pickle

import numpy as np
import pytest

import optimizers
from tests.optimizers.opt_helpers import (
    DIM,
    FUNCTIONS,
    RL_NAMES,
    SLOW_NAMES,
    budget_for,
    is_peer,
    run,
    shifted_sphere,
)

NAMES = optimizers.available()

# one out-of-range static parameter per registered optimizer (a new one must add its own)
BAD_PARAM = {
    "foa": {"R": -1.0},
    "foa-direct": {"R": 0.0},
    "afoa": {"w_m": 1.5},
    "afoa-direct": {"tau": 0.0},
    "afoa-scaled": {"scale": "median"},
    "afoa-direct-scaled": {"best_smell": "mean"},
    "foa-direct-shrink": {"r0": 0.0},
    "iga": {"eta_c": -1.0},
    "random": {"batch": 0},
    "sobol": {"batch": 0},
    "cmaes": {"sigma0": 0.0},
    "cmaes-ipop": {"incpopsize": 0.5},
    "de": {"F": 3.0},
    "one-plus-one-es": {"sigma0": -1.0},
    "nelder-mead": {"step": 2.0},
    "ppo": {"learning_rate": -1.0},
    "sac": {"hidden": ()},
    "td3": {"n_epochs": 0},
    "ng:NGOpt": {"batch": 0},
    "ng:TwoPointsDE": {"batch": 0},
    "ng:PSO": {"batch": 0},
    "optuna:tpe": {"batch": 0},
    "optuna:cmaes": {"batch": 0},
    "optuna:gp": {"batch": 0},
}


HAVE_SB3 = importlib.util.find_spec("stable_baselines3") is not None
PICKLABLE = [n for n in NAMES if optimizers.registry.spec(n).factory.picklable]


def make(name, seed=0, budget=None, **kw):
    if name in RL_NAMES and not HAVE_SB3:
        pytest.skip("stable-baselines3 not installed (pip install 'quad-att-env[rl]')")
    return optimizers.make(name, dim=DIM, budget=budget or budget_for(name), seed=seed, **kw)


def test_every_optimizer_has_a_bad_param_case():
    assert set(NAMES) <= set(BAD_PARAM)


@pytest.mark.parametrize("fname", sorted(FUNCTIONS))
@pytest.mark.parametrize("name", NAMES)
def test_exact_budget_and_points_in_cube(name, fname):
    f = FUNCTIONS[fname]
    budget = budget_for(name)
    with make(name, seed=3) as opt:
        asks = run(opt, f)
        assert opt.stop() == "budget"
        assert opt.n_evals == budget == sum(len(U) for U in asks)
        allU = np.concatenate(asks)
        assert allU.shape == (budget, DIM)
        assert np.all((allU >= 0.0) & (allU <= 1.0))
        u, c = opt.best_seen()
        costs = f(allU)
        assert c == costs.min()                       # the best *evaluated* point
        assert np.array_equal(u, allU[np.argmin(costs)])
        with pytest.raises(RuntimeError, match="stopped"):
            opt.ask()


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_asks_different_seed_different(name):
    with make(name, seed=11) as a, make(name, seed=11) as b, make(name, seed=12) as c:
        A, B, C = run(a, shifted_sphere), run(b, shifted_sphere), run(c, shifted_sphere)
    assert len(A) == len(B) and all(np.array_equal(x, y) for x, y in zip(A, B, strict=True))
    assert not np.array_equal(np.concatenate(A), np.concatenate(C))
    gen = np.random.default_rng(11)
    with make(name, seed=gen) as d:                    # a Generator is accepted as the seed
        D = run(d, shifted_sphere)
    assert all(np.array_equal(x, y) for x, y in zip(A, D, strict=True))


@pytest.mark.parametrize("name", NAMES)
def test_replay_restores_exactly(name):
    budget = budget_for(name)
    with make(name, seed=5) as full:
        full_asks = run(full, shifted_sphere)
        full_best = full.recommend()
    log = []
    with make(name, seed=5) as part:
        while part.n_evals < budget // 2:
            U = part.ask()
            c = shifted_sphere(U)
            part.tell(U, c)
            log.append((np.array(U), c))
    with optimizers.replay(lambda: make(name, seed=5), log) as resumed:
        rest = run(resumed, shifted_sphere)
        best = resumed.recommend()
    asks = [U for U, _ in log] + rest
    assert len(part.log) == len(log) and all(
        np.array_equal(a, b) and np.array_equal(c, d)
        for (a, c), (b, d) in zip(part.log, log, strict=True))
    assert len(asks) == len(full_asks)
    assert all(np.array_equal(x, y) for x, y in zip(asks, full_asks, strict=True))
    assert np.array_equal(best[0], full_best[0]) and best[1] == full_best[1]


def test_replay_refuses_a_diverging_log():
    log = []
    with make("de", seed=1) as opt:
        U = opt.ask()
        log.append((U + 0.0, shifted_sphere(U)))
    log[0][0][0, 0] = 0.123456
    with pytest.raises(ValueError, match="replay diverged at batch 0"):
        optimizers.replay(lambda: make("de", seed=1), log)


@pytest.mark.parametrize("name", PICKLABLE)
def test_pickle_mid_run_continues_exactly(name):
    opt = make(name, seed=8)
    run(opt, shifted_sphere, n_evals_max=budget_for(name) // 2)
    U = opt.ask()                                      # pickle with an ask pending, too
    blob = pickle.dumps(opt)
    copy = pickle.loads(blob)
    state = optimizers.Optimizer.from_state(opt.state_dict())
    for o in (opt, copy, state):
        o.tell(U, shifted_sphere(U))
    ra, rb, rc = run(opt, shifted_sphere), run(copy, shifted_sphere), run(state, shifted_sphere)
    assert len(ra) == len(rb) == len(rc) > 0
    assert all(np.array_equal(x, y) and np.array_equal(x, z)
               for x, y, z in zip(ra, rb, rc, strict=True))
    assert opt.recommend()[1] == copy.recommend()[1] == state.recommend()[1]
    assert np.array_equal(opt.recommend()[0], copy.recommend()[0])


@pytest.mark.parametrize("name", [n for n in NAMES if n not in PICKLABLE])
def test_unpicklable_refuse_pickle_and_point_to_replay(name):
    with make(name, seed=0) as opt:
        opt.tell(U := opt.ask(), shifted_sphere(U))
        with pytest.raises(TypeError, match="replay"):
            pickle.dumps(opt)
        with pytest.raises(TypeError, match="replay"):
            opt.state_dict()


@pytest.mark.parametrize("name", NAMES)
def test_strict_tell(name):
    with make(name, seed=0) as opt:
        assert opt.stop() == ""
        with pytest.raises(ValueError, match="without a pending ask"):
            opt.tell(np.zeros((1, DIM)), np.zeros(1))
        U = opt.ask()
        k = U.shape[0]
        c = shifted_sphere(U)
        with pytest.raises(ValueError, match=r"shape of the last ask"):
            opt.tell(U[:, :-1], c)
        with pytest.raises(ValueError, match=r"shape of the last ask"):
            opt.tell(np.vstack([U, U]), np.concatenate([c, c]))
        with pytest.raises(ValueError, match=r"costs\) must have shape"):
            opt.tell(U, c[:-1] if k > 1 else np.zeros(2))
        bad = c.copy()
        bad[-1] = np.nan
        with pytest.raises(ValueError, match=r"must be finite; rows \[%d\] are \[nan\]" % (k - 1)):
            opt.tell(U, bad)
        bad[-1] = np.inf
        with pytest.raises(ValueError, match="must be finite"):
            opt.tell(U, bad)
        other = np.array(U)
        other[0, 0] = 0.5 if other[0, 0] != 0.5 else 0.25
        with pytest.raises(ValueError, match=r"rows \[0\] differ from the last ask"):
            opt.tell(other, c)
        with pytest.raises(RuntimeError, match="twice without tell"):
            opt.ask()
        assert opt.n_evals == 0
        opt.tell(U, c)                                 # the good tell still works
        assert opt.n_evals == k
        with pytest.raises(ValueError, match="without a pending ask"):
            opt.tell(U, c)                             # a second tell for one ask
        assert opt.n_evals == k


@pytest.mark.parametrize("name", NAMES)
def test_constructor_refuses_bad_input_before_work(name):
    with pytest.raises(ValueError, match="dim must be >= 1, got 0"):
        optimizers.make(name, dim=0, budget=10, seed=0)
    with pytest.raises(ValueError, match="budget must be >= 1, got 0"):
        optimizers.make(name, dim=DIM, budget=0, seed=0)
    with pytest.raises(TypeError, match="no_such_param"):
        optimizers.make(name, dim=DIM, budget=10, seed=0, no_such_param=1)
    (k, v), = BAD_PARAM[name].items()
    with pytest.raises(ValueError, match=k):
        optimizers.make(name, dim=DIM, budget=10, seed=0, **{k: v})


@pytest.mark.parametrize("name", NAMES)
def test_minimize_calls_objective_once_per_ask(name):
    calls = []

    def f(X):
        calls.append(np.array(X))
        return shifted_sphere(X)

    infos = []
    opt = make(name, seed=2)
    res = optimizers.minimize(f, opt, callback=infos.append)
    assert res.n_calls == len(calls) == opt.n_asks == len(infos)
    assert res.n_evals == opt.n_evals == budget_for(name) == sum(len(X) for X in calls)
    assert [i.n_evals for i in infos] == list(np.cumsum([len(X) for X in calls]))
    assert res.history.shape == (res.n_evals,)
    assert np.all(np.diff(res.history) <= 0)
    assert res.history[-1] == res.cost == min(i.best_cost for i in infos)
    assert res.stop == "budget"
    assert all(X.shape[1] == DIM for X in calls)


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("name", NAMES)
def test_plateaus_and_ties_run_to_budget_without_warnings(name):
    budget = 11 if name == "optuna:gp" else 40 if name in SLOW_NAMES or is_peer(name) else 500
    for f in (lambda X: np.ones(len(X)), lambda X: np.round(3.0 * np.sum(X, axis=1))):
        with make(name, seed=0, budget=budget) as opt:
            res = optimizers.minimize(f, opt)
        assert res.n_evals == budget and np.isfinite(res.cost)
