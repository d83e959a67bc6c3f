"""Each optimizer's declared invariance to the cost scale, held for every registered name."""

from __future__ import annotations

import numpy as np
import pytest

import optimizers
from tests.optimizers.opt_helpers import DIM, RL_NAMES, budget_for, run, shifted_sphere

NAMES = optimizers.available()
CLASSES = ("monotone", "scale", "none")


def positive(X):
    # > 0 so that log is defined, and no additive offset: near convergence an offset would
    # leave cost differences of one ulp, which x1000 or log can round into ties (a property of
    # floating point, not of the optimizer)
    X = np.asarray(X)
    f = shifted_sphere(X) if X.shape[1] == DIM else np.sum((X - 0.3) ** 2, axis=1)
    return np.maximum(f, 1e-300)


def asks(name, f, dim=DIM, budget=None, **kw):
    with optimizers.make(name, dim=dim, budget=budget or budget_for(name), seed=7, **kw) as o:
        return run(o, f), o


def same(A, B):
    return len(A) == len(B) and all(np.array_equal(a, b) for a, b in zip(A, B, strict=True))


@pytest.mark.parametrize("name", NAMES)
def test_declared_invariance_holds(name):
    if name in RL_NAMES:
        pytest.importorskip("stable_baselines3")
    with optimizers.make(name, dim=DIM, budget=10, seed=0) as opt:
        assert opt.invariance in CLASSES, opt.invariance
    if opt.invariance == "none":
        return
    base, _ = asks(name, positive)
    scaled, _ = asks(name, lambda X: 1000.0 * positive(X))
    assert same(base, scaled), f"{name} declares {opt.invariance!r} but x1000 changed its asks"
    if opt.invariance == "monotone":
        logged, _ = asks(name, lambda X: np.log(positive(X)))
        assert same(base, logged), f"{name} declares 'monotone' but log changed its asks"


def test_expected_classes():
    inv = {n: optimizers.make(n, dim=3, budget=10, seed=0).invariance for n in NAMES
           if n not in RL_NAMES}
    for n in ("random", "sobol", "cmaes", "cmaes-ipop", "de", "nelder-mead", "one-plus-one-es",
              "foa", "foa-direct", "foa-direct-shrink", "iga"):
        assert inv[n] == "monotone", (n, inv[n])
    assert inv["afoa-scaled"] == inv["afoa-direct-scaled"] == "scale"
    assert inv["afoa"] == inv["afoa-direct"] == "none"
    # the value-based variants say so
    assert optimizers.make("iga", dim=3, budget=10, adapt="mean").invariance == "none"
    assert optimizers.make("nelder-mead", dim=3, budget=10, ftol=1e-9).invariance == "none"


def test_as_printed_afoa_is_not_scale_invariant():
    # the finding behind afoa-scaled: eq. (48) on raw costs moves differently at x1000
    base, _ = asks("afoa", positive)
    scaled, _ = asks("afoa", lambda X: 1000.0 * positive(X))
    assert not same(base, scaled)


@pytest.mark.parametrize("name", ["cmaes", "cmaes-ipop"])
def test_cmaes_restarts_are_value_free(name):
    # enough budget in 2-D for several restarts: pycma's tolfun/tolfunhist would fire at
    # different iterations on the log or x1000 costs; only x-based criteria remain
    base, opt = asks(name, positive, dim=2, budget=3000)
    assert opt.restarts >= 2, opt.restarts
    for g in (lambda X: 1000.0 * positive(X), lambda X: np.log(positive(X))):
        assert same(base, asks(name, g, dim=2, budget=3000)[0])
    if name == "cmaes-ipop":
        assert opt.popsize > 6          # doubled at each restart (2-D default is 6)


def test_nelder_mead_restarts_are_value_free():
    base, opt = asks("nelder-mead", positive, dim=3, budget=3000)
    assert opt.restarts >= 2, opt.restarts
    for g in (lambda X: 1000.0 * positive(X), lambda X: np.log(positive(X))):
        assert same(base, asks("nelder-mead", g, dim=3, budget=3000)[0])
