"""Baselines: uniform random search, scrambled Sobol, DE rand/1/bin, and two local methods
with restarts: (1+1)-ES and Nelder-Mead."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from .base import Optimizer, check_int, check_range, reflect

__all__ = ["RandomSearch", "SobolSearch", "DifferentialEvolution", "OnePlusOneES", "NelderMead"]


# ================================================================================================
@dataclass(frozen=True)
class RandomParams:
    batch: int = 50          # points per ask

    def __post_init__(self):
        check_int("batch", self.batch, 1)


class RandomSearch(Optimizer):
    """Uniform i.i.d. points in the unit cube (``rng.random``), ``batch`` per ask."""

    invariance = "monotone"

    def __init__(self, dim, budget, seed=None, **params):
        p = RandomParams(**params)
        super().__init__(dim, budget, seed)
        self.params = p

    @property
    def batch_size(self):
        return self.params.batch

    def _ask(self):
        return self.rng.random((min(self.params.batch, self.budget - self.n_evals), self.dim))

    def _tell(self, U, costs):
        pass  # memoryless


# ================================================================================================
@dataclass(frozen=True)
class SobolParams:
    batch: int = 64          # points per ask

    def __post_init__(self):
        check_int("batch", self.batch, 1)


class SobolSearch(Optimizer):
    """Scrambled Sobol' sequence (``scipy.stats.qmc.Sobol(scramble=True, rng=self.rng)``).

    The first ``2^m >= budget`` points are drawn at the first ask (``random_base2``, so no
    balance warning) and served ``batch`` at a time in sequence order.
    """

    invariance = "monotone"

    def __init__(self, dim, budget, seed=None, **params):
        p = SobolParams(**params)
        super().__init__(dim, budget, seed)
        self.params = p
        self._points: np.ndarray | None = None

    @property
    def batch_size(self):
        return self.params.batch

    def _ask(self):
        if self._points is None:
            m = int(np.ceil(np.log2(self.budget))) if self.budget > 1 else 0
            self._points = qmc.Sobol(self.dim, scramble=True, rng=self.rng).random_base2(m)
        i = self.n_evals
        return self._points[i: i + self.params.batch]

    def _tell(self, U, costs):
        pass


# ================================================================================================
@dataclass(frozen=True)
class DEParams:
    pop_size: int = 30       # NP
    F: float = 0.5           # differential weight, (0, 2]
    CR: float = 0.9          # binomial crossover rate, [0, 1]

    def __post_init__(self):
        check_int("pop_size", self.pop_size, 4)
        check_range("F", self.F, 0, 2, lo_open=True)
        check_range("CR", self.CR, 0, 1)


class DifferentialEvolution(Optimizer):
    """DE/rand/1/bin (Storn & Price 1997), vectorised, bounce-back into the cube.

    ``v = x_r1 + F (x_r2 - x_r3)`` with ``r1, r2, r3`` distinct and different from the target;
    binomial crossover with one forced coordinate ``j_rand``; components of ``v`` outside
    ``[0, 1]`` bounce back to a uniform point between the base ``x_r1`` and the violated bound;
    greedy one-to-one selection (the trial wins ties). Batch: the initial population, then one
    trial per target.
    """

    invariance = "monotone"

    def __init__(self, dim, budget, seed=None, **params):
        p = DEParams(**params)
        super().__init__(dim, budget, seed)
        self.params = p
        self.pop = self.pop_cost = None
        self._trial = None

    @property
    def batch_size(self):
        return self.params.pop_size

    def _ask(self):
        p = self.params
        n, d = p.pop_size, self.dim
        if self.pop is None:
            self._trial = self.rng.random((n, d))
            return self._trial
        # ---- mutation: three distinct partners != target ------------------------------
        keys = self.rng.random((n, n))
        np.fill_diagonal(keys, 2.0)
        r = np.argsort(keys, axis=1)[:, :3]          # a random ordered triple per target
        base = self.pop[r[:, 0]]
        v = base + p.F * (self.pop[r[:, 1]] - self.pop[r[:, 2]])
        # ---- bounce-back into [0, 1] -----------------------------------------------------
        w = self.rng.random((n, d))
        v = np.where(v < 0.0, base - w * base, v)
        v = np.where(v > 1.0, base + w * (1.0 - base), v)
        # ---- binomial crossover -------------------------------------------------------
        cross = self.rng.random((n, d)) < p.CR
        cross[np.arange(n), self.rng.integers(0, d, n)] = True
        self._trial = np.where(cross, v, self.pop)
        return self._trial

    def _tell(self, U, costs):
        # ---- greedy selection ---------------------------------------------------------
        if self.pop is None:
            self.pop, self.pop_cost = self._trial.copy(), costs
            return
        win = costs <= self.pop_cost
        self.pop[win] = self._trial[win]
        self.pop_cost[win] = costs[win]


# ================================================================================================
@dataclass(frozen=True)
class ESParams:
    sigma0: float = 0.2          # initial step (unit-cube units), also after each restart
    sigma_min: float = 1e-9      # restart when the step falls below this
    patience: int = 0            # restart after this many evaluations without improvement
                                 # (0 -> 40 d)

    def __post_init__(self):
        check_range("sigma0", self.sigma0, 0, None, lo_open=True)
        check_range("sigma_min", self.sigma_min, 0, self.sigma0, lo_open=True, hi_open=True)
        check_int("patience", self.patience, 0)


class OnePlusOneES(Optimizer):
    """(1+1)-ES with the 1/5th success rule and restarts (a local method; batch 1).

    Offspring ``y = reflect(x + sigma N(0, I))``; accepted if ``c(y) <= c(x)``;
    ``sigma *= exp((success - 1/5) / (1 + d/2))`` (Kern et al. 2004). Restart from a uniform
    point with ``sigma0`` when ``sigma < sigma_min`` or after ``patience`` evaluations without
    strict improvement. The first ask of each restart evaluates the new start point.
    """

    invariance = "monotone"

    def __init__(self, dim, budget, seed=None, **params):
        p = ESParams(**params)
        super().__init__(dim, budget, seed)
        self.params = p
        self.patience = p.patience or 40 * self.dim
        self.x = None
        self.cost = np.inf
        self.sigma = p.sigma0
        self.stall = 0
        self.restarts = 0
        self._y = None

    @property
    def batch_size(self):
        return 1

    def _ask(self):
        if self.x is None:
            self._y = self.rng.random((1, self.dim))
        else:
            self._y = reflect(self.x + self.sigma * self.rng.standard_normal(self.dim))[None]
        return self._y

    def _tell(self, U, costs):
        p = self.params
        c = float(costs[0])
        # ---- start point of a (re)start -----------------------------------------------
        if self.x is None:
            self.x, self.cost, self.sigma, self.stall = self._y[0].copy(), c, p.sigma0, 0
            return
        # ---- selection and 1/5th rule -------------------------------------------------
        success = c <= self.cost
        self.stall = 0 if c < self.cost else self.stall + 1
        if success:
            self.x, self.cost = self._y[0].copy(), c
        self.sigma *= np.exp((float(success) - 0.2) / (1.0 + self.dim / 2.0))
        # ---- restart --------------------------------------------------------------------
        if self.sigma < p.sigma_min or self.stall >= self.patience:
            self.x, self.cost = None, np.inf
            self.restarts += 1


# ================================================================================================
@dataclass(frozen=True)
class NMParams:
    step: float = 0.25           # initial simplex edge, unit-cube units
    xtol: float = 1e-10          # restart when the simplex diameter falls below this
    ftol: float = 0.0            # ... or the cost spread of the simplex is <= this; 0 (default)
                                 # restarts only on an exactly flat simplex, which keeps the
                                 # asks invariant to increasing cost transforms; > 0 does not

    def __post_init__(self):
        check_range("step", self.step, 0, 1, lo_open=True)
        check_range("xtol", self.xtol, 0, None, lo_open=True)
        check_range("ftol", self.ftol, 0, None)


class NelderMead(Optimizer):
    """Nelder-Mead with restarts, adaptive coefficients (Gao & Han 2012), in the unit cube.

    Reflection ``alpha = 1``, expansion ``beta = 1 + 2/d``, contraction ``gamma = 0.75 - 1/(2d)``,
    shrink ``delta = 1 - 1/d`` (for ``d = 1``: 1, 2, 0.5, 0.5); trial points are clipped to the
    cube. The batch is ``d + 1`` (initial simplex), 1 (reflection / expansion / contraction) or
    ``d`` (shrink). Restart from a uniform start point when the simplex diameter < ``xtol`` or
    its cost spread <= ``ftol`` (default 0: all vertices equal). Only cost comparisons are used,
    so the asks are invariant to increasing transforms of the cost unless ``ftol > 0``.
    """

    invariance = "monotone"

    def __init__(self, dim, budget, seed=None, **params):
        p = NMParams(**params)
        super().__init__(dim, budget, seed)
        self.params = p
        if p.ftol > 0.0:
            self.invariance = "none"     # a cost-spread threshold depends on the cost's units
        d = self.dim
        if d == 1:
            self.coef = (1.0, 2.0, 0.5, 0.5)
        else:
            self.coef = (1.0, 1.0 + 2.0 / d, 0.75 - 0.5 / d, 1.0 - 1.0 / d)
        self.phase = "init"
        self.simplex = self.fs = None
        self.restarts = 0
        self._x = None
        self._xr = self._fr = None

    @property
    def batch_size(self):
        return 1

    def _centroid(self):
        return self.simplex[:-1].mean(axis=0)

    def _ask(self):
        alpha, beta, gamma, delta = self.coef
        if self.phase == "init":
            x0 = self.rng.random(self.dim)
            e = np.eye(self.dim) * self.params.step
            pts = np.where(x0 + e <= 1.0, x0 + e, x0 - e)
            self._x = np.vstack([x0, pts])
        elif self.phase == "shrink":
            best = self.simplex[0]
            self._x = best + delta * (self.simplex[1:] - best)
        else:
            c, worst = self._centroid(), self.simplex[-1]
            if self.phase == "reflect":
                x = c + alpha * (c - worst)
            elif self.phase == "expand":
                x = c + beta * (self._xr - c)
            elif self.phase == "outside":
                x = c + gamma * (self._xr - c)
            else:                                   # inside contraction
                x = c + gamma * (worst - c)
            self._x = x[None]
        self._x = np.clip(self._x, 0.0, 1.0)
        return self._x

    def _sort(self):
        o = np.argsort(self.fs, kind="stable")
        self.simplex, self.fs = self.simplex[o], self.fs[o]

    def _replace_worst(self, x, f):
        self.simplex[-1], self.fs[-1] = x, f
        self._sort()
        self.phase = "reflect"

    def _tell(self, U, costs):
        phase, x = self.phase, self._x
        # ---- initial simplex / shrink: new vertices ---------------------------------------
        if phase == "init":
            self.simplex, self.fs = x.copy(), costs.copy()
            self._sort()
            self.phase = "reflect"
        elif phase == "shrink":
            self.simplex[1:], self.fs[1:] = x, costs
            self._sort()
            self.phase = "reflect"
        # ---- reflection: accept, expand or contract ---------------------------------------
        elif phase == "reflect":
            fr = float(costs[0])
            self._xr, self._fr = x[0].copy(), fr
            if fr < self.fs[0]:
                self.phase = "expand"
            elif fr < self.fs[-2]:
                self._replace_worst(x[0], fr)
            else:
                self.phase = "outside" if fr < self.fs[-1] else "inside"
        elif phase == "expand":
            fe = float(costs[0])
            if fe < self._fr:
                self._replace_worst(x[0], fe)
            else:
                self._replace_worst(self._xr, self._fr)
        else:
            fc = float(costs[0])
            ok = fc <= self._fr if phase == "outside" else fc < self.fs[-1]
            if ok:
                self._replace_worst(x[0], fc)
            else:
                self.phase = "shrink"
        # ---- restart on a collapsed simplex ------------------------------------------------
        if self.phase == "reflect":
            diam = np.max(np.abs(self.simplex[1:] - self.simplex[0]))
            if diam < self.params.xtol or self.fs[-1] - self.fs[0] <= self.params.ftol:
                self.phase = "init"
                self.restarts += 1
