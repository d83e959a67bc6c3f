"""Optimizer plug-ins: entry points in a real venv, module:attr names, identity, the guard,
the adapters, and a misbehaving plug-in ending its leaderboard cell as a failed row."""
from __future__ import annotations

import json
import pathlib
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

import optimizers
from optimizers.plugins import PluginError, code_identity

ROOT = pathlib.Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "quadatt-plugin-example"

# ---- a module of plug-ins, each breaking the contract in one way ----------------------------
PLUGINS = '''
import numpy as np
from optimizers.base import Optimizer
from optimizers.baselines import RandomSearch


class Small(RandomSearch):               # batches of 4
    def __init__(self, dim, budget, seed=None):
        super().__init__(dim, budget, seed, batch=4)


class Raising(Small):
    def _ask(self):
        if self.n_evals >= 4:
            raise ZeroDivisionError("bad pivot")
        return super()._ask()


class Greedy(Optimizer):                 # overrides the public ask: asks past its budget
    batch_size = 5

    def ask(self):
        return self.rng.random((5, self.dim))

    def tell(self, U, costs):
        pass


class OutOfBox(Small):
    def _ask(self):
        return super()._ask() * 1.5


class NaNs(Small):
    def _ask(self):
        U = super()._ask()
        U[1, 0] = np.nan
        return U


class WrongShape(Small):
    def _ask(self):
        return super()._ask()[:, :-1]


class Quitter(Small):
    def stop(self):
        return "converged" if self.n_evals >= 3 else ""


def not_an_optimizer(dim, budget, seed=None):
    return [0.5] * dim


def good(dim, budget, seed=None, batch=4):
    return RandomSearch(dim, budget, seed, batch=batch)
'''


@pytest.fixture
def plugmod(tmp_path, monkeypatch):
    name = f"qa_plugins_{tmp_path.name.replace('-', '_')}"
    (tmp_path / f"{name}.py").write_text(PLUGINS)
    monkeypatch.syspath_prepend(str(tmp_path))
    return name


def _sphere(X):
    return ((np.asarray(X) - 0.3) ** 2).sum(axis=1)


@pytest.mark.parametrize("attr, match", [
    ("Raising", r"raised in ask\(\): .*ZeroDivisionError: bad pivot"),
    ("Greedy", r"asked 5 points with 2 evaluations of its budget left \(budget broken\)"),
    ("OutOfBox", r"outside the unit cube \[0, 1\]\^3"),
    ("NaNs", r"non-finite points in rows \[1\]"),
    ("WrongShape", r"shape \(k >= 1, 3\), got \(4, 2\)"),
    ("Quitter", r"stopped \('converged'\) before its budget"),
])
def test_a_misbehaving_plugin_ends_its_run_with_a_clear_error(plugmod, attr, match):
    opt = optimizers.make(f"{plugmod}:{attr}", dim=3, budget=12, seed=0)
    with pytest.raises(PluginError, match=f"plug-in '{plugmod}:{attr}'") as e:
        optimizers.minimize(_sphere, opt)
    assert e.match(match)


def test_a_factory_returning_something_else_and_bad_names_are_refused(plugmod):
    with pytest.raises(PluginError, match="returned list, not an optimizer"):
        optimizers.make(f"{plugmod}:not_an_optimizer", dim=3, budget=5)
    with pytest.raises(ValueError, match="module 'no_such_mod_xyz' cannot be imported"):
        optimizers.make("no_such_mod_xyz:f", dim=3, budget=5)
    with pytest.raises(ValueError, match=f"'{plugmod}' has no attribute 'nope'"):
        optimizers.spec(f"{plugmod}:nope")
    with pytest.raises(ValueError, match="unknown optimizer 'nope'"):
        optimizers.spec("nope")


def test_a_good_plugin_runs_guarded_with_exact_budget_and_its_params(plugmod):
    res = optimizers.minimize(_sphere, optimizers.make(f"{plugmod}:good", dim=3, budget=10,
                                                       seed=1, batch=3))
    ref = optimizers.minimize(_sphere, optimizers.make("random", dim=3, budget=10, seed=1,
                                                       batch=3))
    assert res.n_evals == 10 and res.n_calls == 4
    np.testing.assert_array_equal(res.history, ref.history)   # the guard changes nothing


