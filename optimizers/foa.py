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
    implementation); see ``optimizers.bias`` and ``docs/structural_bias.md``. Steps ``R`` and
    ``h`` are in ``(X, Y)`` units: one step moves
    ``u`` by about ``h / (Dist^2 (s_hi - s_lo))``, i.e. ~0.02 at ``Dist = 8`` and ~1 at
    ``Dist = 1.2`` for ``h = 1``.

``DirectFOA`` (registry ``foa-direct``, ``afoa-direct``) -- the swarm location is the candidate
    in the unit cube, flies ``u_i = reflect(u_axis + r (2 rand - 1))`` with ``r = h_unit * step``
    (``h_unit`` = unit-cube length of one step unit, default 0.02): ``foa-direct`` uses the
    fixed step ``R`` (``r = 0.02``), ``afoa-direct`` the eq. (48) step ``h`` (``r = 0.02 h``,
    ``h >= h_min = 1``), so the pair differs only by the step law. ``step="shrink"`` (registry
    ``foa-direct-shrink``, the earlier ``foa-direct``) shrinks the radius geometrically over the
    budget, ``r = r0 (r_min / r0)^(n_evals / budget)``: a schedule, not a step law of FOA.

The grid {Pan, direct} x {fixed, adaptive} -- ``foa``, ``afoa``, ``foa-direct``,
``afoa-direct`` -- changes one thing per pair: ``foa`` vs ``foa-direct`` and ``afoa`` vs
``afoa-direct`` isolate the encoding, ``foa`` vs ``afoa`` and ``foa-direct`` vs ``afoa-direct``
isolate eq. (48).

BestSmell reading in (48). We minimise a cost ``c``. Default ``smell="inverse"``: smell is
``1/c`` (maximised, as in (46)), so ``w_m / BestSmell = w_m |c_best|`` and the step shrinks
towards ``h_min`` as the cost falls -- the behaviour the paper describes (large early steps,
small late steps). ``smell="cost"``: BestSmell is the best cost itself, as printed, so a small
cost gives a large step ``w_m / |c_best|``. Either way ``h`` is capped at ``h_max``.
``best_smell`` says which cost is ``BestSmell_{i-1}``: ``"kept"`` (default) the kept best
(``Smell_best`` of (47)) after the previous iteration; ``"iteration"`` the best smell among the
previous iteration's flies, whether or not the swarm moved. Before the first iteration
BestSmell is taken as 1 (so ``h = w_m + h_min``). ``T`` counts iterations from 1; ``T_max``
(default 100 = 2000 evaluations / 20 flies) is not a stopping rule, the budget is.

