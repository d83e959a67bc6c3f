"""Registry, Box, minimize, and the no-import rule of the optimizers package."""

from __future__ import annotations

import ast
import pathlib

import numpy as np
import pytest

import optimizers
from optimizers import Box
from optimizers.registry import _REGISTRY
from tests.optimizers.opt_helpers import DIM, shifted_sphere


def test_available_lists_every_required_name():
    required = {"foa", "foa-direct", "afoa", "afoa-direct", "iga", "random", "sobol", "cmaes",
                "de", "one-plus-one-es", "nelder-mead", "ppo", "sac", "td3"}
    assert required <= set(optimizers.available())


def test_register_refuses_duplicates_and_make_uses_defaults():
    with pytest.raises(ValueError, match="'cmaes' is already registered"):
        optimizers.register("cmaes", optimizers.Optimizer)
    try:
        optimizers.register("test-random-7", optimizers.registry.spec("random").factory, batch=7)
        opt = optimizers.make("test-random-7", dim=3, budget=20, seed=0)
        assert opt.ask().shape == (7, 3)
        assert optimizers.make("test-random-7", dim=3, budget=20, seed=0, batch=5).ask().shape \
            == (5, 3)
        with pytest.raises(ValueError, match="already registered"):
            optimizers.register("test-random-7", optimizers.registry.spec("random").factory)
    finally:
        _REGISTRY.pop("test-random-7", None)


def test_make_refuses_unknown_name_and_missing_args():
    with pytest.raises(ValueError, match=r"unknown optimizer 'nope'; available: \["):
        optimizers.make("nope", dim=2, budget=3)
    with pytest.raises(TypeError, match="needs dim"):
        optimizers.make("random", budget=3)
    with pytest.raises(TypeError, match="needs budget"):
        optimizers.make("random", dim=3)
    with pytest.raises(TypeError, match="budget must be an int"):
        optimizers.make("random", dim=3, budget=2.5)
    with pytest.raises(TypeError, match="seed must be"):
        optimizers.make("random", dim=3, budget=3, seed="x")



def test_one_integer_check_for_dim_budget_and_static_parameters():
    from optimizers.base import check_int

    assert check_int("pop_size", np.int64(5), 4) == 5 and type(check_int("n", 5, 4)) is int
    with pytest.raises(ValueError, match=r"^pop_size must be >= 4, got 3$"):
        check_int("pop_size", 3, 4)
    for bad, kind in ((2.5, "float"), (True, "bool"), ("5", "str")):
        with pytest.raises(TypeError, match=rf"^pop_size must be an int >= 4, got .* \({kind}\)$"):
            check_int("pop_size", bad, 4)
    # the same rule and message whether the int is the budget or a static parameter
    with pytest.raises(ValueError, match=r"^pop_size must be >= 4, got 3$"):
        optimizers.make("de", dim=2, budget=10, seed=0, pop_size=3)
    with pytest.raises(TypeError, match=r"^pop_size must be an int >= 4, got 30.0 \(float\)$"):
        optimizers.make("de", dim=2, budget=10, seed=0, pop_size=30.0)
    with pytest.raises(TypeError, match=r"^dim must be an int >= 1, got True \(bool\)$"):
        optimizers.make("de", dim=True, budget=10, seed=0)
    assert optimizers.make("de", dim=np.int64(2), budget=np.int64(10), seed=0).budget == 10

def test_box_maps_linear_and_log_and_round_trips():
    box = Box(["a", "b", "c"], [0.0, 1e-3, -2.0], [10.0, 1e3, 2.0], log=[False, True, False])
    u = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.5, 0.5, 0.25]])
    x = box.from_unit(u)
    assert np.allclose(x, [[0.0, 1e-3, -2.0], [10.0, 1e3, 2.0], [5.0, 1.0, -1.0]])
    assert np.allclose(box.to_unit(x), u)
    assert box.dim == 3 and box.names == ("a", "b", "c")


