"""Peer optimizers from Nevergrad and Optuna behind the same ask/tell (optional extra ``peers``).

Registry names: ``ng:<Name>`` for any name in ``nevergrad.optimizers.registry`` (``ng:NGOpt``,
``ng:TwoPointsDE``, ``ng:PSO`` are pre-registered; any other ``ng:<Name>`` is built on demand
by ``optimizers.make``), and ``optuna:tpe``, ``optuna:cmaes``, ``optuna:gp``. They are listed by
``optimizers.available()`` only when the library is installed; missing, they raise an
``ImportError`` naming the extra (``pip install 'quad-att-env[peers]'``).

Common contract, as for every optimizer here:

* the budget is exact (the base class cuts the last batch); the library is told the budget;
* seeded from ``self.rng`` only: Nevergrad's parametrization gets a ``RandomState`` and Optuna's
  sampler a ``seed``, both drawn from ``self.rng``;
* global random state: every library call runs inside the optimizer's
  :class:`optimizers._sandbox.RNGSandbox` (the caller's ``random`` and numpy global states are
  saved, the optimizer's own installed and the caller's restored, as for the RL optimizers), so
  a library that draws from (or seeds) the globals neither changes the caller's generators nor
  depends on them -- same seed, same asks;
* no thread left behind: Nevergrad's recast optimizers (scipy-based members of ``NGOpt``'s
  portfolio) drive their own thread; ``close()`` (called by ``minimize``, a ``with`` block, the
  last tell of the budget and garbage collection) stops and joins every such thread;
* ``recommend()``: Nevergrad's ``provide_recommendation()`` (clipped to the cube), which can
  be a point never evaluated (its cost is then None); Optuna's best trial, which is the best
  seen (the base class's). ``best_seen()`` is the best *evaluated* point for both;
* costs are finite (the base class refuses NaN/inf, which Nevergrad would clip silently);
* not picklable (live threads, locks in Optuna's storage): resume with ``optimizers.replay``.

Batch: ``batch`` candidates are asked before they are told (Nevergrad ``num_workers=batch``,
or 1 for the optimizers Nevergrad marks sequential-only, e.g. Cobyla, Powell, BO;
Optuna ``batch`` trials asked together; TPE then uses the constant liar so the batch is not
``batch`` copies of one proposal). Default 8, the RL bandits' batch, so the objective is
called with batches as for the other methods.

Invariance: ``"none"`` for all (not checked; Nevergrad's and Optuna's internals are not ours).
"""

from __future__ import annotations

import builtins
import importlib.util
import logging
import threading
import warnings
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from ._sandbox import RNGSandbox
from .base import Optimizer, check_int

__all__ = ["PeerParams", "NevergradOptimizer", "OptunaOptimizer", "nevergrad_names",
           "OPTUNA_SAMPLERS", "have"]

_EXTRA_MSG = "{lib} is needed for the {what} optimizers: {pip}"
_PEERS_PIP = "pip install 'quad-att-env[peers]'"
OPTUNA_SAMPLERS = ("tpe", "cmaes", "gp")


def have(lib: str) -> bool:
    """True when ``lib`` (``"nevergrad"``, ``"optuna"``, ``"torch"``) is importable."""
    return importlib.util.find_spec(lib) is not None


def _require(lib: str, what: str, pip: str = _PEERS_PIP):
    if not have(lib):
        raise ImportError(_EXTRA_MSG.format(lib=lib, what=what, pip=pip))
    # the first import of nevergrad draws from numpy's global generator: keep the caller's
    with RNGSandbox():
        return importlib.import_module(lib)


def nevergrad_names() -> list[str]:
    """Names in Nevergrad's optimizer registry (empty if Nevergrad is not installed)."""
    if not have("nevergrad"):
        return []
    import nevergrad as ng  # noqa: PLC0415

    return sorted(ng.optimizers.registry)


@dataclass(frozen=True)
class PeerParams:
    batch: int = 8           # candidates per ask (Nevergrad num_workers; Optuna trials)

    def __post_init__(self):
        check_int("batch", self.batch, 1)