Cost scale. With the as-printed reading ``h`` depends on the raw cost: for costs ~1e-2 the
adaptive term is ~0.01 and AFOA is FOA with ``h = h_min``; for costs >= ~1e3 (poor or diverged
gains) ``h`` sits at ``h_max`` and Pan's flies land where ``S`` clips to ``u = 0``, so the swarm
stops moving. ``scale="first"`` (registry ``afoa-scaled``, ``afoa-direct-scaled``) reads (48)
on costs divided by the first iteration's best cost ``c_ref`` (the ratio rounded to 10
significant digits, so a rescaled objective, whose ratio differs in the last bit, gives the
same step): ``h = w_m (c_best / c_ref) exp(...) + h_min`` starts at ``w_m + h_min`` whatever
the units and falls to ``h_min`` as the cost improves by orders of magnitude. Its asks are
invariant to multiplying the costs by a positive constant (tested). Costs are assumed >= 0
(``c_ref = 0`` gives the ratio 0 if ``c = 0``, else 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Optimizer, check_int, check_range, reflect

__all__ = ["FOAParams", "SmellFOA", "DirectFOA", "afoa_step"]


@dataclass(frozen=True)
class FOAParams:
    pop_size: int = 20          # G_s, flies per iteration (paper: 20)
    step: str = "fixed"         # "fixed" (R) | "adaptive" (eq. 48) | "shrink" (DirectFOA only)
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
    best_smell: str = "kept"    # BestSmell_{i-1} of (48): "kept" best | best of last "iteration"
    scale: str = "raw"          # (48) on "raw" costs | costs / first iteration's best ("first")

    def __post_init__(self):
        check_int("pop_size", self.pop_size, 1)
        for k, allowed in (("step", ("fixed", "adaptive", "shrink")),
                           ("smell", ("inverse", "cost")), ("best_smell", ("kept", "iteration")),
                           ("scale", ("raw", "first"))):
            if getattr(self, k) not in allowed:
                raise ValueError(f"{k} must be one of {allowed}, got {getattr(self, k)!r}")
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


def afoa_step(p: FOAParams, best_cost: float, T: int, ref_cost: float = np.nan) -> float:
    """Eq. (48): ``h = w_m / BestSmell * exp(-tau (T/T_max)^mu) + h_min`` (see module doc).

    ``best_cost`` is ``BestSmell_{i-1}`` as a cost (``inf`` before the first iteration);
    ``ref_cost`` (the first iteration's best) is used only with ``p.scale == "first"``.
    """
    if not np.isfinite(best_cost):
        inv_smell = 1.0                              # before the first iteration: BestSmell = 1
    else:
        c = abs(best_cost)
        if p.scale == "first":
            r = abs(ref_cost)
            c = (0.0 if c == 0.0 else 1.0) if r == 0.0 else float(f"{c / r:.9e}")
        if p.smell == "inverse":
            inv_smell = c                            # smell = 1/cost -> 1/BestSmell = |cost|
        else:
            inv_smell = np.inf if c == 0.0 else 1.0 / c  # BestSmell = cost, as printed
    h = p.w_m * inv_smell * np.exp(-p.tau * (T / p.t_max) ** p.mu) + p.h_min  # eq. (48)
    return float(min(h, p.h_max))


def _invariance(p: FOAParams) -> str:
    if p.step != "adaptive":
        return "monotone"              # (46)-(47) only compare costs
    return "scale" if p.scale == "first" else "none"


class _FOABase(Optimizer):
    def __init__(self, dim, budget, seed=None, **params):
        p = FOAParams(**params)
        super().__init__(dim, budget, seed)
        self.params = p
        self.T = 0                      # iterations completed
        self.swarm_cost = np.inf        # Smell_best of (47), as a cost (kept best)
        self.iter_cost = np.inf         # best cost among the last iteration's flies
        self.ref_cost = np.nan          # best cost of the first iteration (scale="first")
        self.h = np.nan                 # last step used (for inspection)
        self.invariance = _invariance(p)

    @property
    def batch_size(self) -> int:
        return self.params.pop_size

    def _step(self) -> float:
        p = self.params
        if p.step == "adaptive":
            c = self.swarm_cost if p.best_smell == "kept" else self.iter_cost
            return afoa_step(p, c, self.T + 1, self.ref_cost)
        return self._fixed_step()

    def _move(self, costs) -> int | None:
        """Best fly of (46); returns its index if it beats the kept best (47), else None."""
        i = int(np.argmin(costs))                                    # eq. (46)
        self.iter_cost = float(costs[i])
        if self.T == 0:
            self.ref_cost = self.iter_cost
        self.T += 1
        if costs[i] < self.swarm_cost:                               # eq. (47) + step 6
            self.swarm_cost = float(costs[i])
            return i
        return None


class SmellFOA(_FOABase):
    """Pan's FOA with the faithful ``S = 1/Dist`` encoding; see the module docstring.

    ``step="fixed"`` is Pan's FOA (eq. 44-47, step ``R``); ``step="adaptive"`` is AFOA
    (eq. 48-49). Biased towards the ``u = 0`` corner by construction (kept visible on purpose).
    """

    def __init__(self, dim, budget, seed=None, **params):
        super().__init__(dim, budget, seed, **params)
        p = self.params
        if p.step == "shrink":
            raise ValueError("step='shrink' is a DirectFOA schedule; SmellFOA allows "
                             "'fixed' or 'adaptive'")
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
        # ---- best fly (46); fly there if it beats the kept best (47) -------------------
        i = self._move(costs)
        if i is not None:
            self.X_axis = self._X[i].copy()
            self.Y_axis = self._Y[i].copy()


class DirectFOA(_FOABase):
    """FOA with the direct encoding: the swarm location is the candidate in the unit cube.

    ``step="fixed"``: radius ``h_unit * R``; ``step="adaptive"``: radius ``h_unit * h`` with
    ``h`` from eq. (48); ``step="shrink"``: radius shrinking geometrically from ``r0`` to
    ``r_min`` over the budget. Flies are reflected into the cube.
    """

    def __init__(self, dim, budget, seed=None, **params):
        super().__init__(dim, budget, seed, **params)
        self.u_axis = self.rng.random(self.dim)   # random swarm location in the cube
        self._U = None

    def _fixed_step(self) -> float:
        p = self.params
        if p.step == "shrink":           # returned in unit-cube units, see _ask
            return p.r0 * (p.r_min / p.r0) ** (self.n_evals / self.budget)
        return p.R

    def _ask(self) -> np.ndarray:
        p = self.params
        n, d = p.pop_size, self.dim
        h = self._step()
        self.h = r = h if p.step == "shrink" else h * p.h_unit
        self._U = reflect(self.u_axis + r * (2.0 * self.rng.random((n, d)) - 1.0))  # eq. (49)
        return self._U

    def _tell(self, U, costs) -> None:
        # ---- best fly (46); fly there if it beats the kept best (47) -------------------
        i = self._move(costs)
        if i is not None:
            self.u_axis = self._U[i].copy()
