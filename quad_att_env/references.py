"""Attitude references: constant steps, eq. (52), and user-supplied trajectories.

A reference gives (r, r_dot, r_ddot) per channel. The kernel reads it at three points per step
(start as a right limit, midpoint, end as a left limit), so a jump on the step grid, such as
eq. (52)'s at t = 5 s, is resolved exactly without an impulse (docs/model.md #18, #19).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .gusts import stage_times

REFERENCES = ("paper-step", "paper-cosine")
R_MAX = 10.0  # rad: references are refused beyond this (it bounds every non-diverged cost)
_EPS = 1e-9


@dataclass(frozen=True)
class Step:
    """Constant attitude command from t = 0 with zero derivatives (Case 1, docs/model.md #18)."""

    values: tuple[float, float, float] = (1.0, -1.0, 0.5)  # rad (roll, pitch, yaw)

    def evaluate(self, t: np.ndarray, side: int) -> np.ndarray:
        out = np.zeros((t.size, 3, 3))
        out[:, :, 0] = np.asarray(self.values, dtype=float)
        return out


@dataclass(frozen=True)
class PaperCosine:
    """eq. (52): roll 0 on [0, 5) s, 0.1 cos(0.25 pi t - 1.25 pi) on [5, 10] s; pitch, yaw 0.

    Derivatives are those of the cosine piece; the jump at t = 5 s has no impulse
    (docs/model.md #19).
    """

    amplitude: float = 0.1  # rad
    t_jump: float = 5.0  # s

    def evaluate(self, t: np.ndarray, side: int) -> np.ndarray:
        out = np.zeros((t.size, 3, 3))
        on = t >= self.t_jump - _EPS if side >= 0 else t > self.t_jump + _EPS
        w = 0.25 * math.pi
        ph = w * t - 1.25 * math.pi
        out[:, 0, 0] = np.where(on, self.amplitude * np.cos(ph), 0.0)
        out[:, 0, 1] = np.where(on, -self.amplitude * w * np.sin(ph), 0.0)
        out[:, 0, 2] = np.where(on, -self.amplitude * w * w * np.cos(ph), 0.0)
        return out


@dataclass(frozen=True)
class Custom:
    """A user-supplied reference: ``fn(t) -> (r, r_dot, r_ddot)``, each shaped (len(t), 3).

    ``fn`` is called on numpy time arrays; left limits at step ends are taken at
    ``nextafter(t, -inf)``.
    """

    fn: Callable[[np.ndarray], tuple]
    name: str = "custom"

    def evaluate(self, t: np.ndarray, side: int) -> np.ndarray:
        tt = t if side >= 0 else np.nextafter(t, -np.inf)
        parts = self.fn(tt)
        if not isinstance(parts, (tuple, list)) or len(parts) != 3:
            raise ValueError("a custom reference function must return (r, r_dot, r_ddot), "
                             f"got {type(parts).__name__}")
        out = np.zeros((t.size, 3, 3))
        for j, p in enumerate(parts):
            a = np.asarray(p, dtype=float)
            if a.shape != (t.size, 3):
                raise ValueError(f"custom reference part {j} must have shape ({t.size}, 3), "
                                 f"got {a.shape}")
            out[:, :, j] = a
        return out


def make_reference(ref) -> Step | PaperCosine | Custom:
    """A reference object from a name, a 3-vector of step values, a callable or a reference."""
    if isinstance(ref, (Step, PaperCosine, Custom)):
        return ref
    if isinstance(ref, str):
        if ref == "paper-step":
            return Step()
        if ref == "paper-cosine":
            return PaperCosine()
        raise ValueError(f"unknown reference {ref!r}; allowed: {list(REFERENCES)}, a 3-vector "
                         "of step angles in rad, or a callable t -> (r, r_dot, r_ddot)")
    if callable(ref):
        return Custom(ref)
    vals = np.asarray(ref, dtype=float)
    if vals.shape != (3,) or not np.all(np.isfinite(vals)):
        raise ValueError(f"a step reference needs 3 finite angles in rad, got {ref!r}")
    return Step(tuple(float(v) for v in vals))


def reference_table(ref, n_steps: int, dt: float) -> np.ndarray:
    """(N, 3 points, 3 channels, 3 derivatives) table read by the kernel."""
    ref = make_reference(ref)
    t0, tm, t1 = stage_times(n_steps, dt)
    out = np.empty((n_steps, 3, 3, 3))
    out[:, 0] = ref.evaluate(t0, +1)
    out[:, 1] = ref.evaluate(tm, +1)
    out[:, 2] = ref.evaluate(t1, -1)
    if not np.all(np.isfinite(out)):
        raise ValueError("the reference produced non-finite values")
    peak = np.abs(out[..., 0]).max()
    if peak > R_MAX:
        raise ValueError(f"reference angles must stay within +-{R_MAX} rad, got {peak:.4g}")
    return out
