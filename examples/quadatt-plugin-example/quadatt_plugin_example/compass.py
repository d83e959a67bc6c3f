"""Compass (pattern) search on the unit cube, written as an ``optimizers.Optimizer``."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optimizers.base import Optimizer, check_range


@dataclass(frozen=True)
class CompassParams:
    step: float = 0.25      # initial step, unit-cube units
    shrink: float = 0.5     # step factor after a batch without improvement
    min_step: float = 1e-4  # restart from a random point below this step

    def __post_init__(self):
        check_range("step", self.step, 0, 1, lo_open=True)
        check_range("shrink", self.shrink, 0, 1, lo_open=True, hi_open=True)
        check_range("min_step", self.min_step, 0, None, lo_open=True)


class CompassSearch(Optimizer):
    """Compass search: each batch polls the 2 d points ``x +- step e_i`` (reflected into the
    cube), moves to the best if it improves, else shrinks the step; restarts at ``min_step``.
    The first start is the centre of the cube, restarts are uniform random points."""

    invariance = "monotone"          # only comparisons of costs are used

    def __init__(self, dim, budget, seed=None, **params):
        p = CompassParams(**params)
        super().__init__(dim, budget, seed)
        self.params = p
        self.start = np.full(self.dim, 0.5)     # the next (re)start point
        self.x: np.ndarray | None = None
        self.fx = np.inf
        self.step = p.step

    @property
    def batch_size(self) -> int:
        return 1 if self.x is None else 2 * self.dim

    def _ask(self) -> np.ndarray:
        if self.x is None:
            return self.start[None]
        moves = np.concatenate([np.eye(self.dim), -np.eye(self.dim)]) * self.step
        y = np.mod(self.x + moves, 2.0)
        return np.where(y > 1.0, 2.0 - y, y)          # reflect into [0, 1]

    def _tell(self, U, costs) -> None:
        # ---- first point ------------------------------------------------------------------
        i = int(np.argmin(costs))
        if self.x is None:
            self.x, self.fx = U[i].copy(), float(costs[i])
            return
        # ---- move or shrink ---------------------------------------------------------------
        if costs[i] < self.fx:
            self.x, self.fx = U[i].copy(), float(costs[i])
        else:
            self.step *= self.params.shrink
        # ---- restart ----------------------------------------------------------------------
        if self.step < self.params.min_step:
            self.x, self.fx, self.step = None, np.inf, self.params.step
            self.start = self.rng.random(self.dim)
