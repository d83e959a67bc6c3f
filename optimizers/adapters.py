"""Adapters for the shapes researchers already have, run behind ask/tell.

* :func:`from_minimize` -- a scipy-style ``minimize(fun, bounds, budget, seed)`` that calls
  ``fun(x) -> float`` itself;
* :func:`from_ioh` -- an IOHexperimenter-style algorithm ``alg(problem)`` that calls
  ``problem(x) -> float`` and reads ``problem.bounds.lb/ub``, ``problem.meta_data``,
  ``problem.state.evaluations`` and friends.

Both return a factory ``(dim, budget, seed, **params) -> Optimizer`` to ``optimizers.register``
or to name as ``module:attr`` (a plug-in, so it runs guarded). The foreign loop runs in a worker
thread through :class:`optimizers._inverted.InvertedLoop` (the machinery of the SB3 bandits):
each call of ``fun``/``problem`` is one ask of one point (the unit cube ``[0, 1]^d``; the
objective's own box is the caller's business, as for every optimizer here), blocking until
the matching tell. The foreign code's draws from Python's ``random`` and numpy's global
generator happen inside an :class:`~optimizers._sandbox.RNGSandbox` seeded from the
optimizer's seed, so a run is reproducible even for code that uses ``np.random``; the integer
``seed`` handed to the foreign code is drawn from the optimizer's own generator too.

Budget: the foreign code is given the budget; when it is used up, the worker's next call of
``fun`` raises a private ``BaseException`` that ends the foreign loop. A foreign loop that
returns before the budget is restarted with the remaining budget and a new seed (as the
built-in optimizers restart); one that returns without a single evaluation, or raises, ends
the run with a ``RuntimeError`` naming it (a plug-in's guard reports it as a PluginError).
"""

from __future__ import annotations

import inspect
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np

from ._inverted import InvertedLoop
from ._sandbox import RNGSandbox
from .base import Optimizer

__all__ = ["from_minimize", "from_ioh", "LoopOptimizer", "IOHProblemView"]


class LoopOptimizer(Optimizer):
    """Ask/tell over a foreign loop ``run(f, budget, seed, dim)`` that calls ``f(x) -> float``
    (one point ``x`` of shape ``(dim,)`` in the unit cube) until it returns; see the module
    docstring. ``label`` names the foreign code in errors and in the worker thread."""

    picklable = False
    invariance = "none"

    def __init__(self, dim, budget, seed, run: Callable[[Callable, int, int, int], Any],
                 label: str):
        super().__init__(dim, budget, seed)
        self._run = run
        self.label = label
        self._sandbox = RNGSandbox(int(self.rng.integers(1, 2**31 - 1)))
        self._loop: InvertedLoop | None = None
        self._loop_evals = 0
        self.restarts = 0

    @property
    def batch_size(self) -> int:
        return 1

    def __getstate__(self):
        raise TypeError(f"{type(self).__name__} cannot be pickled (it drives a live thread); "
                        "save the evaluation log and use optimizers.replay(factory, log)")

    def _start(self) -> None:
        budget = self.budget - self.n_evals
        seed = int(self.rng.integers(0, 2**31 - 1))
        run, d, label = self._run, self.dim, self.label   # the worker never holds self

        def target(step):
            def f(x):
                x = np.asarray(x, dtype=float)
                if x.size != d:
                    raise ValueError(f"{label} called the objective with {x.size} values "
                                     f"(shape {x.shape}); the problem has {d} variables")
                return float(step(x.reshape(1, d))[0])
            return run(f, budget, seed, d)

        self._loop = InvertedLoop(target, name=f"loop-{self.label}", sandbox=self._sandbox)
        self._loop_evals = 0

    def _ask(self) -> np.ndarray:
        if self._loop is None:
            self._start()
        X = self._loop.request()
        while X is None:                      # the foreign loop returned or raised
            loop = self._loop
            if loop.error is not None:
                raise RuntimeError(f"{self.label} raised after {self.n_evals} of {self.budget} "
                                   f"evaluations: {type(loop.error).__name__}: "
                                   f"{loop.error}") from loop.error
            if self._loop_evals == 0:
                raise RuntimeError(f"{self.label} returned without evaluating anything "
                                   f"({self.n_evals} of {self.budget} evaluations made)")
            self.restarts += 1
            self._start()
            X = self._loop.request()
        return X

    def _tell(self, U, costs) -> None:
        self._loop_evals += len(costs)
        if self.n_evals >= self.budget:
            self.close()
        else:
            self._loop.reply(costs)

    def close(self) -> None:
        if self._loop is not None:
            self._loop.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from __del__
            pass