class _Peer(Optimizer):
    picklable = False
    invariance = "none"

    def __init__(self, dim, budget, seed=None, **params):
        p = PeerParams(**params)
        super().__init__(dim, budget, seed)
        self.params = p
        self.lib_seed = int(self.rng.integers(1, 2**31 - 1))
        self._own_globals = RNGSandbox(self.lib_seed)
        self._pending_cands: list = []

    @property
    def batch_size(self) -> int:
        return self.params.batch

    def __getstate__(self):
        raise TypeError(f"{type(self).__name__} cannot be pickled (library state with threads or "
                        "locks); save the evaluation log and use optimizers.replay(factory, log)")

    def tell(self, U, costs) -> None:
        super().tell(U, costs)
        if self.n_evals >= self.budget:
            self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from __del__
            pass


# ================================================================================================
# Nevergrad
# ================================================================================================
def _recast_threads(opt, seen=None):
    """Nevergrad optimizers reachable from ``opt`` that hold a messaging thread."""
    import nevergrad as ng  # noqa: PLC0415

    seen = set() if seen is None else seen
    if id(opt) in seen:
        return []
    seen.add(id(opt))
    found = [opt] if getattr(opt, "_messaging_thread", None) is not None else []
    for v in vars(opt).values():
        items = v if isinstance(v, (list, tuple)) else v.values() if isinstance(v, dict) else [v]
        for x in items:
            if isinstance(x, ng.optimizers.base.Optimizer):
                found += _recast_threads(x, seen)
    return found


def _float_compat(x=0.0):
    """``float`` that also takes a one-element array, as NumPy < 2.4 did."""
    if isinstance(x, np.ndarray) and x.ndim > 0 and x.size == 1:
        x = x.reshape(())
    return builtins.float(x)


_COMPAT = {"lock": threading.Lock(), "users": 0}


@contextmanager
def _numpy_compat():
    """Nevergrad 1.0.12 under NumPy >= 2.4, narrowly: its MetaModel
    (``nevergrad/optimization/metamodel.py``, ``learn_on_k_best``) calls ``float()`` on
    ``model.predict``'s one-element array, which NumPy 2.4 refuses (TypeError "only
    0-dimensional arrays can be converted to Python scalars"); ``ng:NGOpt`` picks a MetaModel
    variant on the 12-D task at budgets of a few hundred and crashed there. While one of our
    calls into Nevergrad runs, the name ``float`` in that one module resolves to
    :func:`_float_compat` (the same value for everything the builtin accepts); nothing else
    is patched, and the name is removed when the last such call ends."""
    try:
        from nevergrad.optimization import metamodel  # noqa: PLC0415
    except ImportError:
        yield
        return
    with _COMPAT["lock"]:
        _COMPAT["users"] += 1
        metamodel.float = _float_compat
    try:
        yield
    finally:
        with _COMPAT["lock"]:
            _COMPAT["users"] -= 1
            if _COMPAT["users"] == 0:
                del metamodel.float