def test_identity_names_module_attr_and_the_file_hash_so_an_edit_is_a_new_contestant(plugmod,
                                                                                     tmp_path):
    ident = optimizers.identity(f"{plugmod}:good")
    p = ident["plugin"]
    path = tmp_path / f"{plugmod}.py"
    assert ident["factory"] == f"{plugmod}:good" and p["module"] == plugmod
    assert p["attr"] == "good" and p["distribution"] is None and p["version"] is None
    import hashlib
    assert p["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    json.dumps(ident)                                          # JSON-able
    path.write_text(PLUGINS + "\n# tuned\n")
    assert code_identity(plugmod, "good")["sha256"] != p["sha256"]
    # an installed distribution is named with its version (here: this project's own)
    own = optimizers.identity("optimizers.baselines:RandomSearch")["plugin"]
    assert own["distribution"] == "quad-att-env" and own["version"] is not None


def test_builtin_identity_is_the_leaderboard_params_unchanged():
    from experiments.leaderboard.plan import optimizer_params
    from optimizers import registry

    for name in optimizers.available():     # the formula before plug-ins, written out
        s = registry.spec(name)
        f = s.factory
        before = json.dumps({"factory": f"{f.__module__}.{getattr(f, '__qualname__', repr(f))}",
                             "defaults": s.defaults}, sort_keys=True, default=repr)
        assert optimizer_params(name) == before, name


# ---- adapters ----------------------------------------------------------------------------------
def _powell(fun, bounds, budget, seed):
    from scipy.optimize import minimize

    x0 = np.random.default_rng(seed).uniform(0, 1, len(bounds))
    return minimize(fun, x0, method="Powell", bounds=bounds, options={"maxfev": budget})


def _short_nm(fun, bounds, budget, seed):
    """Nelder-Mead from a random start that gives up after 25 evaluations (restarted)."""
    from scipy.optimize import minimize

    x0 = np.random.default_rng(seed).uniform(0, 1, len(bounds))
    return minimize(fun, x0, method="Nelder-Mead", bounds=bounds,
                    options={"maxfev": min(budget, 25)})


class DocsRandomSearch:
    """The random search of ioh's documentation (draws from numpy's global generator)."""

    def __init__(self, budget):
        self.budget = budget

    def __call__(self, func):
        for _ in range(self.budget):
            func(np.random.uniform(func.bounds.lb, func.bounds.ub))


def _asks(factory, seed, budget=60, dim=4):
    opt = factory(dim, budget, seed)
    out = []
    while not opt.stop():
        U = opt.ask()
        out.append(U)
        opt.tell(U, _sphere(U))
    opt.close()
    return np.concatenate(out), opt


@pytest.mark.parametrize("factory", [optimizers.from_minimize(_powell),
                                     optimizers.from_minimize(_short_nm),
                                     optimizers.from_ioh(DocsRandomSearch)],
                         ids=["powell", "restarted-nm", "ioh-docs-random-search"])
def test_adapters_exact_budget_deterministic_no_thread_globals_untouched(factory):
    n0 = threading.active_count()
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    A, opt = _asks(factory, seed=5)
    assert A.shape == (60, 4) and opt.n_evals == 60 and opt.stop() == "budget"
    assert threading.active_count() == n0
    assert np.array_equal(np.random.get_state()[1], before)   # the caller's generator untouched
    np.random.random(7)                                          # caller draws in between ...
    B, _ = _asks(factory, seed=5)
    np.testing.assert_array_equal(A, B)                         # ... same seed, same asks
    C, _ = _asks(factory, seed=6)
    assert not np.array_equal(A, C)
    assert opt.recommend()[1] == _sphere(A).min()


def test_from_minimize_restarts_when_the_foreign_loop_returns_early():
    _, opt = _asks(optimizers.from_minimize(_short_nm), seed=0, budget=80)
    assert opt.restarts >= 3


def test_adapters_report_a_foreign_loop_that_raises_or_does_nothing(plugmod):
    def raising(fun, bounds, budget, seed):
        fun(np.full(len(bounds), 0.5))
        raise ArithmeticError("diverged")

    def lazy(fun, bounds, budget, seed):
        return None

    def wrong_dim(fun, bounds, budget, seed):
        fun(np.zeros(len(bounds) + 1))

    for fn, match in ((raising, r"raising raised after 1 of 10 evaluations: ArithmeticError"),
                      (lazy, "lazy returned without evaluating anything"),
                      (wrong_dim, "called the objective with 4 values")):
        with pytest.raises(RuntimeError, match=match):
            optimizers.minimize(_sphere, optimizers.from_minimize(fn)(3, 10, 0))


def test_an_ioh_algorithm_sees_ioh_shaped_problem_state():
    seen = {}

    class Probe:
        def __init__(self, budget, seed):
            self.budget, self.rng = budget, np.random.default_rng(seed)

        def __call__(self, problem):
            seen["problem"] = problem
            seen["n"] = problem.meta_data.n_variables
            seen["lb"], seen["ub"] = problem.bounds.lb.copy(), problem.bounds.ub.copy()
            while problem.state.evaluations < self.budget:
                problem(self.rng.uniform(problem.bounds.lb, problem.bounds.ub))
            seen["evals"], seen["best"] = problem.state.evaluations, problem.state.current_best.y

    X, opt = _asks(optimizers.from_ioh(Probe), seed=2, budget=30, dim=5)
    assert seen["n"] == 5 and np.all(seen["lb"] == 0) and np.all(seen["ub"] == 1)
    # the worker is stopped inside the last call, so the state saw budget - 1 completed calls
    state = seen["problem"].state
    assert state.evaluations == 29 and opt.n_evals == 30
    assert state.current_best.y == pytest.approx(float(_sphere(X[:29]).min()))


# ---- the engine: a misbehaving plug-in is a failed row, not a crash -------------------------
def test_a_misbehaving_plugin_is_a_failed_cell_with_the_reason(plugmod):
    from experiments.leaderboard import plan
    from experiments.leaderboard.cell import run_cell
    from experiments.leaderboard.specs import TASKS

    spec = TASKS["paper-step"].with_horizon(0.2)
    cells = plan.make_cells([spec], [f"{plugmod}:NaNs", f"{plugmod}:good"], runs=1, budget=8,
                            seed=0)
    out = {c.optimizer: run_cell(c) for c in cells}
    bad = out[f"{plugmod}:NaNs"]
    assert bad["status"] == "failed"
    assert f"PluginError: plug-in '{plugmod}:NaNs'" in bad["error"]
    assert "non-finite points in rows [1]" in bad["error"]
    assert out[f"{plugmod}:good"]["status"] == "done"
    assert out[f"{plugmod}:good"]["evaluations"] == 8


# ---- the example package, installed through its entry points in a real venv -----------------
BROKEN_PYPROJECT = '''
[build-system]
requires = ["setuptools>=68"]
build-backend = "setuptools.build_meta"

[project]
name = "qa-broken-plugin"
version = "0.0.1"

[project.entry-points."quad_att_env.optimizers"]
broken-one = "qa_broken_plugin:factory"
random = "qa_broken_plugin:factory"

[tool.setuptools]
py-modules = ["qa_broken_plugin"]
'''


def test_installed_plugins_are_listed_with_distribution_and_broken_ones_apart(tmp_path):
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "pyproject.toml").write_text(BROKEN_PYPROJECT)
    (broken / "qa_broken_plugin.py").write_text("raise ImportError('needs libfoo')\n")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip",
                    str(venv)],
                   check=True, timeout=300)
    py = venv / "bin" / "python"
    # the venv sees this interpreter's packages (ours may itself be a venv: its .pth lines
    # add them, pip and setuptools included) after its own
    site = subprocess.run([str(py), "-c", "import site; print(site.getsitepackages()[0])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    import site as here
    pathlib.Path(site, "_parent.pth").write_text(
        "".join(f"import site; site.addsitedir({p!r})\n" for p in here.getsitepackages()))
    r = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps",
                        "--no-build-isolation", "--no-index", str(EXAMPLE), str(broken)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    code = textwrap.dedent("""
        import json, numpy as np, optimizers
        names = optimizers.available()
        f = lambda X: ((X - 0.3) ** 2).sum(1)
        res = optimizers.minimize(f, optimizers.make("example-compass", dim=12, budget=200,
                                                     seed=0))
        rnd = optimizers.minimize(f, optimizers.make("random", dim=12, budget=200, seed=0))
        print(json.dumps({"names": names, "broken": optimizers.broken(),
                          "compass": optimizers.identity("example-compass"),
                          "powell": optimizers.identity("example-powell"),
                          "n": res.n_evals, "cost": res.cost, "random": rnd.cost}))
    """)
    r = subprocess.run([str(py), "-c", code], capture_output=True, text=True, timeout=300,
                       cwd=tmp_path, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert {"example-compass", "example-powell", "cmaes"} <= set(out["names"])
    assert "broken-one" not in out["names"]
    assert "needs libfoo" in out["broken"]["broken-one"]
    assert "clashes" in out["broken"]["random"] or "needs libfoo" in out["broken"]["random"]
    for key, factory in (("compass", "quadatt_plugin_example.compass:CompassSearch"),
                         ("powell", "quadatt_plugin_example.powell:powell")):
        p = out[key]["plugin"]
        assert (p["factory"], p["distribution"], p["version"]) == (
            factory, "quadatt-plugin-example", "0.1.0")
    assert out["n"] == 200 and out["cost"] < out["random"]      # a real search, installed


def test_quick_leaderboard_with_a_plugin_and_random(tmp_path):
    """A module:attr plug-in (never named in the package) is ranked beside random, and the
    stored runs of both are exported for IOHanalyzer."""
    name = "quadatt_plugin_example.compass:CompassSearch"
    r = subprocess.run(
        [sys.executable, "-m", "experiments.cli", "leaderboard", "--plan", "quick",
         "--optimizers", f"{name},random",
         "--tasks", "paper-step", "--runs", "2", "--budget", "20", "--workers", "1",
         "--store", str(tmp_path / "lb.db"), "--out", str(tmp_path / "out"), "--quiet",
         "--export", "ioh", str(tmp_path / "ioh")],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
        env={"PYTHONPATH": f"{ROOT}:{EXAMPLE}", "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert "4 done, 0 failed" in r.stdout
    assert "exported 4 runs" in r.stdout
    md = (tmp_path / "out" / "leaderboard.md").read_text()
    assert f"| {name} |" in md and "| random *(reference)* |" in md
    folders = sorted(p.name for p in (tmp_path / "ioh").iterdir() if p.is_dir())
    assert folders == sorted([name.replace(":", "_"), "random"]), folders


def test_a_name_registered_by_a_preload_module_is_known_to_the_cli(tmp_path):
    """--preload is imported before the plan's names are checked: a fresh interpreter (where
    nothing registered the name beforehand) accepts an optimizer only the preload registers."""
    (tmp_path / "preload_only_reg.py").write_text(textwrap.dedent('''
        import optimizers
        from optimizers.baselines import RandomSearch
        optimizers.register("preload-only-random", RandomSearch, description="test")
    '''))
    r = subprocess.run(
        [sys.executable, "-m", "experiments.cli", "leaderboard", "--plan", "quick",
         "--optimizers", "preload-only-random", "--tasks", "paper-step", "--runs", "1",
         "--budget", "10", "--preload", "preload_only_reg", "--dry-run",
         "--store", str(tmp_path / "lb.db"), "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
        env={"PYTHONPATH": f"{ROOT}:{tmp_path}", "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert "preload-only-random" in r.stdout and "dry run: nothing was run" in r.stdout
