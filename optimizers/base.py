"""Ask/tell base class, the search box, the evaluation log replay and ``minimize``.

Every optimizer searches the unit cube ``[0, 1]^d``. A :class:`~optimizers.box.Box` maps that
cube onto named, bounded (optionally log-scaled) coordinates; ``minimize`` hands the objective
points in the box's coordinates when the optimizer was built with a box.

Protocol (strict):

* ``ask()`` returns ``U`` shaped ``(k, d)`` in ``[0, 1]^d``; ``k`` is the optimizer's natural
  batch, cut to the remaining budget on the last batch, so the evaluation count never exceeds
  the budget.
* ``tell(U, costs)`` takes exactly the rows of the last ask, in order, and finite costs
  ``(k,)``. Anything else raises ``ValueError`` (quoting the value and what is allowed).
* ``best_seen()`` returns the best *evaluated* point and its cost (the base class tracks it,
  whatever the subclass); ``stop()`` returns ``""`` while running and a reason (``"budget"``)
  afterwards.
* ``recommend()`` returns the point the method itself would return, ``(u, cost)`` with ``u`` in
  the unit cube and ``cost`` the cost told for ``u`` (:meth:`told_cost`: the mean when told
  several times; the best seen's own cost where a method recommends its best seen) or
  ``None`` when ``u`` was never evaluated. It costs no evaluation (a method that wants to
  re-evaluate a point asks it, and that counts against the budget like any evaluation). Per
  optimizer:

  ==========================  ===============================================================
  ``cmaes``, ``cmaes-ipop``   the mean of the current distribution (pycma's
                              ``result.xfavorite``, clipped to the cube) after the last batch
                              told to pycma: after a restart, the last distribution's, until
                              the new one is told; the best seen before any batch is told
  ``ng:<Name>``               Nevergrad's ``provide_recommendation()`` (clipped to the cube)
  ``optuna:<sampler>``        its best trial: the best seen (every evaluation is a trial; the
                              cut last batch, which is not told to the study, is counted too)
  every other built-in        the best seen (``best_seen()``)
  a plug-in                   the best seen: the guard (:mod:`optimizers.plugins`) inherits
                              this base method, whatever the plug-in's own ``recommend``
  ==========================  ===============================================================

  Under a noise-free objective the best seen is what to score; under a noisy one it is the
  luckiest draw, which is why a method's own recommendation is kept apart. ``minimize``
  returns (and its callback sees) the best seen.

A truncated last batch only updates the best-so-far: the optimizer's own update
(``_tell``) needs a full batch and the run is over anyway.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from typing import Any, Callable, Iterable

import numpy as np

from .box import Box

__all__ = ["Box", "Optimizer", "Result", "CallbackInfo", "replay", "minimize", "reflect"]


def reflect(x: np.ndarray) -> np.ndarray:
    """Mirror ``x`` into ``[0, 1]`` (period-2 reflection, so any real maps inside)."""
    y = np.mod(x, 2.0)
    return np.where(y > 1.0, 2.0 - y, y)


# ================================================================================================
# Optimizer base
# ================================================================================================
def check_int(name: str, value, lo: int) -> int:
    """``value`` as an int, for ``dim``, ``budget`` and the optimizers' static parameters.

    A value below ``lo`` raises ValueError quoting it and the bound; a value that is not an
    integer (a float, a str; a bool, although Python counts it one) raises TypeError, as
    ``range(2.5)`` does, with the same message and the type."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int >= {lo}, got {value!r} ({type(value).__name__})")
    if value < lo:
        raise ValueError(f"{name} must be >= {lo}, got {value!r}")
    return int(value)


def check_range(name: str, value, lo=None, hi=None, lo_open=False, hi_open=False) -> None:
    """Raise ValueError unless ``lo (<|<=) value (<|<=) hi``; message quotes both."""
    ok = np.isfinite(value) if isinstance(value, (float, int, np.number)) else False
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi
    if not ok:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else repr(lo)
        hi_s = "inf" if hi is None else repr(hi)
        raise ValueError(f"{name} must be in {left}{lo_s}, {hi_s}{right}, got {value!r}")


