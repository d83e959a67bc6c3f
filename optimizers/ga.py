"""Improved genetic algorithm (IGA): real-coded, adaptive crossover/mutation probabilities.

The paper names an "IGA" as a comparison method without defining it; this is OUR
reconstruction from standard parts (below), not the authors' algorithm.

Operators (all vectorised over the population, bounds = the unit cube):

* binary tournament selection (the lower cost wins; ties to the first drawn);
* bounded SBX (Deb & Agrawal 1995), ``eta_c = 15``, each variable of a crossing pair crossed
  with probability 0.5, children swapped with probability 0.5 (Deb's reference code);
* bounded polynomial mutation (Deb & Goyal 1996), ``eta_m = 20``;
* no re-evaluation: a child equal to an already evaluated point (or to an earlier child of the
  same batch) is mutated again (one coordinate forced, up to 20 tries, then a uniform point),
  checked against a hash set of every evaluated row;
* elitism: the ``n_elite`` best of the old population replace the worst children, each only if
  it is better than the child it replaces (better children are never discarded).

Adaptive probabilities. ``adapt="rank"`` (default): the bounded linear Srinivas & Patnaik (1994)
form read on ranks, with the population median in place of the mean. With ``q`` the normalised
rank in the current population (0 = best, 1 = worst; ties get their average rank),

    p = p_min + (p_max - p_min) min(2 q, 1),

so the best individual gets ``p_min`` (never 0, the original's stall), the median and worse
``p_max``. ``p_c`` uses the better rank of the two parents of a pair, ``p_m`` the rank of the
parent in the child's slot, as expected mutated variables per child (rate ``p_m / d``).
Defaults ``pc`` in ``[0.6, 0.9]``, ``pm`` in ``[0.5, 2] / d``. Ranks make the probabilities robust
to penalised members (with costs, one member at 1e9 drags the mean far above every other
member, so all of them get almost exactly ``p_min`` and the adaptivity vanishes) and make the
whole IGA invariant to increasing transforms of the cost
(tested). ``adapt="mean"`` keeps the value-based form on costs (minimisation; ``c_min``,
``c_mean`` of the population; ``c'`` the lower parent cost):

    p = p_max - (p_max - p_min) (c_mean - c) / (c_mean - c_min)   if c <= c_mean, else p_max

(``p_max`` for a flat population).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import rankdata

from .base import Optimizer, check_int, check_range

__all__ = ["IGAParams", "IGA", "sbx", "polynomial_mutation", "adaptive_probability",
           "rank_probability"]


@dataclass(frozen=True)
class IGAParams:
    pop_size: int = 40       # individuals per generation (even)
    eta_c: float = 15.0      # SBX distribution index
    eta_m: float = 20.0      # polynomial mutation distribution index
    pc_min: float = 0.6      # bounded adaptive crossover probability range
    pc_max: float = 0.9
    pm_min: float = 0.5      # bounded adaptive mutation range, expected mutated variables/child
    pm_max: float = 2.0
    n_elite: int = 2         # elites kept from the old population
    tournament: int = 2      # tournament size
    adapt: str = "rank"      # adaptive probabilities on "rank" (median-based) | "mean" (costs)
    dedupe_tries: int = 20   # re-mutations of a duplicate child before a uniform point

    def __post_init__(self):
        if self.adapt not in ("rank", "mean"):
            raise ValueError(f"adapt must be 'rank' or 'mean', got {self.adapt!r}")
        check_int("dedupe_tries", self.dedupe_tries, 0)
        for k, lo in (("pop_size", 2), ("n_elite", 0), ("tournament", 1)):
            check_int(k, getattr(self, k), lo)
        if self.pop_size % 2:
            raise ValueError(f"pop_size must be even (pairs of parents), got {self.pop_size!r}")
        if self.n_elite >= self.pop_size:
            raise ValueError(f"n_elite must be < pop_size={self.pop_size}, got {self.n_elite!r}")
        check_range("eta_c", self.eta_c, 0, None)
        check_range("eta_m", self.eta_m, 0, None)
        check_range("pc_min", self.pc_min, 0, 1)
        check_range("pc_max", self.pc_max, self.pc_min, 1)
        check_range("pm_min", self.pm_min, 0, None)
        check_range("pm_max", self.pm_max, self.pm_min, None)


def rank_probability(q, p_min: float, p_max: float):
    """Rank-based bounded linear probability: ``p_min`` at ``q = 0`` (best), ``p_max`` from the
    median ``q = 0.5`` on (``q`` = normalised rank in [0, 1])."""
    q = np.asarray(q, dtype=float)
    return p_min + (p_max - p_min) * np.minimum(2.0 * q, 1.0)


def adaptive_probability(c, c_min: float, c_mean: float, p_min: float, p_max: float):
    """Bounded linear Srinivas-Patnaik probability for costs ``c`` (minimisation, value-based;
    ``adapt="mean"``)."""
    c = np.asarray(c, dtype=float)
    span = c_mean - c_min
    if not span > 0.0:
        return np.full(c.shape, p_max)
    p = p_max - (p_max - p_min) * (c_mean - c) / span
    return np.where(c <= c_mean, p, p_max)


def sbx(rng: np.random.Generator, y1: np.ndarray, y2: np.ndarray, eta: float,
        p_var: float = 0.5, lo: float = 0.0, hi: float = 1.0):
    """Bounded SBX on parent arrays ``(m, d)``; returns two children arrays."""
    a = np.minimum(y1, y2)
    b = np.maximum(y1, y2)
    diff = b - a
    m, d = a.shape
    u = rng.random((m, d))
    do = (rng.random((m, d)) < p_var) & (diff > 1e-14)
    safe = np.where(diff > 1e-14, diff, 1.0)
    e1 = 1.0 / (eta + 1.0)

    def beta_q(beta):
        alpha = 2.0 - beta ** -(eta + 1.0)
        ua = u * alpha
        return np.where(u <= 1.0 / alpha, ua ** e1,
                        (1.0 / np.maximum(2.0 - ua, 1e-300)) ** e1)

    bq1 = beta_q(1.0 + 2.0 * (a - lo) / safe)
    bq2 = beta_q(1.0 + 2.0 * (hi - b) / safe)
    c1 = np.clip(0.5 * ((a + b) - bq1 * diff), lo, hi)
    c2 = np.clip(0.5 * ((a + b) + bq2 * diff), lo, hi)
    swap = rng.random((m, d)) < 0.5
    c1, c2 = np.where(swap, c2, c1), np.where(swap, c1, c2)
    return np.where(do, c1, y1), np.where(do, c2, y2)


def polynomial_mutation(rng: np.random.Generator, y: np.ndarray, rate: np.ndarray, eta: float,
                        lo: float = 0.0, hi: float = 1.0, force=None) -> np.ndarray:
    """Bounded polynomial mutation of ``y (n, d)`` with per-row variable rate ``rate (n,)``;
    ``force`` (``(n,)`` column indices, optional) names one variable per row always mutated."""
    n, d = y.shape
    mut = rng.random((n, d)) < rate[:, None]
    if force is not None:
        mut[np.arange(n), force] = True
    u = rng.random((n, d))
    d1 = (y - lo) / (hi - lo)
    d2 = (hi - y) / (hi - lo)
    p = eta + 1.0
    lower = (2.0 * u + (1.0 - 2.0 * u) * (1.0 - d1) ** p) ** (1.0 / p) - 1.0
    upper = 1.0 - (2.0 * (1.0 - u) + 2.0 * (u - 0.5) * (1.0 - d2) ** p) ** (1.0 / p)
    dq = np.where(u < 0.5, lower, upper)
    return np.clip(np.where(mut, y + dq * (hi - lo), y), lo, hi)


class IGA(Optimizer):
    """Improved GA (our reconstruction; see module docstring). Batch: the initial population,
    then one generation of ``pop_size`` children per ask."""

    def __init__(self, dim, budget, seed=None, **params):
        p = IGAParams(**params)
        super().__init__(dim, budget, seed)
        self.params = p
        self.invariance = "monotone" if p.adapt == "rank" else "none"
        self.pop: np.ndarray | None = None     # (N, d) current population
        self.pop_cost: np.ndarray | None = None
        self._children: np.ndarray | None = None
        self.generation = 0
        self._seen: set[bytes] = set()         # every evaluated row (exact bytes)
        self.n_remutated = 0                   # duplicate children mutated again
        self.n_uniform = 0                     # ... replaced by a uniform point

    @property
    def batch_size(self) -> int:
        return self.params.pop_size

    def _probabilities(self, c_rows, p_min, p_max):
        """Adaptive probability for the population members ``c_rows`` (indices)."""
        c = self.pop_cost
        if self.params.adapt == "rank":
            q = (rankdata(c) - 1.0) / max(len(c) - 1, 1)
            return rank_probability(q[c_rows], p_min, p_max)
        return adaptive_probability(c[c_rows], float(c.min()), float(c.mean()), p_min, p_max)

    def _dedupe(self, children: np.ndarray) -> np.ndarray:
        """Mutate again every child equal to an evaluated point or an earlier child."""
        p, d = self.params, self.dim
        batch: set[bytes] = set()
        for j in range(len(children)):
            x = children[j]
            tries = 0
            while x.tobytes() in self._seen or x.tobytes() in batch:
                if tries == p.dedupe_tries:
                    x = self.rng.random(d)
                    self.n_uniform += 1
                    continue
                k = self.rng.integers(d, size=1)       # force one coordinate to move
                x = polynomial_mutation(self.rng, x[None], np.array([1.0 / d]), p.eta_m,
                                        force=k)[0]
                tries += 1
                self.n_remutated += tries == 1
            children[j] = x
            batch.add(x.tobytes())
        return children

    def _ask(self) -> np.ndarray:
        p = self.params
        n, d = p.pop_size, self.dim
        if self.pop is None:
            self._children = self._dedupe(self.rng.random((n, d)))
            return self._children
        c = self.pop_cost
        # ---- tournament selection -----------------------------------------------------
        entrants = self.rng.integers(0, n, size=(n, p.tournament))
        winners = entrants[np.arange(n), np.argmin(c[entrants], axis=1)]
        par = self.pop[winners]
        a, b = par[0::2], par[1::2]
        # ---- adaptive crossover (better parent of the pair), bounded SBX ---------------
        better = np.where(c[winners[0::2]] <= c[winners[1::2]], winners[0::2], winners[1::2])
        p_c = self._probabilities(better, p.pc_min, p.pc_max)
        k1, k2 = sbx(self.rng, a, b, p.eta_c)
        cross = (self.rng.random(n // 2) < p_c)[:, None]
        children = np.empty_like(par)
        children[0::2] = np.where(cross, k1, a)
        children[1::2] = np.where(cross, k2, b)
        # ---- adaptive polynomial mutation (parent in the child's slot) -----------------
        rate = self._probabilities(winners, p.pm_min, p.pm_max) / d
        children = polynomial_mutation(self.rng, children, rate, p.eta_m)
        # ---- no re-evaluation of an evaluated point -------------------------------------
        self._children = self._dedupe(children)
        return self._children

    def _tell(self, U, costs) -> None:
        p = self.params
        self._seen.update(row.tobytes() for row in self._children)
        # ---- first generation: the population is the evaluated sample -----------------
        if self.pop is None:
            self.pop, self.pop_cost = self._children.copy(), costs
            self.generation = 1
            return
        # ---- elitism: an old elite replaces a worst child only if it is better ---------
        new, new_c = self._children.copy(), costs
        if p.n_elite:
            elite = np.argsort(self.pop_cost, kind="stable")[: p.n_elite]
            worst = np.argsort(new_c, kind="stable")[::-1][: p.n_elite]
            better = self.pop_cost[elite] < new_c[worst]
            new[worst[better]] = self.pop[elite[better]]
            new_c[worst[better]] = self.pop_cost[elite[better]]
        self.pop, self.pop_cost = new, new_c
        self.generation += 1
