"""Metrics of eq. (50)-(51) and Table 3, per channel, and the cost of a failed run.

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

Failure (docs/model.md #26). Two rules end a run early, both in the kernel:

* loss of control (status LOST): some channel's tracking error |e_c| passes E_c
  (``SimConfig.error_bound``, default pi/2 rad) or its rate |e_dot_c| passes Edot_c
  (``error_rate_bound``, default 500 rad/s), at t_loss;
* the numerical guard (status DIVERGED, the last resort): an angle beyond +-100 rad, a rate
  beyond +-1e4 rad/s, an observer state beyond 1e200 or a non-finite state, at t_div.

and two rules price a failed run (``SimConfig.failure``):

``"bounded"`` (default): the ITSE the run would have accrued had every error stayed at its bound
until the horizon,

    cost = sum_c w_c ITSE_c(t_loss) + sum_c w_c E_c^2 (T^2 - t_loss^2) / 2.

While |e_c| <= E_c, ITSE_c(t) <= E_c^2 t^2 / 2, so the cost is at most
C_max = sum_c w_c E_c^2 T^2 / 2 (up to the last 1 ms integration step, over which |e| may pass
E by |e_dot| dt), and a failure costs more the earlier it happens: as a function of the loss time,
d cost / dt = sum_c w_c (e_c^2 - E_c^2) t <= 0. A run that completes with |e| <= E has cost
<= C_max too, so the scale of all costs is C_max (370 rad^2 s^2 on paper-step, 123 on
paper-cosine). The guard's run costs C_max, the price of losing control at t = 0.

``"rank"`` (v0, the behaviour before the loss rule): no loss-of-control rule (E = Edot = inf);
a DIVERGED run costs ``PENALTY * (2 - t_div / T)`` in [1e9, 2e9]. A run that did not diverge has
|e| <= 100 + R_MAX rad, hence ITSE <= 3 * 110^2 * T^2 / 2 < 1.9e8 for T <= 100 s (the longest
horizon accepted), so every diverged run ranks below every run that did not, and earlier
divergence ranks lower.
"""
from __future__ import annotations

import numpy as np

from . import kernel
from .params import CHANNELS

PENALTY = 1e9
ANGLE_MAX = 100.0  # rad, numerical guard
RATE_MAX = 1e4  # rad/s, numerical guard
FAILURE_RULES = ("bounded", "rank")
# loss-of-control bounds, docs/model.md #26: beyond pi/2 rad of error the attitude model
# (Euler-angle rates used as body rates, eq. 2) and any notion of tracking no longer hold.
# 500 rad/s of error rate is 5x the fastest run of the paper's controllers at their Table 2
# gains on Case 1 (LADRC: 98 rad/s; NFTSMC-LESO 9.3 rad/s), and moves the attitude by 0.5 rad,
# a third of E, in one 1 ms integration step: beyond it the check at every step could let e
# pass E by more than that before the error rule sees it.
ERROR_BOUND = np.pi / 2  # rad
ERROR_RATE_BOUND = 500.0  # rad/s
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
    T = acc[:, kernel.A_TDIV]
    Ts = np.where(T > 0, T, 1.0)
    out = {}
    for c, name in enumerate(CHANNELS):
        a = acc[:, kernel.NA * c: kernel.NA * (c + 1)]
        out[name] = {
            "itse": a[:, kernel.A_ITSE],
            "rmse": np.sqrt(np.maximum(a[:, kernel.A_ISE], 0.0) / Ts),
            "me": a[:, kernel.A_ME],
            "mean_e": a[:, kernel.A_IE] / Ts,
            "mae": a[:, kernel.A_IAE] / Ts,
            "robustness": _pearson(Ts, a[:, kernel.A_SF], a[:, kernel.A_SFH], a[:, kernel.A_SFF],
                                   a[:, kernel.A_SFHFH], a[:, kernel.A_SFFH]),
            "max_abs_u": a[:, kernel.A_MAXU],
            "tv_u": a[:, kernel.A_TVU],
        }
    return out


def cost(acc: np.ndarray, status: np.ndarray, weights, horizon: float, failure: str = "bounded",
         error_bound=ERROR_BOUND) -> np.ndarray:
    """Task cost (B,) of one run per row: weighted ITSE, priced on failure by ``failure``.

    ``"bounded"``: a LOST run costs ITSE(t_loss) + sum_c w_c E_c^2 (T^2 - t_loss^2) / 2, a
    DIVERGED run C_max = sum_c w_c E_c^2 T^2 / 2 (module docstring); ``"rank"``: a failed run
    costs ``PENALTY * (2 - t_div / T)``. ``error_bound``: E_c [rad], 1 or 3 values.
    """
    acc = np.atleast_2d(acc)
    status = np.asarray(status)
    w = np.asarray(weights, dtype=float)
    itse = acc[:, [kernel.NA * c + kernel.A_ITSE for c in range(3)]] @ w
    t_end = acc[:, kernel.A_TDIV]
    failed = (status == kernel.DIVERGED) | (status == kernel.LOST)
    if failure == "rank":
        return np.where(failed, PENALTY * (2.0 - t_end / horizon), itse)
    if failure != "bounded":
        raise ValueError(f"unknown failure rule {failure!r}; allowed: {list(FAILURE_RULES)}")
    tail_w = tail_weight(weights, error_bound)
    lost = itse + tail_w * (horizon * horizon - t_end * t_end)
    return np.where(status == kernel.DIVERGED, tail_w * horizon * horizon,
                    np.where(status == kernel.LOST, lost, itse))


def tail_weight(weights, error_bound=ERROR_BOUND) -> float:
    """sum_c w_c E_c^2 / 2: the bounded rule's cost rate, cost = ITSE + tail_weight (T^2 - t^2)."""
    e = np.broadcast_to(np.asarray(error_bound, dtype=float), (3,))
    return float(np.asarray(weights, dtype=float) @ (e * e) / 2.0)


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
