"""Fruit fly optimization: Pan's FOA (2012) and the self-adaptive AFOA of Ding & Li (2020).

Paper equations (Ding & Li 2020, section "Parameters tuning based on AFOA"):

* (44) ``X_i = X_axis + R (2 rand - 1)``, ``Y_i = Y_axis + R (2 rand - 1)`` (fixed step R)
* (45) ``Dist_i = sqrt(X_i^2 + Y_i^2)``, ``S_i = 1 / Dist_i`` (smell judgement = candidate)
* (46) ``Smell_i = f(S_i)``, best fly = best smell
* (47) the swarm flies to the best fly (Pan: only if it beats the kept best)
* (48) ``h = w_m / BestSmell * exp(-tau (T / T_max)^mu) + h_min`` (adaptive step)
* (49) (44) with ``R`` replaced by ``h``

Two encodings (so that the effect of the encoding and of the step law can be told apart):

``SmellFOA`` (registry ``foa``, ``afoa``) -- Pan's encoding, faithful: one ``(X, Y)`` pair per
    dimension, ``S = 1/Dist`` per dimension, mapped onto the unit cube by the affine map

        u = clip((S - s_lo) / (s_hi - s_lo), 0, 1),
        s_lo = 1 / (sqrt(2) loc_hi),  s_hi = 1 / (sqrt(2) loc_lo),

    i.e. ``[s_lo, s_hi]`` is exactly the range of ``S`` over the initial location square
    ``[loc_lo, loc_hi]^2`` (defaults ``[1, 10]``, Pan's ``10 rand`` kept off the origin).
    STRUCTURAL BIAS: ``S`` is positive, its resolution ``|dS| = |dDist| / Dist^2`` is coarse at
    large ``S`` and ``S -> s_lo`` needs the flies to drift out to ``Dist ~ sqrt(2) loc_hi``;
    random locations in the square give ``Dist ~ 8``, ``u ~ 0.08``. The search therefore
    clusters near the ``u = 0`` corner: on a pure-noise objective its best points sit at mean
    normalised position ~0.12 (unbiased: 0.5; the notes report 0.087 for another
    implementation); see ``optimizers.bias`` and ``docs/structural_bias.md``. Steps ``R`` and ``h`` are in ``(X, Y)`` units: one step moves
    ``u`` by about ``h / (Dist^2 (s_hi - s_lo))``, i.e. ~0.02 at ``Dist = 8`` and ~1 at
    ``Dist = 1.2`` for ``h = 1``.

``DirectFOA`` (registry ``foa-direct``, ``afoa-direct``) -- the swarm location is the candidate
    in the unit cube, flies ``u_i = reflect(u_axis + r (2 rand - 1))``. ``foa-direct`` shrinks
    the radius geometrically over the budget ``r = r0 (r_min / r0)^(n_evals / budget)``;
    ``afoa-direct`` uses eq. (48) with ``r = h_unit * h`` (``h_unit`` = unit-cube length of one
    step unit; default 0.02 so ``h_min = 1`` is 2% of each side).

BestSmell reading in (48). We minimise a cost ``c``. Default ``smell="inverse"``: smell is
``1/c`` (maximised, as in (46)), so ``w_m / BestSmell = w_m |c_best|`` and the step shrinks
towards ``h_min`` as the cost falls -- the behaviour the paper describes (large early steps,
small late steps). ``smell="cost"``: BestSmell is the best cost itself, as printed, so a small
cost gives a large step ``w_m / |c_best|``; it is capped at ``h_max``. ``BestSmell_{i-1}`` is the
kept best (``Smell_best`` of (47)) after the previous iteration; before the first iteration
BestSmell is taken as 1 (so ``h = w_m + h_min``). ``T`` counts iterations from 1; ``T_max``
(default 100 = 2000 evaluations / 20 flies) is not a stopping rule, the budget is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Optimizer, check_int, check_range, reflect

__all__ = ["FOAParams", "SmellFOA", "DirectFOA", "afoa_step"]


@dataclass(frozen=True)
class FOAParams:
    pop_size: int = 20          # G_s, flies per iteration (paper: 20)
    step: str = "fixed"         # "fixed" (Pan, R or the shrinking radius) | "adaptive" (eq. 48)
    R: float = 1.0              # fixed step of (44), (X, Y) units (SmellFOA)
    loc_lo: float = 1.0         # initial swarm location square [loc_lo, loc_hi]^2, (X, Y) units
    loc_hi: float = 10.0
    r0: float = 0.25            # DirectFOA fixed-law radius at start, unit-cube units
    r_min: float = 1e-3         # DirectFOA fixed-law radius at the end of the budget
    w_m: float = 0.8            # eq. (48) adjustment factor, in (0, 1)
    tau: float = 0.2            # eq. (48) limited factor, in (0, 1)
    mu: float = 10.0            # eq. (48) positive constant
    h_min: float = 1.0          # eq. (48) minimal step, step units
    t_max: int = 100            # eq. (48) T_max, iterations
    smell: str = "inverse"      # BestSmell reading: "inverse" (smell = 1/cost) | "cost"
    h_max: float = 1e3          # cap on h (only bites with smell="cost" and a tiny cost)
    h_unit: float = 0.02        # DirectFOA: unit-cube length of one step unit

    def __post_init__(self):
        check_int("pop_size", self.pop_size, 1)
        if self.step not in ("fixed", "adaptive"):
            raise ValueError(f"step must be 'fixed' or 'adaptive', got {self.step!r}")
        if self.smell not in ("inverse", "cost"):
            raise ValueError(f"smell must be 'inverse' or 'cost', got {self.smell!r}")
        check_range("R", self.R, 0, None, lo_open=True)
        check_range("loc_lo", self.loc_lo, 0, None, lo_open=True)
        check_range("loc_hi", self.loc_hi, self.loc_lo, None, lo_open=True)
        check_range("r0", self.r0, 0, None, lo_open=True)
        check_range("r_min", self.r_min, 0, self.r0, lo_open=True)
        check_range("w_m", self.w_m, 0, 1, lo_open=True, hi_open=True)
        check_range("tau", self.tau, 0, 1, lo_open=True, hi_open=True)
        check_range("mu", self.mu, 0, None, lo_open=True)
        check_range("h_min", self.h_min, 0, None, lo_open=True)
        check_range("h_max", self.h_max, self.h_min, None, lo_open=True)
        check_range("h_unit", self.h_unit, 0, None, lo_open=True)
        if isinstance(self.t_max, bool) or not isinstance(self.t_max, (int, np.integer)) \
                or self.t_max < 1:
            raise ValueError(f"t_max must be an int >= 1, got {self.t_max!r}")


def afoa_step(p: FOAParams, best_cost: float, T: int) -> float:
    """Eq. (48): ``h = w_m / BestSmell * exp(-tau (T/T_max)^mu) + h_min`` (see module doc)."""
    if not np.isfinite(best_cost):
        inv_smell = 1.0                              # before the first iteration: BestSmell = 1
    elif p.smell == "inverse":
        inv_smell = abs(best_cost)                   # smell = 1/cost -> 1/BestSmell = |cost|
    else:
        c = abs(best_cost)
        inv_smell = np.inf if c == 0.0 else 1.0 / c  # BestSmell = cost, as printed
    h = p.w_m * inv_smell * np.exp(-p.tau * (T / p.t_max) ** p.mu) + p.h_min  # eq. (48)
    return float(min(h, p.h_max))


class _FOABase(Optimizer):
    def __init__(self, dim, budget, seed=None, **params):
        p = FOAParams(**params)
        super().__init__(dim, budget, seed)
        self.params = p
        self.T = 0                      # iterations completed
        self.swarm_cost = np.inf        # Smell_best of (47), as a cost (kept best)
        self.h = np.nan                 # last step used (for inspection)

    @property
    def batch_size(self) -> int:
        return self.params.pop_size

    def _step(self) -> float:
        p = self.params
        if p.step == "adaptive":
            return afoa_step(p, self.swarm_cost, self.T + 1)
        return self._fixed_step()


class SmellFOA(_FOABase):
    """Pan's FOA with the faithful ``S = 1/Dist`` encoding; see the module docstring.

    ``step="fixed"`` is Pan's FOA (eq. 44-47, step ``R``); ``step="adaptive"`` is AFOA
    (eq. 48-49). Biased towards the ``u = 0`` corner by construction (kept visible on purpose).
    """

    def __init__(self, dim, budget, seed=None, **params):
        super().__init__(dim, budget, seed, **params)
        p = self.params
        d = self.dim
        self.s_lo = 1.0 / (np.sqrt(2.0) * p.loc_hi)
        self.s_hi = 1.0 / (np.sqrt(2.0) * p.loc_lo)
        self.X_axis = self.rng.uniform(p.loc_lo, p.loc_hi, d)  # step 1: random swarm location
        self.Y_axis = self.rng.uniform(p.loc_lo, p.loc_hi, d)
        self._X = self._Y = None

    def _fixed_step(self) -> float:
        return self.params.R

    def to_unit(self, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        dist = np.maximum(np.hypot(X, Y), 1e-300)                    # eq. (45)
        S = 1.0 / dist                                               # eq. (45)
        return np.clip((S - self.s_lo) / (self.s_hi - self.s_lo), 0.0, 1.0)

    def _ask(self) -> np.ndarray:
        n, d = self.params.pop_size, self.dim
        self.h = h = self._step()
        self._X = self.X_axis + h * (2.0 * self.rng.random((n, d)) - 1.0)  # eq. (44)/(49)
        self._Y = self.Y_axis + h * (2.0 * self.rng.random((n, d)) - 1.0)
        return self.to_unit(self._X, self._Y)

    def _tell(self, U, costs) -> None:
        # ---- best fly, eq. (46) -------------------------------------------------------
        i = int(np.argmin(costs))
        # ---- fly towards it if it beats the kept best, eq. (47) + step 6 -------------
        if costs[i] < self.swarm_cost:
            self.swarm_cost = float(costs[i])
            self.X_axis = self._X[i].copy()
            self.Y_axis = self._Y[i].copy()
        self.T += 1


class DirectFOA(_FOABase):
    """FOA with the direct encoding: the swarm location is the candidate in the unit cube.

    ``step="fixed"``: radius shrinks geometrically from ``r0`` to ``r_min`` over the budget;
    ``step="adaptive"``: radius ``h_unit * h`` with ``h`` from eq. (48).
    Flies are reflected into the cube.
    """

    def __init__(self, dim, budget, seed=None, **params):
        super().__init__(dim, budget, seed, **params)
        self.u_axis = self.rng.random(self.dim)   # random swarm location in the cube
        self._U = None

    def _fixed_step(self) -> float:
        p = self.params
        return p.r0 * (p.r_min / p.r0) ** (self.n_evals / self.budget)

    def _ask(self) -> np.ndarray:
        p = self.params
        n, d = p.pop_size, self.dim
        h = self._step()
        self.h = r = h * p.h_unit if p.step == "adaptive" else h
        self._U = reflect(self.u_axis + r * (2.0 * self.rng.random((n, d)) - 1.0))  # eq. (49)
        return self._U

    def _tell(self, U, costs) -> None:
        # ---- best fly, eq. (46) -------------------------------------------------------
        i = int(np.argmin(costs))
        # ---- fly towards it if it beats the kept best, eq. (47) ----------------------
        if costs[i] < self.swarm_cost:
            self.swarm_cost = float(costs[i])
            self.u_axis = self._U[i].copy()
        self.T += 1
