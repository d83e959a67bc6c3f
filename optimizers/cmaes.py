"""CMA-ES through pycma (``cma.CMAEvolutionStrategy``) in the unit cube, no global seeding.

* bounds ``[0, 1]`` (pycma's ``BoundTransform``), ``x0`` uniform in the cube from ``self.rng``
  (or given), ``sigma0 = 0.3``, default population ``4 + 3 ln d``;
* pycma's normal draws are injected via the ``randn`` option (a picklable callable over
  ``self.rng``) and ``seed`` is NaN, so pycma never calls ``np.random.seed`` (its seed 0 would
  mean "from time") -- a test checks ``np.random.get_state()`` is unchanged by a run;
* restarts (new ``x0`` from ``self.rng``) when pycma's own termination criteria fire -- the
  budget is the only stop reason. ``incpopsize`` multiplies the population size at each restart
  as pycma's ``fmin2(..., restarts=, incpopsize=2)`` does (``int(popsize * incpopsize + 1/2)``):
  ``incpopsize=2`` is IPOP-CMA-ES (Auger & Hansen 2005), registered as ``cmaes-ipop``;
* value-free termination, so the asks depend only on the ranking of the costs (invariance
  ``"monotone"``, tested): pycma's value-based criteria ``tolfun``, ``tolfunhist``,
  ``tolfunrel`` (cost ranges) and ``tolstagnation`` (medians of cost histories, which average two
  values for even counts) are disabled, ``tolflatfitness`` is set out of reach; the restarts fire
  on the step-size / coordinate criteria (``tolx``, ``tolupsigma``, ``tolconditioncov``,
  ``noeffectaxis``, ``noeffectcoord``, ``tolfacupx``, ``tolxstagnation``). The CMA update itself
  only uses the ranking;
* the budget is exact: the last batch is cut to the remaining evaluations and not told to
  pycma (which needs a full population);
* ``recommend()`` is the distribution's mean, pycma's ``result.xfavorite`` (the phenotype of
  ``es.mean``, in the bounds), clipped to the cube, after the last update told to pycma (after
  a restart: the mean the last distribution ended with, until the new one has been told once;
  the best seen if no batch was ever told, the budget cutting the only one short). Its cost is
  the told cost if that exact point was evaluated, else None (the usual case).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Optimizer, check_int, check_range

__all__ = ["CMAParams", "CMAES"]


class _Randn:
    """``randn(*shape)`` over a numpy Generator, picklable (a pycma ``randn`` option)."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def __call__(self, *shape):
        return self.rng.standard_normal(shape)


@dataclass(frozen=True)
class CMAParams:
    sigma0: float = 0.3          # initial step, unit-cube units
    popsize: int = 0             # 0 -> pycma default 4 + floor(3 ln d)
    x0: tuple | None = None      # start point in the cube; None -> uniform from the rng
    incpopsize: float = 1.0      # population factor per restart (2 = IPOP), in [1, 4]
    max_popsize: int = 4096      # IPOP stops growing the population here

    def __post_init__(self):
        check_range("sigma0", self.sigma0, 0, 1, lo_open=True)
        check_range("incpopsize", self.incpopsize, 1, 4)
        check_int("max_popsize", self.max_popsize, 2)
        if isinstance(self.popsize, bool) or not isinstance(self.popsize, (int, np.integer)) \
                or self.popsize < 0 or self.popsize == 1:
            raise ValueError(f"popsize must be 0 (default) or an int >= 2, got {self.popsize!r}")
        if self.x0 is not None:
            x0 = np.asarray(self.x0, dtype=float)
            if x0.ndim != 1 or np.any(~np.isfinite(x0)) or np.any((x0 < 0) | (x0 > 1)):
                raise ValueError(f"x0 must be a 1-D point in [0, 1]^d, got {self.x0!r}")


class CMAES(Optimizer):
    """pycma CMA-ES in ``[0, 1]^d`` with restarts (IPOP if ``incpopsize > 1``); see the module
    docstring."""

    invariance = "monotone"

    def __init__(self, dim, budget, seed=None, **params):
        p = CMAParams(**params)
        super().__init__(dim, budget, seed)
        if p.x0 is not None and len(p.x0) != self.dim:
            raise ValueError(f"x0 must have {self.dim} entries, got {len(p.x0)}")
        self.params = p
        self.popsize = p.popsize or 4 + int(3 * np.log(self.dim))
        self.restarts = 0
        self.es = None
        self._sol = None
        self._mean = None       # the mean after the last tell (kept across a restart)

    @property
    def batch_size(self):
        return self.popsize

    def _new_es(self):
        import cma  # noqa: PLC0415 - heavy import only when used

        x0 = np.asarray(self.params.x0, dtype=float) if (self.params.x0 is not None
                                                         and self.restarts == 0) \
            else self.rng.random(self.dim)
        opts = {
            "bounds": [0.0, 1.0],
            "popsize": self.popsize,
            "randn": _Randn(self.rng),
            "seed": np.nan,            # never touch numpy's global generator
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "maxfevals": np.inf,
            "tolflatfitness": 10**9,   # a flat batch is no reason to stop: the budget is
            # value-free termination (invariance to increasing transforms of the cost)
            "tolfun": 0.0,
            "tolfunhist": 0.0,
            "tolfunrel": 0.0,
            "tolstagnation": 0,
        }
        self.es = cma.CMAEvolutionStrategy(x0, self.params.sigma0, opts)

    def _ask(self):
        if self.es is None:
            self._new_es()
        self._sol = self.es.ask()
        return np.array(self._sol)

    def _tell(self, U, costs):
        # ---- update the distribution (pycma keeps the genotypes of its own asks) -----------
        self.es.tell(self._sol, costs.tolist())
        self._sol = None
        self._mean = self._favorite()     # the mean after the last update: what it recommends
        # ---- restart on pycma's own termination -----------------------------------------
        if self.es.stop():
            self.restarts += 1
            self.es = None
            if self.params.incpopsize > 1.0:                  # IPOP, as pycma's fmin2
                self.popsize = min(int(self.popsize * self.params.incpopsize + 0.5),
                                   self.params.max_popsize)

    def recommend(self):
        """The distribution's mean (``result.xfavorite``, clipped) and its told cost or None."""
        if self._best_u is None:
            raise RuntimeError("recommend() before any tell(): nothing evaluated yet")
        # the mean after the last update told to pycma (a restart's new distribution, centred
        # on a random x0, is no answer until it has been told); before any (the run's only
        # batch cut short by the budget): the best seen
        if self._mean is None:
            return self.best_seen()
        u = self._mean.copy()
        return u, self.told_cost(u)

    def _favorite(self) -> np.ndarray:
        return np.clip(np.array(self.es.result.xfavorite, dtype=float), 0.0, 1.0)