class Optimizer:
    """Base ask/tell optimizer over ``[0, 1]^dim``.

    Parameters
    ----------
    dim : int or Box
        Dimension, or a :class:`Box` (its ``dim`` is used; ``minimize`` maps through it).
    budget : int
        Exact number of evaluations (ask never returns more than the remaining budget).
    seed : int, None or numpy.random.Generator
        Every random draw comes from ``self.rng`` (a Generator passed in is used as is).

    Subclasses implement ``_ask() -> (k, d)`` (their full natural batch) and
    ``_tell(U, costs)`` (called only with a full batch), and keep static parameters in
    ``self.params`` (a frozen dataclass) apart from the changing state.
    """

    #: True when the optimizer can be pickled mid-run (else use :func:`replay`).
    picklable: bool = True
    #: Invariance of the asks to the cost scale (tested for every registered name):
    #: ``"monotone"`` -- the same asks when the costs go through any strictly increasing map
    #: (only comparisons of costs are used); ``"scale"`` -- the same asks when the costs are
    #: multiplied by a positive constant; ``"none"`` -- cost values enter the search.
    invariance: str = "none"
    #: True: ``ask`` clips the points of ``_ask`` into the cube (a service to the built-in
    #: optimizers, whose moves may step a rounding error outside); False: a point outside the
    #: cube is an error (set on every plug-in by :func:`optimizers.plugins.guard`).
    clip_asks: bool = True
    #: True when the cost of an ask grows with the history (a sampler that refits on every
    #: earlier trial, e.g. Optuna's TPE and GP samplers); a time model should then measure the
    #: growth rather than one mean cost per evaluation.
    ask_cost_grows: bool = False

    def __init__(self, dim, budget: int, seed=None):
        if isinstance(dim, Box):
            self.box: Box | None = dim
            d = dim.dim
        else:
            self.box = None
            d = check_int("dim", dim, 1)
        self.dim = d
        self.budget = check_int("budget", budget, 1)
        if isinstance(seed, np.random.Generator):
            self.rng = seed
        elif seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)):
            if seed is not None and seed < 0:
                raise ValueError(f"seed must be >= 0, None or a numpy Generator, got {seed!r}")
            self.rng = np.random.default_rng(seed)
        else:
            raise TypeError(f"seed must be an int, None or numpy.random.Generator, got {seed!r}")
        self.n_evals = 0
        self.n_asks = 0
        self._pending: np.ndarray | None = None
        self._pending_full = 0
        self._best_u: np.ndarray | None = None
        self._best_cost = np.inf
        self._stop_reason = ""
        #: evaluation log, one ``(U, costs)`` pair per tell (read-only arrays); feed it to
        #: :func:`replay` to rebuild the optimizer.
        self.log: list[tuple[np.ndarray, np.ndarray]] = []

    # -------------------------------------------------------------------- subclass interface
    @property
    def batch_size(self) -> int:
        """Natural batch ``k`` (may differ on the very first ask for some optimizers)."""
        raise NotImplementedError

    def _ask(self) -> np.ndarray:
        raise NotImplementedError

    def _tell(self, U: np.ndarray, costs: np.ndarray) -> None:
        raise NotImplementedError

    # -------------------------------------------------------------------- public protocol
    def ask(self) -> np.ndarray:
        """Next batch ``(k, d)`` in ``[0, 1]^d``, at most the remaining budget."""
        if self._pending is not None:
            raise RuntimeError("ask() called twice without tell(); tell the last batch first")
        if self.stop():
            raise RuntimeError(f"optimizer has stopped ({self.stop()!r}); no more asks")
        U = np.asarray(self._ask(), dtype=float)
        if U.ndim != 2 or U.shape[1] != self.dim or U.shape[0] < 1:
            # a subclass contract, not user input, but it must survive python -O
            raise RuntimeError(f"{type(self).__name__}._ask() must return shape (k >= 1, "
                               f"{self.dim}), got {U.shape}")
        bad = np.flatnonzero(~np.all(np.isfinite(U), axis=1))
        if bad.size:
            raise RuntimeError(f"{type(self).__name__}._ask() returned non-finite points in rows "
                               f"{bad.tolist()} (e.g. {U[bad[0]].tolist()})")
        if not self.clip_asks:
            out = np.flatnonzero(np.any((U < 0.0) | (U > 1.0), axis=1))
            if out.size:
                raise RuntimeError(f"{type(self).__name__}._ask() returned points outside the "
                                   f"unit cube [0, 1]^{self.dim} in rows {out.tolist()} "
                                   f"(e.g. {U[out[0]].tolist()})")
        self._pending_full = U.shape[0]
        U = np.clip(U[: self.budget - self.n_evals], 0.0, 1.0)
        U.setflags(write=False)
        self._pending = U
        self.n_asks += 1
        return U

    def tell(self, U, costs) -> None:
        """Report the costs of the last ask (exactly its rows, in order)."""
        # ---- validate -----------------------------------------------------------------
        last = self._pending
        if last is None:
            raise ValueError("tell() without a pending ask(): call ask() first "
                             "(each ask takes exactly one tell)")
        U = np.asarray(U, dtype=float)
        costs = np.asarray(costs, dtype=float)
        if U.shape != last.shape:
            raise ValueError(f"tell(U) must have the shape of the last ask {last.shape}, "
                             f"got {U.shape}")
        if costs.shape != (last.shape[0],):
            raise ValueError(f"tell(costs) must have shape ({last.shape[0]},), got {costs.shape}")
        if not np.array_equal(U, last):
            rows = np.flatnonzero(np.any(U != last, axis=1))
            raise ValueError(f"tell(U) rows {rows.tolist()} differ from the last ask; tell "
                             f"exactly the asked rows in order")
        bad = np.flatnonzero(~np.isfinite(costs))
        if bad.size:
            raise ValueError(f"tell(costs) must be finite; rows {bad.tolist()} are "
                             f"{costs[bad].tolist()} (map failures to a finite penalty first)")
        # ---- bookkeeping: count, best evaluated point ---------------------------------
        self._pending = None
        costs = costs.copy()
        costs.setflags(write=False)
        self.log.append((last, costs))
        k = last.shape[0]
        self.n_evals += k
        i = int(np.argmin(costs))
        if costs[i] < self._best_cost:
            self._best_cost = float(costs[i])
            self._best_u = last[i].copy()
        # ---- the optimizer's own update (full batches only) ---------------------------
        if k == self._pending_full:
            self._tell(np.array(last), np.array(costs))
        if self.n_evals >= self.budget:
            self._stop_reason = "budget"

    def best_seen(self) -> tuple[np.ndarray, float]:
        """Best evaluated point (unit cube) and its cost."""
        if self._best_u is None:
            raise RuntimeError("best_seen() before any tell(): nothing evaluated yet")
        return self._best_u.copy(), self._best_cost

    def recommend(self) -> tuple[np.ndarray, float | None]:
        """The point the method would return and its told cost (None: never evaluated); the
        base class: the best seen. See the module docstring for each optimizer's."""
        if self._best_u is None:
            raise RuntimeError("recommend() before any tell(): nothing evaluated yet")
        return self.best_seen()

    def told_cost(self, u) -> float | None:
        """The cost told for point ``u`` (the mean when told several times), None if never."""
        u = np.asarray(u, dtype=float)
        hits = [c[i] for U, c in self.log for i in np.flatnonzero(np.all(U == u, axis=1))]
        return float(np.mean(hits)) if hits else None

    def stop(self) -> str:
        """"" while running, else the reason ("budget")."""
        return self._stop_reason

    # -------------------------------------------------------------------- save / restore
    def state_dict(self) -> bytes:
        """Opaque snapshot (a pickle); restore with :meth:`from_state`."""
        if not self.picklable:
            raise TypeError(f"{type(self).__name__} cannot be pickled mid-run; "
                            "save the evaluation log and use optimizers.replay(factory, log)")
        return pickle.dumps(self)

    @staticmethod
    def from_state(state: bytes) -> "Optimizer":
        opt = pickle.loads(state)
        if not isinstance(opt, Optimizer):
            raise ValueError(f"state does not hold an Optimizer, got {type(opt).__name__}")
        return opt

    def close(self) -> None:
        """Release resources (threads); a no-op for pure-numpy optimizers."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __repr__(self):
        p = getattr(self, "params", None)
        return (f"{type(self).__name__}(dim={self.dim}, budget={self.budget}, "
                f"n_evals={self.n_evals}, params={p})")


# ================================================================================================
# replay
# ================================================================================================
def replay(factory: Callable[[], Optimizer], log: Iterable[tuple[Any, Any]]) -> Optimizer:
    """Rebuild an optimizer by replaying its evaluation log.

    ``factory()`` must build the optimizer exactly as originally (same seed and parameters);
    ``log`` is a sequence of ``(U, costs)`` pairs in the order told. Each ask is checked equal
    to the logged ``U`` (``ValueError`` if not), and the logged costs are fed back. The
    returned optimizer continues exactly as the uninterrupted run.
    """
    opt = factory()
    for i, (U_logged, costs) in enumerate(log):
        U = opt.ask()
        U_logged = np.asarray(U_logged, dtype=float)
        if U.shape != U_logged.shape or not np.array_equal(U, U_logged):
            opt.close()
            raise ValueError(f"replay diverged at batch {i}: ask gave shape {U.shape}, log has "
                             f"{U_logged.shape} (or different values); same factory and seed?")
        opt.tell(U, costs)
    return opt


# ================================================================================================
# minimize
# ================================================================================================
@dataclass(frozen=True)
class CallbackInfo:
    n_evals: int
    best_cost: float
    n_batches: int


@dataclass(frozen=True)
class Result:
    """Outcome of :func:`minimize`. ``x`` is in box coordinates (unit cube if no box)."""

    x: np.ndarray
    cost: float
    u: np.ndarray
    n_evals: int
    n_calls: int
    history: np.ndarray  # best-so-far cost after each evaluation, shape (n_evals,)
    stop: str


def minimize(objective: Callable[[np.ndarray], Any], optimizer: Optimizer,
             callback: Callable[[CallbackInfo], Any] | None = None) -> Result:
    """Run ``optimizer`` to its budget on ``objective``.

    Each asked batch is evaluated in ONE call ``objective(X)`` with ``X`` shaped ``(k, d)``
    (box coordinates if the optimizer has a box, else the unit cube), which must return ``k``
    finite costs. ``callback(info)`` runs after each tell; returning ``True`` stops the run
    (stop reason ``"callback"``). The result is the best evaluated point (``best_seen()``),
    not the method's ``recommend()``.
    """
    box = optimizer.box
    history: list[np.ndarray] = []
    n_calls = 0
    stop = ""
    try:
        while not optimizer.stop():
            U = optimizer.ask()
            X = box.from_unit(U) if box is not None else np.array(U)
            costs = np.asarray(objective(X), dtype=float)
            n_calls += 1
            if costs.shape != (U.shape[0],):
                costs = costs.reshape(-1) if costs.size == U.shape[0] else costs
                if costs.shape != (U.shape[0],):
                    raise ValueError(f"objective returned shape {np.shape(costs)}, "
                                     f"expected ({U.shape[0]},) for X of shape {X.shape}")
            bad = np.flatnonzero(~np.isfinite(costs))
            if bad.size:
                raise ValueError(
                    f"objective returned non-finite cost {float(costs[bad[0]])!r} "
                    f"at row {int(bad[0])} "
                    f"(x={X[bad[0]].tolist()}); map failures to a finite penalty first")
            prev = history[-1][-1] if history else np.inf
            history.append(np.minimum.accumulate(np.concatenate(([prev], costs)))[1:])
            optimizer.tell(U, costs)
            if callback is not None:
                _, best = optimizer.best_seen()
                if callback(CallbackInfo(optimizer.n_evals, best, n_calls)) is True:
                    stop = "callback"
                    break
    finally:
        optimizer.close()
    u, cost = optimizer.best_seen()
    x = box.from_unit(u) if box is not None else u
    return Result(x=x, cost=cost, u=u, n_evals=optimizer.n_evals, n_calls=n_calls,
                  history=np.concatenate(history) if history else np.empty(0),
                  stop=stop or optimizer.stop())
