"""Nevergrad and Optuna peers (optional extra `peers`): threads, global RNGs, names, budget."""

from __future__ import annotations

import random
import threading

import numpy as np
import pytest

import optimizers
from optimizers.registry import _REGISTRY
from tests.optimizers.opt_helpers import DIM, budget_for, run, shifted_sphere

PEERS = [n for n in optimizers.available() if n.startswith(("ng:", "optuna:"))]


def _globals():
    return random.getstate(), np.random.get_state()


def _same(a, b):
    return a[0] == b[0] and np.array_equal(a[1][1], b[1][1]) and a[1][2:] == b[1][2:]


@pytest.mark.parametrize("name", PEERS)
def test_no_thread_and_no_global_rng_change_left_behind(name):
    n0 = threading.active_count()
    before = _globals()
    with optimizers.make(name, dim=DIM, budget=budget_for(name), seed=1) as opt:
        np.random.seed(99)                      # a hostile caller between asks
        U = opt.ask()
        opt.tell(U, shifted_sphere(U))
        before = _globals()
        run(opt, shifted_sphere)
        assert opt.n_evals == budget_for(name)
        assert _same(before, _globals())
    assert threading.active_count() == n0


def test_nevergrad_any_registry_name_and_unknown_names():
    pytest.importorskip("nevergrad")
    assert "ng:NGOpt" in optimizers.available()
    assert "ng:OnePlusOne" not in optimizers.available()      # built on demand, not listed
    n0 = threading.active_count()
    for name in ("ng:OnePlusOne", "ng:Cobyla"):                # Cobyla: scipy in a thread
        with optimizers.make(name, dim=4, budget=30, seed=0) as opt:
            res = optimizers.minimize(shifted_sphere_4, opt)
        assert res.n_evals == 30 and threading.active_count() == n0
    assert optimizers.make("ng:Cobyla", dim=4, budget=5, seed=0).batch_size == 1
    with pytest.raises(ValueError, match="unknown nevergrad optimizer 'NoSuchThing'"):
        optimizers.make("ng:NoSuchThing", dim=4, budget=30, seed=0)
    with pytest.raises(ValueError, match="already registered"):
        optimizers.register("ng:NGOpt", optimizers.NevergradOptimizer)
    with pytest.raises(ValueError, match="prefix 'ng:' is already registered"):
        optimizers.register_prefix("ng:", lambda rest: None)
    assert "ng:NGOpt" in _REGISTRY


def shifted_sphere_4(X):
    return np.sum((np.asarray(X) - 0.3) ** 2, axis=1)


def test_nevergrad_best_seen_is_the_best_evaluated_point():
    pytest.importorskip("nevergrad")
    with optimizers.make("ng:NGOpt", dim=DIM, budget=60, seed=2) as opt:
        asks = run(opt, shifted_sphere)
        allU = np.concatenate(asks)
        u, c = opt.best_seen()
    assert any(np.array_equal(u, r) for r in allU) and c == shifted_sphere(allU).min()


def test_optuna_logging_is_restored():
    optuna = pytest.importorskip("optuna")
    level = optuna.logging.get_verbosity()
    with optimizers.make("optuna:tpe", dim=3, budget=12, seed=0) as opt:
        optimizers.minimize(shifted_sphere_4, opt)
    assert optuna.logging.get_verbosity() == level


def test_missing_library_names_the_extra(monkeypatch):
    import optimizers.peers as peers

    real = peers.importlib.util.find_spec
    monkeypatch.setattr(peers.importlib.util, "find_spec",
                        lambda n, *a: None if n in ("nevergrad", "optuna") else real(n, *a))
    for cls, kw in ((optimizers.NevergradOptimizer, {}), (optimizers.OptunaOptimizer, {})):
        with pytest.raises(ImportError, match=r"pip install 'quad-att-env\[peers\]'"):
            cls(3, 10, 0, **kw)


def test_an_optuna_sampler_whose_library_is_missing_names_it(monkeypatch):
    """optuna:cmaes without CyberAgent's cmaes (and optuna:gp without torch) is not listed,
    and building it says which library to install, not 'module optuna has no attribute'."""
    pytest.importorskip("optuna")
    import optimizers.peers as peers

    real = peers.importlib.util.find_spec
    monkeypatch.setattr(peers.importlib.util, "find_spec",
                        lambda n, *a: None if n in ("cmaes", "torch") else real(n, *a))
    monkeypatch.delitem(_REGISTRY, "optuna:cmaes", raising=False)
    monkeypatch.delitem(_REGISTRY, "optuna:gp", raising=False)
    assert "optuna:cmaes" not in optimizers.available()
    with pytest.raises(ImportError, match=r"cmaes is needed for the optuna:cmaes .*pip install "
                                          r"cmaes"):
        optimizers.make("optuna:cmaes", dim=3, budget=10, seed=0)
    with pytest.raises(ImportError, match=r"torch is needed for the optuna:gp .*pip install "
                                          r"torch"):
        optimizers.make("optuna:gp", dim=3, budget=10, seed=0)
    with pytest.raises(ValueError, match=r"unknown Optuna sampler 'tpee'.*'optuna:tpe'"):
        optimizers.make("optuna:tpee", dim=3, budget=10, seed=0)


def test_a_crash_inside_nevergrad_leaves_no_thread():
    # nevergrad 1.0.12 + numpy 2.x: NGOpt's metamodel raises TypeError inside ask once it
    # fits (budget 500, 12-D); its inner optimizer's thread is then unreachable from NGOpt
    pytest.importorskip("nevergrad")
    n0 = threading.active_count()
    opt = optimizers.make("ng:NGOpt", dim=DIM, budget=500, seed=0)
    try:
        optimizers.minimize(shifted_sphere, opt)
    except TypeError:
        pass
    assert threading.active_count() == n0


# ---- the plan's Nevergrad names on the shapes they meet (NumPy >= 2.4 compatibility) --------
PLAN_NG = [n for n in ("ng:NGOpt", "ng:TwoPointsDE", "ng:PSO") if n in optimizers.available()]


@pytest.mark.parametrize("budget", [60, 400, 2000])
@pytest.mark.parametrize("name", PLAN_NG)
def test_plan_nevergrad_names_run_12d_at_plan_budgets_with_batch_asks(name, budget):
    import threading

    n0 = threading.active_count()
    opt = optimizers.make(name, dim=12, budget=budget, seed=0)
    res = optimizers.minimize(lambda X: ((X - 0.3) ** 2).sum(axis=1), opt)
    assert res.n_evals == budget and res.n_calls == -(-budget // 8)   # batches of 8
    assert res.cost < 12 * 0.3**2                                     # better than the corner
    assert threading.active_count() == n0


@pytest.mark.skipif("ng:NGOpt" not in optimizers.available(), reason="needs nevergrad")
def test_the_metamodel_shim_is_needed_and_scoped(monkeypatch):
    import contextlib

    from nevergrad.optimization import metamodel

    from optimizers import peers

    def run():
        return optimizers.minimize(lambda X: ((X - 0.3) ** 2).sum(axis=1),
                                   optimizers.make("ng:NGOpt", dim=12, budget=400, seed=0))

    run()
    assert "float" not in vars(metamodel)            # removed after the calls
    if np.lib.NumpyVersion(np.__version__) >= "2.4.0":
        monkeypatch.setattr(peers, "_numpy_compat", contextlib.nullcontext)
        with pytest.raises(TypeError, match="0-dimensional arrays"):
            run()
    assert peers._float_compat(np.array([2.5])) == 2.5 and peers._float_compat("3") == 3.0