class NevergradOptimizer(_Peer):
    """``nevergrad.optimizers.registry[optimizer]`` on ``ng.p.Array(shape=(d,), lower=0, upper=1)``
    with ``budget`` and ``num_workers = batch``; see the module docstring."""

    def __init__(self, dim, budget, seed=None, *, optimizer: str = "NGOpt", **params):
        super().__init__(dim, budget, seed, **params)
        ng = _require("nevergrad", "ng:<Name>")
        name = optimizer
        if name not in ng.optimizers.registry:
            raise ValueError(f"unknown nevergrad optimizer {name!r}; any name in "
                             f"nevergrad.optimizers.registry ({len(ng.optimizers.registry)} "
                             f"names, e.g. NGOpt, TwoPointsDE, PSO)")
        self.name = name
        cls = ng.optimizers.registry[name]
        # sequential-only optimizers (Cobyla, Powell, BO, ...) refuse num_workers > 1
        self._batch = 1 if getattr(cls, "no_parallelization", False) else self.params.batch
        self._threads: set = set()      # every messaging thread a library call started
        with self._own_globals:
            param = ng.p.Array(shape=(self.dim,), lower=0.0, upper=1.0)
            param.random_state = np.random.RandomState(self.lib_seed)
            self.ng = cls(parametrization=param, budget=self.budget, num_workers=self._batch)

    @property
    def batch_size(self) -> int:
        return self._batch

    @contextmanager
    def _library_call(self):
        """Own globals, and remember the messaging threads started meanwhile: some are not
        reachable from the optimizer afterwards (e.g. those of a metamodel's inner optimizer
        when the call raised), and a live one would keep the interpreter from exiting."""
        from nevergrad.optimization.recaster import _MessagingThread  # noqa: PLC0415

        before = set(threading.enumerate())
        try:
            with self._own_globals, _numpy_compat():
                yield
        finally:
            self._threads.update(t for t in threading.enumerate()
                                 if t not in before and isinstance(t, _MessagingThread))

    def _ask(self) -> np.ndarray:
        with self._library_call():
            self._pending_cands = [self.ng.ask() for _ in range(self._batch)]
        return np.array([c.value for c in self._pending_cands], dtype=float)

    def _tell(self, U, costs) -> None:
        with self._library_call(), warnings.catch_warnings():
            warnings.simplefilter("ignore")     # e.g. "budget exhausted" from portfolios
            for cand, c in zip(self._pending_cands, costs, strict=True):
                self.ng.tell(cand, float(c))
        self._pending_cands = []

    def recommend(self):
        """``provide_recommendation()`` in the cube and its told cost (None: never evaluated)."""
        if self._best_u is None:
            raise RuntimeError("recommend() before any tell(): nothing evaluated yet")
        with self._library_call(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = self.ng.provide_recommendation()
        u = np.clip(np.array(rec.value, dtype=float).reshape(self.dim), 0.0, 1.0)
        return u, self.told_cost(u)

    def close(self) -> None:
        """Stop and join the threads of Nevergrad's recast optimizers (idempotent)."""
        ngopt = getattr(self, "ng", None)
        if ngopt is not None:
            for o in _recast_threads(ngopt):
                mt = o._messaging_thread
                mt.stop()
                mt._thread.join(timeout=10.0)
                o._messaging_thread = None
        for t in list(getattr(self, "_threads", ())):
            if t.is_alive():
                t.stop()
                t.join(timeout=10.0)
            self._threads.discard(t)


# ================================================================================================
# Optuna
# ================================================================================================
@contextmanager
def _quiet_optuna(optuna):
    """Optuna logs every trial at INFO and warns about experimental samplers: silence both
    here and restore the caller's verbosity and warning filters afterwards."""
    level = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        optuna.logging.set_verbosity(level)


class OptunaOptimizer(_Peer):
    """An Optuna study (in memory) with ``sampler`` ``"tpe"`` (``TPESampler(multivariate=True,
    constant_liar=batch > 1)``), ``"cmaes"`` (``CmaEsSampler``) or ``"gp"`` (``GPSampler``), all
    seeded; one ``FloatDistribution(0, 1)`` per coordinate, ``study.ask`` / ``study.tell``."""

    def __init__(self, dim, budget, seed=None, *, sampler: str = "tpe", **params):
        super().__init__(dim, budget, seed, **params)
        if sampler not in OPTUNA_SAMPLERS:
            raise ValueError(f"sampler must be one of {OPTUNA_SAMPLERS}, got {sampler!r}")
        optuna = _require("optuna", "optuna:<sampler>")
        if sampler == "gp":
            _require("torch", "optuna:gp", "pip install torch (its CPU wheel: see the README)")
        if sampler == "cmaes":
            _require("cmaes", "optuna:cmaes", "pip install cmaes (CyberAgent's, not in an extra)")
        self.sampler = sampler
        self.ask_cost_grows = sampler in ("tpe", "gp")   # both refit on every earlier trial
        self._optuna = optuna
        with self._own_globals, _quiet_optuna(optuna):
            s = optuna.samplers
            if sampler == "tpe":
                smp = s.TPESampler(seed=self.lib_seed, multivariate=True,
                                   constant_liar=self.params.batch > 1)
            elif sampler == "cmaes":
                smp = s.CmaEsSampler(seed=self.lib_seed)
            else:
                smp = s.GPSampler(seed=self.lib_seed)
            self.study = optuna.create_study(direction="minimize", sampler=smp)
        self._dists = {f"x{i}": optuna.distributions.FloatDistribution(0.0, 1.0)
                       for i in range(self.dim)}

    def _ask(self) -> np.ndarray:
        with self._own_globals, _quiet_optuna(self._optuna):
            self._pending_cands = [self.study.ask(self._dists) for _ in range(self.params.batch)]
        return np.array([[t.params[f"x{i}"] for i in range(self.dim)]
                         for t in self._pending_cands], dtype=float)

    def _tell(self, U, costs) -> None:
        with self._own_globals, _quiet_optuna(self._optuna):
            for t, c in zip(self._pending_cands, costs, strict=True):
                self.study.tell(t, float(c))
        self._pending_cands = []

    def close(self) -> None:
        """Optuna's in-memory study holds no thread: nothing to release."""
