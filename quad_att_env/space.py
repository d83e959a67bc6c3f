"""The box of gains searched over, and the one map between it, the unit cube and [-1, 1].

``Space.from_unit`` (optimizers' unit cube), ``Space.from_symmetric`` (the env's action box
[-1, 1]) and the env's compiled action writer all go through :func:`unit_to_value`, so a gain
vector is the same float whichever path produced it:

    value = lower + u (upper - lower)     linear coordinates
    value = lower (upper / lower) ** u     log-scaled (bounds spanning >= 2 decades)

with ``u`` clipped to [0, 1] first and the value clipped to [lower, upper] after (rounding can
step one ulp outside). ``to_unit`` / ``to_symmetric`` are the inverses (not clipped).

The map is the core's own, :mod:`quad_att_env.boxmap` (``optimizers.Box`` keeps an identical
copy; a test holds the two to the same floats).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .boxmap import unit_to_value, units_to_values, value_to_unit
from .params import GainLayout

__all__ = ["Space", "unit_to_value"]


@dataclass(frozen=True)
class Space:
    """The box searched over: names, units, bounds and which coordinates are log-scaled."""

    names: tuple[str, ...]
    units: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    log: np.ndarray

    @classmethod
    def from_layout(cls, layout: GainLayout) -> "Space":
        return cls(layout.names, layout.units, np.array(layout.lower), np.array(layout.upper),
                   np.array(layout.log, dtype=bool))

    @property
    def dim(self) -> int:
        return len(self.names)

    def from_unit(self, u) -> np.ndarray:
        """Unit cube (..., d) -> gains (..., d); see the module docstring."""
        u = np.asarray(u, dtype=float)
        if u.shape[-1:] != (self.dim,):
            raise ValueError(f"points must have {self.dim} coordinates {list(self.names)} on "
                             f"the last axis, got shape {u.shape}")
        return units_to_values(u, self.lower, self.upper, self.log)

    def to_unit(self, x) -> np.ndarray:
        return value_to_unit(x, self.lower, self.upper, self.log)

    def from_symmetric(self, a) -> np.ndarray:
        """[-1, 1] (the env's action box) -> gains, through :meth:`from_unit`."""
        return self.from_unit((np.asarray(a, dtype=float) + 1.0) / 2.0)

    def to_symmetric(self, x) -> np.ndarray:
        return 2.0 * self.to_unit(x) - 1.0
