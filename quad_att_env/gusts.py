"""Crosswind gust law, eq. (3)-(7), and the wind-speed models that drive it.

A gust realization depends only on (law, its parameters, seed, horizon): never on the
controller, its gains, or the integration step (the wind is drawn on its own time grid and then
sampled at the kernel's stage times). Every candidate of a tuning run is judged on the same wind.

Laws (``GustSpec.law``)
-----------------------
``zoh`` (default, docs/model.md #3)  zero-order-hold Gaussian sequences held ``hold`` = 0.1 s:
    V_w,i ~ N(2.5, 1^2) m/s independent per rotor, V_p ~ N(V_hover, 0.5^2) m/s clipped at
    >= 0.1 V_hover, V_hover = sqrt(m g / (8 rho A)) = 12.71 m/s.
``filtered``  the same means and standard deviations, but each speed is a Gauss-Markov
    (Ornstein-Uhlenbeck) process with correlation time ``tau`` = 0.5 s, drawn exactly on a
    ``filter_dt`` = 0.01 s grid and linearly interpolated (so d is continuous).
``sine``  deterministic: V_w,i = 2.5 + sqrt(2) sin(2 pi 0.5 t + i pi / 2) (same rms as zoh),
    V_p = V_hover. The seed is ignored.
``none``  no gust.

Storage (:func:`gust_nodes`). The kernel does not read a table per RK4 stage: it reads the
law's own nodes and samples them at its stage times, so memory scales with the number of holds,
not of integration steps (10 s of zoh at 1 ms: 101 x 3 values, 2.4 kB, instead of 720 kB):

* ``zoh`` and ``none``: one value per hold and channel; the kernel takes the hold index as
  :func:`gust_table` does (right limit at a step start, value at the midpoint, left limit at
  the step end), so the values it sees are bit-identical to the table's.
* ``filtered``: the torque at the law's own 0.01 s grid; the kernel interpolates linearly,
  with ``numpy.interp``'s formula.
* ``sine``: seed-independent, so its one table (every stage point) is shared by all episodes.

:func:`gust_table` expands a realization on the step grid: it is the reference the kernel's
sampling is tested against (``tests/core/test_gusts.py``) and what the C and solve_ivp
baselines of ``quadatt bench`` read.

The amplitude factor of Cases 2 and 3 scales the torque d of eq. (7), not the wind
(docs/model.md #4).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import PAPER_PARAMS, QuadParams

GUST_LAWS = ("zoh", "filtered", "sine", "none")
#: readings of eq. (7)'s yaw term (``GustSpec.yaw``): the four drag moments summed as printed,
#: or signed with eq. (1)'s rotor pattern U4 = k_M (W2^2 + W4^2 - W1^2 - W3^2)
GUST_YAW = ("printed", "signed")
YAW_SIGNS = (-1.0, 1.0, -1.0, 1.0)  # rotors 1..4, eq. (1)
HOLD_EPS = 1e-9  # hold boundaries that fall on the step grid are taken exactly
# how the kernel samples a realization's nodes (icfg I_GUST): held values, linear
# interpolation on a uniform grid, or one node per stage point (3 per step)
GUST_HOLD, GUST_LINEAR, GUST_DENSE = 0, 1, 2


@dataclass(frozen=True)
class GustSpec:
    law: str = "zoh"
    amplitude: float = 1.0  # -, scale factor on the gust torque (docs/model.md #4)
    vw_mean: float = 2.5  # m/s
    vw_std: float = 1.0  # m/s
    vp_std: float = 0.5  # m/s
    vp_min_frac: float = 0.1  # V_p clipped at vp_min_frac * V_hover
    hold: float = 0.1  # s, zoh hold time
    tau: float = 0.5  # s, filtered correlation time
    filter_dt: float = 0.01  # s, filtered law's own grid
    sine_freq: float = 0.5  # Hz
    yaw: str = "printed"  # eq. (7) yaw term: "printed" (docs/model.md #5) or "signed" (eq. 1)

    def __post_init__(self) -> None:
        if self.law not in GUST_LAWS:
            raise ValueError(f"unknown gust law {self.law!r}; allowed: {list(GUST_LAWS)}")
        if self.yaw not in GUST_YAW:
            raise ValueError(f"unknown gust yaw reading {self.yaw!r}; allowed: {list(GUST_YAW)}")
        if not (math.isfinite(self.amplitude) and self.amplitude >= 0):
            raise ValueError(f"gust amplitude must be finite and >= 0, got {self.amplitude!r}")
        for name in ("vw_std", "vp_std", "vp_min_frac"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"gust {name} must be finite and >= 0, got {v!r}")
        for name in ("hold", "tau", "filter_dt", "sine_freq"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"gust {name} must be finite and > 0, got {v!r}")


def gust_torque(vw: np.ndarray, vp: np.ndarray, params: QuadParams = PAPER_PARAMS,
                yaw: str = "printed") -> np.ndarray:
    """Torques (roll, pitch, yaw) in N m from rotor crosswind speeds vw (..., 4) and V_p (...).

    eq. (5) with f_m,i = 2 rho A V_p^2 (docs/model.md #2), in the cancellation-free form
    f_w,i = 2 rho A V_w^2 / (sqrt(1 + V_w^2/V_p^2) + 1); eq. (6) m_drag = rho A V_w^2 / 2;
    eq. (7) roll (f_w4 - f_w2) l, pitch (f_w3 - f_w1) l, yaw sum of m_drag (``yaw="printed"``,
    docs/model.md #5). ``yaw="signed"`` (our reading, not the print) gives the drag moments
    eq. (1)'s rotor signs: yaw = -m_1 + m_2 - m_3 + m_4, zero mean for identical rotor winds.
    """
    if yaw not in GUST_YAW:
        raise ValueError(f"unknown gust yaw reading {yaw!r}; allowed: {list(GUST_YAW)}")
    vw = np.asarray(vw, dtype=float)
    vp = np.asarray(vp, dtype=float)[..., None]
    w2 = vw * vw
    fw = 2.0 * params.rho * params.A * w2 / (np.sqrt(1.0 + w2 / (vp * vp)) + 1.0)
    drag = params.rho * params.A * w2 / 2.0
    out = np.empty(vw.shape[:-1] + (3,))
    out[..., 0] = (fw[..., 3] - fw[..., 1]) * params.l
    out[..., 1] = (fw[..., 2] - fw[..., 0]) * params.l
    if yaw == "signed":
        out[..., 2] = drag @ np.asarray(YAW_SIGNS)  # eq. (1) rotor pattern
    else:
        out[..., 2] = drag.sum(axis=-1)  # eq. (7) as printed
    return out


def _draw_speeds(spec: GustSpec, rng: np.random.Generator, n: int, params: QuadParams):
    """n samples of (V_w[4], V_p) on the law's own grid, drawn in time order."""
    z = rng.standard_normal((n, 5))
    vh = params.v_hover
    if spec.law == "filtered":
        a = math.exp(-spec.filter_dt / spec.tau)
        s = math.sqrt(1.0 - a * a)
        for i in range(1, n):  # exact OU discretization, stationary start
            z[i] = a * z[i - 1] + s * z[i]
    vw = spec.vw_mean + spec.vw_std * z[:, :4]
    vp = np.maximum(vh + spec.vp_std * z[:, 4], spec.vp_min_frac * vh)
    return vw, vp


def stage_times(n_steps: int, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times of the kernel's three points per step: start, midpoint, end."""
    k = np.arange(n_steps, dtype=float)
    return k * dt, (k + 0.5) * dt, (k + 1.0) * dt


def gust_table(spec: GustSpec, seed: int, n_steps: int, dt: float,
               params: QuadParams = PAPER_PARAMS) -> np.ndarray:
    """Gust torque (N, 3 points, 3 channels) in N m for one seed, ready for the kernel."""
    out = np.zeros((n_steps, 3, 3))
    if spec.law == "none" or spec.amplitude == 0.0:
        return out
    horizon = n_steps * dt
    t0, tm, t1 = stage_times(n_steps, dt)
    if spec.law == "sine":
        for j, t in enumerate((t0, tm, t1)):
            ph = 2.0 * math.pi * spec.sine_freq * t[:, None] + np.arange(4) * math.pi / 2.0
            vw = spec.vw_mean + math.sqrt(2.0) * spec.vw_std * np.sin(ph)
            out[:, j] = gust_torque(vw, np.full(n_steps, params.v_hover), params, spec.yaw)
        return spec.amplitude * out
    rng = np.random.default_rng(seed)
    if spec.law == "zoh":
        nseg = int(math.ceil(horizon / spec.hold - HOLD_EPS)) + 1
        vw, vp = _draw_speeds(spec, rng, nseg, params)
        seg = gust_torque(vw, vp, params, spec.yaw)
        # right limit at the step start, value at the midpoint, left limit at the step end
        i0 = np.floor(t0 / spec.hold + HOLD_EPS).astype(int)
        im = np.floor(tm / spec.hold + HOLD_EPS).astype(int)
        i1 = np.ceil(t1 / spec.hold - HOLD_EPS).astype(int) - 1
        for j, idx in enumerate((i0, im, i1)):
            out[:, j] = seg[np.clip(idx, 0, nseg - 1)]
        return spec.amplitude * out
    # filtered: continuous, linear interpolation of the torque on the law's own grid
    ng = int(math.ceil(horizon / spec.filter_dt - HOLD_EPS)) + 1
    vw, vp = _draw_speeds(spec, rng, ng, params)
    tor = gust_torque(vw, vp, params, spec.yaw)
    grid = np.arange(ng) * spec.filter_dt
    for j, t in enumerate((t0, tm, t1)):
        for c in range(3):
            out[:, j, c] = np.interp(t, grid, tor[:, c])
    return spec.amplitude * out


def gust_sampling(spec: GustSpec, dt: float) -> tuple[int, float]:
    """``(kind, node spacing [s])`` of :func:`gust_nodes` for a law, without drawing."""
    if spec.law == "none" or spec.amplitude == 0.0 or spec.law == "zoh":
        return GUST_HOLD, spec.hold
    if spec.law == "sine":
        return GUST_DENSE, dt
    return GUST_LINEAR, spec.filter_dt


def gust_seeded(spec: GustSpec) -> bool:
    """True if the realization depends on the seed (zoh or filtered, amplitude > 0)."""
    return spec.law in ("zoh", "filtered") and spec.amplitude != 0.0


def gust_nodes(spec: GustSpec, seed: int, n_steps: int, dt: float,
               params: QuadParams = PAPER_PARAMS) -> tuple[int, float, np.ndarray]:
    """Compact realization for the kernel: ``(kind, node spacing [s], nodes (M, 3) [N m])``.

    ``kind`` is ``GUST_HOLD`` (zoh, none), ``GUST_LINEAR`` (filtered) or ``GUST_DENSE`` (sine:
    3 nodes per step, the same for every seed). The same random draws as :func:`gust_table`.
    """
    horizon = n_steps * dt
    if spec.law == "none" or spec.amplitude == 0.0:
        return GUST_HOLD, spec.hold, np.zeros((1, 3))
    if spec.law == "sine":
        tab = gust_table(spec, seed, n_steps, dt, params)
        return GUST_DENSE, dt, np.ascontiguousarray(tab.reshape(3 * n_steps, 3))
    rng = np.random.default_rng(seed)
    if spec.law == "zoh":
        nseg = int(math.ceil(horizon / spec.hold - HOLD_EPS)) + 1
        vw, vp = _draw_speeds(spec, rng, nseg, params)
        return GUST_HOLD, spec.hold, spec.amplitude * gust_torque(vw, vp, params, spec.yaw)
    ng = int(math.ceil(horizon / spec.filter_dt - HOLD_EPS)) + 1
    vw, vp = _draw_speeds(spec, rng, ng, params)
    return GUST_LINEAR, spec.filter_dt, spec.amplitude * gust_torque(vw, vp, params, spec.yaw)
