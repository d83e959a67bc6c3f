"""Metrics of eq. (50)-(51) and Table 3, per channel, and the divergence penalty.

Two forms, which the tests hold against each other:

* online (what tasks, the env and the CLI report): the kernel integrates every integrand with
  the integrator's own quadrature (RK4 stage weights, i.e. 4th order, jump-aware because stage
  values use one-sided limits at the step ends); max|e|, max|u| and TV(u) are taken on the step
  grid t_0..t_N.
* from traces (:func:`from_traces`): trapezoid rule on the step-grid samples, and the
  per-sample Pearson form of eq. (51). 2nd order; biased at coarse steps by a zero-order-hold gust.

Definitions (docs/model.md #22): e = r - y with y the true angle; ITSE = int t e^2 dt (eq. 50);
RMSE = sqrt(int e^2 dt / T); ME = max |e|; MeanE = int e dt / T (signed); MAE = int |e| dt / T;
robustness = 100 x Pearson correlation of the true lumped disturbance f = y_ddot - b u
(coupling + gust + inertia mismatch) with the LESO estimate x3_hat (eq. 51), in percent;
max_abs_u = max |u| in N m; tv_u = sum |u_k - u_{k-1}| in N m (chattering).

Divergence: a run whose angle leaves +-100 rad, whose rate leaves +-1e4 rad/s, or whose state
turns non-finite is stopped at t_div and costs ``PENALTY * (2 - t_div / T)`` in [1e9, 2e9].
A run that did not diverge has |e| <= 100 + R_MAX rad, hence ITSE <= 3 * 110^2 * T^2 / 2 <
1.9e8 for T <= 100 s (the longest horizon accepted), so every diverged run ranks below every
run that did not, and earlier divergence ranks lower.
"""
from __future__ import annotations

import numpy as np

from . import kernel as K
from .params import CHANNELS

PENALTY = 1e9
ANGLE_MAX = 100.0  # rad
RATE_MAX = 1e4  # rad/s
HORIZON_MAX = 100.0  # s
METRIC_NAMES = ("itse", "rmse", "me", "mean_e", "mae", "robustness", "max_abs_u", "tv_u")


def _pearson(n, sf, sfh, sff, sfhfh, sffh):
    with np.errstate(invalid="ignore", divide="ignore"):
        mf, mh = sf / n, sfh / n
        cov = sffh / n - mf * mh
        vf = np.maximum(sff / n - mf * mf, 0.0)
        vh = np.maximum(sfhfh / n - mh * mh, 0.0)
        den = np.sqrt(vf * vh)
        r = np.where(den > 0, cov / np.where(den > 0, den, 1.0), np.nan)
    return 100.0 * np.clip(r, -1.0, 1.0)


def from_accumulators(acc: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """Per-channel metric arrays (B,) from the kernel's accumulators (B, NACC)."""
    acc = np.atleast_2d(acc)
    T = acc[:, K.A_TDIV]
    Ts = np.where(T > 0, T, 1.0)
    out = {}
    for c, name in enumerate(CHANNELS):
        a = acc[:, K.NA * c: K.NA * (c + 1)]
        out[name] = {
            "itse": a[:, K.A_ITSE],
            "rmse": np.sqrt(np.maximum(a[:, K.A_ISE], 0.0) / Ts),
            "me": a[:, K.A_ME],
            "mean_e": a[:, K.A_IE] / Ts,
            "mae": a[:, K.A_IAE] / Ts,
            "robustness": _pearson(Ts, a[:, K.A_SF], a[:, K.A_SFH], a[:, K.A_SFF],
                                   a[:, K.A_SFHFH], a[:, K.A_SFFH]),
            "max_abs_u": a[:, K.A_MAXU],
            "tv_u": a[:, K.A_TVU],
        }
    return out


def cost(acc: np.ndarray, status: np.ndarray, weights, horizon: float) -> np.ndarray:
    """Task cost (B,): weighted ITSE sum, or the divergence penalty."""
    acc = np.atleast_2d(acc)
    w = np.asarray(weights, dtype=float)
    itse = acc[:, [K.NA * c + K.A_ITSE for c in range(3)]] @ w
    pen = PENALTY * (2.0 - acc[:, K.A_TDIV] / horizon)
    return np.where(np.asarray(status) == K.DIVERGED, pen, itse)


def from_traces(traces: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """The same metrics from an episode's traces (trapezoid rule, per-sample eq. (51))."""
    t = traces["t"]
    T = t[-1] - t[0]
    out = {}
    for c, name in enumerate(CHANNELS):
        e = traces["reference"][:, c] - traces["angle"][:, c]
        u = traces["torque"][:, c]
        f = traces["disturbance"][:, c]
        fh = traces["observer"][:, c, 2]
        r = np.corrcoef(f, fh)[0, 1] if np.std(f) > 0 and np.std(fh) > 0 else np.nan
        out[name] = {
            "itse": float(np.trapezoid(t * e * e, t)),
            "rmse": float(np.sqrt(np.trapezoid(e * e, t) / T)),
            "me": float(np.max(np.abs(e))),
            "mean_e": float(np.trapezoid(e, t) / T),
            "mae": float(np.trapezoid(np.abs(e), t) / T),
            "robustness": float(100.0 * r),
            "max_abs_u": float(np.max(np.abs(u))),
            "tv_u": float(np.sum(np.abs(np.diff(u)))),
        }
    return out