def _accepts(fn, name: str) -> bool:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    return name in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def _label(obj) -> str:
    return getattr(obj, "__qualname__", None) or type(obj).__qualname__


# ================================================================================================
# scipy-style minimize
# ================================================================================================
def from_minimize(minimize_fn: Callable, *, name: str | None = None) -> Callable[..., Optimizer]:
    """A factory running ``minimize_fn(fun, bounds, budget, seed, **params)`` behind ask/tell.

    ``fun(x) -> float`` takes one point ``x`` (shape ``(d,)``); ``bounds`` is the unit cube as
    ``[(0.0, 1.0)] * d`` (scipy's sequence-of-pairs form); ``budget`` the evaluations it may use;
    ``seed`` an int. Its return value is ignored (the best evaluated point is recorded here).
    """
    if not callable(minimize_fn):
        raise TypeError(f"from_minimize needs a callable, got {minimize_fn!r}")
    label = name or _label(minimize_fn)

    def factory(dim, budget, seed=None, **params) -> Optimizer:
        def run(f, left, s, d):
            return minimize_fn(f, [(0.0, 1.0)] * d, left, s, **params)

        return LoopOptimizer(dim, budget, seed, run, label)

    factory.__qualname__ = factory.__name__ = f"from_minimize({label})"
    factory.__doc__ = f"{label} (scipy-style minimize) behind ask/tell"
    return factory


# ================================================================================================
# IOHexperimenter-style algorithms
# ================================================================================================
class IOHProblemView:
    """What an IOH algorithm sees of a problem (the attributes of ``ioh.problem.RealSingle
    Objective`` that algorithms read), for the unit cube of ``dim`` variables, minimised,
    optimum unknown. ``problem(x)`` returns the cost (``problem(X)`` for 2-D ``X``: a list of
    costs, one call per row); ``problem.state`` counts evaluations and tracks the best."""

    def __init__(self, f: Callable[[np.ndarray], float], dim: int, name: str = "quadatt"):
        self._f = f
        self.bounds = SimpleNamespace(lb=np.zeros(dim), ub=np.ones(dim))
        self.meta_data = SimpleNamespace(n_variables=dim, name=name, problem_id=0, instance=1,
                                         optimization_type=SimpleNamespace(name="MIN"),
                                         final_target=-np.inf)
        self.optimum = SimpleNamespace(x=np.full(dim, np.nan), y=np.nan)
        self.state = SimpleNamespace(evaluations=0, current_best=SimpleNamespace(x=None, y=np.inf),
                                     current_best_internal=None, optimum_found=False,
                                     final_target_found=False)
        self.constraints = []

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        if x.ndim == 2:
            return [self(row) for row in x]
        y = self._f(x)
        st = self.state
        st.evaluations += 1
        if y < st.current_best.y:
            st.current_best = SimpleNamespace(x=x.copy(), y=y)
        return y


def from_ioh(alg_factory: Callable, *, name: str | None = None) -> Callable[..., Optimizer]:
    """A factory running the IOH-style algorithm ``alg_factory(budget=..., [seed=...],
    **params)(problem)`` behind ask/tell (``seed`` is passed only if the factory takes it; a
    class such as the random search of ioh's documentation, ``RandomSearch(budget)``, works as
    is). ``problem`` is an :class:`IOHProblemView` of the unit cube."""
    if not callable(alg_factory):
        raise TypeError(f"from_ioh needs a callable, got {alg_factory!r}")
    label = name or _label(alg_factory)
    takes_seed = _accepts(alg_factory, "seed")

    def factory(dim, budget, seed=None, **params) -> Optimizer:
        def run(f, left, s, d):
            kw = {"budget": left, **params}
            if takes_seed:
                kw["seed"] = s
            return alg_factory(**kw)(IOHProblemView(f, d, label))

        return LoopOptimizer(dim, budget, seed, run, label)

    factory.__qualname__ = factory.__name__ = f"from_ioh({label})"
    factory.__doc__ = f"{label} (IOH-style algorithm) behind ask/tell"
    return factory