@pytest.mark.parametrize("kw, msg", [
    (dict(names=["a", "a"], lower=[0, 0], upper=[1, 1]), "unique"),
    (dict(names=["a"], lower=[1.0], upper=[1.0]), r"lower < upper; violated for \['a'\]"),
    (dict(names=["a", "b"], lower=[0.0], upper=[1.0, 1.0]), "must have 2 entries"),
    (dict(names=["a"], lower=[0.0], upper=[1.0], log=True), r"lower > 0; violated for \['a'\]"),
    (dict(names=["a"], lower=[0.0], upper=[np.inf]), "finite"),
    (dict(names=[], lower=[], upper=[]), "at least one"),
])
def test_box_refuses_bad_input(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Box(**kw)


def test_minimize_hands_box_coordinates_and_returns_box_x():
    box = Box([f"k{i}" for i in range(4)], [1.0] * 4, [100.0] * 4, log=True)
    target = np.array([2.0, 5.0, 20.0, 50.0])
    seen = []

    def f(X):
        seen.append(X)
        return np.sum(np.log(X / target) ** 2, axis=1)

    opt = optimizers.make("cmaes", box=box, budget=1500, seed=0)
    assert opt.box is box and opt.dim == 4
    res = optimizers.minimize(f, opt)
    allX = np.concatenate(seen)
    assert np.all((allX >= 1.0 - 1e-12) & (allX <= 100.0 + 1e-12))
    assert np.allclose(res.x, target, rtol=1e-3)
    assert np.allclose(box.from_unit(res.u), res.x)
    # dim may be the Box itself, too
    assert optimizers.make("de", dim=box, budget=10, seed=0).box is box


def test_minimize_refuses_non_finite_costs_naming_the_row():
    def f(X):
        c = shifted_sphere(X)
        c[3] = np.nan
        return c

    with pytest.raises(ValueError, match=r"non-finite cost nan at row 3"):
        optimizers.minimize(f, optimizers.make("random", dim=DIM, budget=100, seed=0))
    with pytest.raises(ValueError, match=r"objective returned shape \(3,\), expected \(50,\)"):
        optimizers.minimize(lambda X: np.zeros(3),
                            optimizers.make("random", dim=DIM, budget=100, seed=0))


def test_minimize_callback_can_stop_and_history_is_best_so_far():
    opt = optimizers.make("de", dim=DIM, budget=301, seed=0)
    res = optimizers.minimize(shifted_sphere, opt, callback=lambda info: info.n_evals >= 90)
    assert res.stop == "callback" and res.n_evals == 90 and res.n_calls == 3
    assert res.history.shape == (90,)
    assert res.history[-1] == res.cost


def test_truncated_last_batch_and_exact_count_for_tiny_budgets():
    for name in ("cmaes", "de", "iga", "afoa", "sobol", "nelder-mead"):
        for budget in (1, 2, 7):
            opt = optimizers.make(name, dim=3, budget=budget, seed=0)
            res = optimizers.minimize(lambda X: np.sum(X**2, axis=1), opt)
            assert res.n_evals == budget == opt.n_evals, (name, budget)


def test_dim_one_works():
    for name in ("cmaes", "de", "iga", "afoa", "foa-direct", "one-plus-one-es", "sobol",
                 "nelder-mead"):
        res = optimizers.minimize(lambda X: (X[:, 0] - 0.7) ** 2,
                                  optimizers.make(name, dim=1, budget=200, seed=0))
        assert res.n_evals == 200


def test_package_never_imports_quad_att_env_or_experiments():
    pkg = pathlib.Path(optimizers.__file__).parent
    for path in pkg.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            mods = []
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                mods = [node.module or ""]
            for m in mods:
                assert m.split(".")[0] not in {"quad_att_env", "experiments"}, (path, m)


def test_optimizer_with_a_box_pickles_and_continues():
    import pickle

    box = Box(["a", "b"], [1.0, -1.0], [10.0, 1.0], log=[True, False])
    opt = optimizers.make("iga", box=box, budget=100, seed=0)
    U = opt.ask()
    opt.tell(U, np.sum(U, axis=1))
    copy = pickle.loads(pickle.dumps(opt))
    assert copy.box == box and np.array_equal(copy.ask(), opt.ask())


def test_missing_sb3_names_the_extra(monkeypatch):
    import optimizers.rl as rl

    real = rl.importlib.util.find_spec
    monkeypatch.setattr(rl.importlib.util, "find_spec",
                        lambda n, *a: None if n == "stable_baselines3" else real(n, *a))
    with pytest.raises(ImportError, match=r"pip install 'quad-att-env\[rl\]'"):
        optimizers.make("ppo", dim=3, budget=10, seed=0)


def test_wrong_ask_shape_of_a_subclass_is_a_runtime_error_not_an_assert():
    class Bad(optimizers.Optimizer):
        batch_size = 1

        def _ask(self):
            return np.zeros((2, self.dim + 1))

    with pytest.raises(RuntimeError, match=r"Bad\._ask\(\) must return shape \(k >= 1, 3\), "
                                           r"got \(2, 4\)"):
        Bad(3, 10, 0).ask()


def test_make_builds_any_prefixed_name_without_listing_it():
    from optimizers.registry import _PREFIXES, Spec

    _PREFIXES["test:"] = lambda rest: Spec(f"test:{rest}", optimizers.registry.spec(
        "random").factory, {"batch": int(rest)})
    try:
        assert optimizers.make("test:3", dim=2, budget=9, seed=0).ask().shape == (3, 2)
        assert "test:3" not in optimizers.available()
    finally:
        _PREFIXES.pop("test:")


# ---- one unit-cube map ---------------------------------------------------------------------
def test_box_is_the_core_space_map_bit_for_bit_and_near_the_old_exp_form():
    import quad_att_env

    sp = quad_att_env.make_task("paper-step", horizon=0.1).space
    box = Box(sp.names, sp.lower, sp.upper, log=sp.log)
    u = np.random.default_rng(0).random((2000, sp.dim))
    x = box.from_unit(u)
    np.testing.assert_array_equal(x, sp.from_unit(u))            # one implementation
    # the closed form lower * (upper / lower) ** u with Python floats (C pow), clipped
    i, j = 17, 3
    ref = sp.lower[j] * (sp.upper[j] / sp.lower[j]) ** float(u[i, j])
    assert x[i, j] == min(max(ref, sp.lower[j]), sp.upper[j])
    # the map Box used before (exp of the log-linear interpolation): within 8 ulp
    lo, hi = np.log(sp.lower), np.log(sp.upper)
    old = np.exp(lo + u * (hi - lo))
    assert np.max(np.abs(old - x) / np.spacing(x)) <= 8
    assert np.all((x >= sp.lower) & (x <= sp.upper))
    assert np.all(box.from_unit(np.array([[-0.5] * 12, [1.5] * 12])) == [sp.lower, sp.upper])


def test_import_optimizers_loads_nothing_until_used():
    import subprocess
    import sys

    code = ("import sys, optimizers\n"
            "a = sorted(m for m in sys.modules if m.startswith('optimizers'))\n"
            "optimizers.Box\n"
            "b = sorted(m for m in sys.modules if m.startswith('optimizers'))\n"
            "n = len(optimizers.available())\n"
            "print(a, b, 'optimizers.cmaes' in sys.modules, n > 15)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                       cwd=pathlib.Path(__file__).resolve().parents[2])
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["['optimizers']", "['optimizers',", "'optimizers.box']", "True",
                                "True"]


def test_rng_sandbox_keeps_the_callers_globals_and_its_own_stream():
    import random

    from optimizers import RNGSandbox

    sb = RNGSandbox(5)
    random.seed(1)
    np.random.seed(1)
    caller = (random.getstate(), np.random.get_state()[1].copy())
    with sb:
        a = (random.random(), np.random.random())
    np.random.random(3)                               # the caller draws in between
    with sb:
        b = (random.random(), np.random.random())
    random.seed(5)
    np.random.seed(5)
    assert a == (random.random(), np.random.random()) and b == (random.random(),
                                                                np.random.random())
    random.setstate(caller[0])
    keep = RNGSandbox()                               # no seed: save and restore only
    with keep:
        random.seed(99)
    assert random.getstate() == caller[0]
    with pytest.raises(RuntimeError, match="not re-entrant"), sb, sb:
        pass


def test_a_subclass_asking_nan_is_refused_not_passed_on():
    class NaNAsk(optimizers.RandomSearch):
        def _ask(self):
            U = super()._ask()
            U[0, 1] = np.nan
            return U

    with pytest.raises(RuntimeError, match=r"non-finite points in rows \[0\]"):
        NaNAsk(3, 10, 0).ask()
