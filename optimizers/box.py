"""The one map between the unit cube and a box of bounded, optionally log-scaled coordinates.

    value = lower + u (upper - lower)     linear coordinates
    value = lower (upper / lower) ** u     log-scaled coordinates (lower > 0)

with ``u`` clipped to [0, 1] first and the value clipped to [lower, upper] after (rounding can
step one ulp outside). :func:`value_to_unit` is the inverse (not clipped).

A leaf module (numpy and numba only, nothing else of this package): :class:`Box` and the
optimizers' ``minimize`` call :func:`unit_to_value`. The quadrotor core keeps an identical
copy of this map (it imports nothing from the optimizers); tests/test_box_maps.py holds the
two to the same floats, bit for bit, so a point is the same float whichever package mapped it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numba import njit

__all__ = ["Box", "unit_to_value", "units_to_values", "value_to_unit"]


@njit(inline="always", cache=True, nogil=True)
def unit_to_value(u, lower, upper, log):
    """One coordinate of the map above (``log`` a bool or 0/1 flag); compiled, callable from
    Python and inlined into other compiled code."""
    u = min(max(u, 0.0), 1.0)
    if log:
        v = lower * (upper / lower) ** u
    else:
        v = lower + u * (upper - lower)
    return min(max(v, lower), upper)


@njit(cache=True, nogil=True)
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


@dataclass(frozen=True)
class Box:
    """Named box ``[lower, upper]`` searched through the unit cube, mapped by
    :func:`unit_to_value` (geometric where ``log`` is flagged, which needs lower > 0)."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    log: np.ndarray = field(default=None)  # bool per coordinate; None -> all linear

    def __init__(self, names: Sequence[str], lower, upper, log=None):
        names = tuple(str(n) for n in names)
        lower = np.asarray(lower, dtype=float).reshape(-1)
        upper = np.asarray(upper, dtype=float).reshape(-1)
        d = len(names)
        if d < 1:
            raise ValueError(f"Box needs at least one name, got names={names!r}")
        if len(set(names)) != d:
            raise ValueError(f"Box names must be unique, got {names!r}")
        if lower.shape != (d,) or upper.shape != (d,):
            raise ValueError(
                f"Box lower/upper must have {d} entries (one per name), "
                f"got shapes {lower.shape} and {upper.shape}")
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise ValueError(f"Box bounds must be finite, got lower={lower}, upper={upper}")
        if np.any(upper <= lower):
            bad = [names[i] for i in np.flatnonzero(upper <= lower)]
            raise ValueError(f"Box needs lower < upper; violated for {bad} "
                             f"(lower={lower}, upper={upper})")
        if log is None:
            log = np.zeros(d, dtype=bool)
        elif isinstance(log, bool):
            log = np.full(d, log)
        else:
            log = np.asarray(log, dtype=bool).reshape(-1)
            if log.shape != (d,):
                raise ValueError(f"Box log must be a bool or {d} bools, got shape {log.shape}")
        if np.any(log & (lower <= 0)):
            bad = [names[i] for i in np.flatnonzero(log & (lower <= 0))]
            raise ValueError(f"log-scaled coordinates need lower > 0; violated for {bad} "
                             f"(lower={lower})")
        for k, v in (("names", names), ("lower", lower), ("upper", upper), ("log", log)):
            if isinstance(v, np.ndarray):
                v.setflags(write=False)
            object.__setattr__(self, k, v)

    @property
    def dim(self) -> int:
        return len(self.names)

    def from_unit(self, u) -> np.ndarray:
        """Unit cube -> box coordinates (shape preserved, last axis = d); see the module
        docstring (clipped to the box)."""
        return units_to_values(u, self.lower, self.upper, self.log)

    def to_unit(self, x) -> np.ndarray:
        """Box coordinates -> unit cube (inverse of :meth:`from_unit`; not clipped)."""
        return value_to_unit(x, self.lower, self.upper, self.log)

    def __eq__(self, other):
        return (isinstance(other, Box) and self.names == other.names
                and np.array_equal(self.lower, other.lower)
                and np.array_equal(self.upper, other.upper)
                and np.array_equal(self.log, other.log))

    def __hash__(self):
        return hash((self.names, self.lower.tobytes(), self.upper.tobytes(), self.log.tobytes()))
