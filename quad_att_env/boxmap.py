"""The core's map between the unit cube, [-1, 1] and a box of optionally log-scaled gains.

    value = lower + u (upper - lower)     linear coordinates
    value = lower (upper / lower) ** u     log-scaled coordinates (lower > 0)

with ``u`` clipped to [0, 1] first and the value clipped to [lower, upper] after (rounding can
step one ulp outside). :func:`value_to_unit` is the inverse (not clipped).

``Space.from_unit``, ``Space.from_symmetric`` and the env's compiled action writer all call
:func:`unit_to_value`, so a gain vector is the same float whichever path produced it. The
optimizers keep their own copy of this map (``optimizers.box``: the core imports nothing from
them); tests/test_box_maps.py holds the two to the same floats, bit for bit.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ._jitcache import CACHE

__all__ = ["unit_to_value", "units_to_values", "value_to_unit"]


@njit(inline="always", cache=CACHE, nogil=True)
def unit_to_value(u, lower, upper, log):
    """One coordinate of the map above (``log`` a bool or 0/1 flag); compiled, callable from
    Python and inlined into other compiled code."""
    u = min(max(u, 0.0), 1.0)
    if log:
        v = lower * (upper / lower) ** u
    else:
        v = lower + u * (upper - lower)
    return min(max(v, lower), upper)


@njit(cache=CACHE, nogil=True)
def _rows_to_values(u, lower, upper, log, out):
    for i in range(u.shape[0]):
        for j in range(u.shape[1]):
            out[i, j] = unit_to_value(u[i, j], lower[j], upper[j], log[j])


def units_to_values(u, lower, upper, log) -> np.ndarray:
    """Points ``(..., d)`` in the unit cube -> box values ``(..., d)`` through
    :func:`unit_to_value` (shape preserved; the last axis must have ``d`` entries)."""
    u = np.asarray(u, dtype=float)
    d = len(lower)
    if u.shape[-1:] != (d,):
        raise ValueError(f"points must have {d} coordinates on the last axis, got shape "
                         f"{u.shape}")
    flat = np.ascontiguousarray(u.reshape(-1, d))
    out = np.empty_like(flat)
    _rows_to_values(flat, np.asarray(lower, dtype=float), np.asarray(upper, dtype=float),
                    np.asarray(log, dtype=np.bool_), out)
    return out.reshape(u.shape)


def value_to_unit(x, lower, upper, log) -> np.ndarray:
    """Inverse of :func:`unit_to_value` (not clipped): ``(x - lower) / (upper - lower)``, or
    ``log(x / lower) / log(upper / lower)`` on log-scaled coordinates."""
    x = np.asarray(x, dtype=float)
    lin = (x - lower) / (upper - lower)
    with np.errstate(invalid="ignore", divide="ignore"):
        geo = np.log(x / lower) / np.log(upper / lower)
    return np.where(log, geo, lin)
