"""Physical parameters (Table 1), controller gain layouts and the paper's gain tables.

Every number from the paper lives here once, beside its table or equation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

CHANNELS = ("roll", "pitch", "yaw")


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class QuadParams:
    """X450 quadrotor, Table 1 of Ding & Li (2020)."""

    l: float = 0.2  # m, arm length (propeller to centroid)
    m: float = 1.923  # kg, mass
    g: float = 9.8  # m/s^2
    A: float = 0.0113  # m^2, propeller disc area
    rho: float = 1.29  # kg/m^3, air density
    k_T: float = 1.45e-6  # N s^2, thrust constant
    k_M: float = 2.31e-5  # N m s^2 as printed; unusable (docs/model.md #6), not used by the plant
    Ixx: float = 0.094  # kg m^2
    Iyy: float = 0.094  # kg m^2
    Izz: float = 0.086  # kg m^2
    # docs/model.md #6: a typical yaw-torque-to-thrust ratio, used only for the derived yaw
    # torque limit.
    yaw_moment_ratio: float = 0.016  # m
    thrust_to_weight: float = 2.0  # -, used only for the derived torque limits (docs/model.md #7)

    def __post_init__(self) -> None:
        for name in ("l", "m", "g", "A", "rho", "k_T", "k_M", "Ixx", "Iyy", "Izz",
                     "yaw_moment_ratio", "thrust_to_weight"):
            _positive(name, getattr(self, name))

    @property
    def inertia(self) -> np.ndarray:
        """(Ixx, Iyy, Izz) in kg m^2."""
        return np.array([self.Ixx, self.Iyy, self.Izz])

    @property
    def b(self) -> np.ndarray:
        """Nominal input gains b = 1/I of eq. (8), 1/(kg m^2)."""
        return 1.0 / self.inertia

    @property
    def v_hover(self) -> float:
        """Hover induced velocity sqrt(m g / (8 rho A)) in m/s (momentum theory,
        docs/model.md #3)."""
        return math.sqrt(self.m * self.g / (8.0 * self.rho * self.A))

    @property
    def paper_torque_limit(self) -> np.ndarray:
        """Torque limits in N m derived from Table 1 (docs/model.md #7).

        f_max = thrust_to_weight * m g / 4 per rotor; roll/pitch f_max l; yaw 2 f_max k_M/k_T
        with the typical ratio k_M/k_T = 0.016 m (docs/model.md #6).
        """
        f_max = self.thrust_to_weight * self.m * self.g / 4.0
        rp = f_max * self.l
        return np.array([rp, rp, 2.0 * f_max * self.yaw_moment_ratio])


PAPER_PARAMS = QuadParams()


@dataclass(frozen=True)
class GainLayout:
    """Names, units and documented search bounds of one controller's gain vector."""

    controller: str
    names: tuple[str, ...]
    units: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    log: tuple[bool, ...]
    per_channel: int = field(default=0)

    @property
    def dim(self) -> int:
        return len(self.names)

    def validate(self, gains, *, check_bounds: bool = True) -> np.ndarray:
        """Return gains as a float array (B, dim); raise ValueError on bad shape/values."""
        g = np.asarray(gains, dtype=float)
        if g.ndim == 1:
            g = g[None, :]
        if g.ndim != 2 or g.shape[1] != self.dim:
            raise ValueError(
                f"{self.controller} expects {self.dim} gains {list(self.names)} "
                f"(or an array (B, {self.dim})), got shape {np.shape(gains)}")
        if g.shape[0] == 0:
            raise ValueError(f"{self.controller}: empty batch of gains")
        bad = ~np.isfinite(g)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise ValueError(f"gain {self.names[j]} (row {i}) must be finite, "
                             f"got {float(g[i, j])!r}")
        if check_bounds:
            lo, hi = np.array(self.lower), np.array(self.upper)
            out = (g < lo) | (g > hi)
            if out.any():
                i, j = np.argwhere(out)[0]
                raise ValueError(
                    f"gain {self.names[j]} (row {i}) = {float(g[i, j])!r} is outside its "
                    f"documented "
                    f"bounds [{lo[j]}, {hi[j]}] {self.units[j]}")
        return g

    def to_kernel(self, g: np.ndarray) -> np.ndarray:
        """(B, dim) -> (B, 3, 4): per-channel gain slots read by the kernel."""
        out = np.zeros((g.shape[0], 3, 4))
        out[:, :, : self.per_channel] = g.reshape(g.shape[0], 3, self.per_channel)
        return out


def _layout(controller: str, fields: list[tuple[str, str, float, float]]) -> GainLayout:
    names, units, lo, hi, log = [], [], [], [], []
    for ch in ("phi", "theta", "psi"):
        for name, unit, a, b in fields:
            names.append(f"{name}_{ch}")
            units.append(unit)
            lo.append(a)
            hi.append(b)
            log.append(b / a >= 100.0)
    return GainLayout(controller, tuple(names), tuple(units), tuple(lo), tuple(hi), tuple(log),
                      per_channel=len(fields))


# Search bounds. w_o is capped at 2000 rad/s: RK4 at the default 1 ms step is stable for the
# LESO's triple pole up to 2.785/dt = 2785 rad/s (docs/model.md #25).
LAYOUTS: dict[str, GainLayout] = {
    # eq. (25)-(29): per channel (w_o, beta, k1, k2); gamma, p fixed (Remark 8)
    "nftsmc-leso": _layout("nftsmc-leso", [
        ("w_o", "rad/s", 10.0, 2000.0),
        ("beta", "s^gamma", 1e-3, 1.0),
        ("k1", "1/s", 1.0, 2000.0),
        ("k2", "rad^(1-p)/s", 1.0, 2000.0),
    ]),
    # eq. (55): per channel (w_o, c, k)
    "smc-leso": _layout("smc-leso", [
        ("w_o", "rad/s", 10.0, 2000.0),
        ("c", "1/s", 0.1, 100.0),
        ("k", "1/s", 1.0, 2000.0),
    ]),
    # eq. (56): per channel (w_o, w_c)
    "ladrc": _layout("ladrc", [
        ("w_o", "rad/s", 10.0, 2000.0),
        ("w_c", "rad/s", 1.0, 1000.0),
    ]),
}
CONTROLLERS = tuple(LAYOUTS)
CONTROLLER_CODE = {"nftsmc-leso": 0, "smc-leso": 1, "ladrc": 2}

# Table 2 (NFTSMC-LESO), ordered (w_o, beta, k1, k2) per channel phi, theta, psi.
TABLE2_NFTSMC = (506.11, 0.06, 688.53, 151.88,
                 485.48, 0.02, 436.01, 275.85,
                 497.07, 0.01, 324.63, 105.32)
# Table 5 (SMC-LESO), ordered (w_o, c, k) per channel.
TABLE5_SMC = (504.43, 1.5512, 230.07,
              377.50, 5.9390, 320.47,
              161.69, 1.0448, 114.40)
# Table 6 (LADRC), ordered (w_o, w_c) per channel.
TABLE6_LADRC = (809.173, 269.21,
                673.475, 204.92,
                630.92, 338.05)

_PAPER = {"nftsmc-leso": TABLE2_NFTSMC, "smc-leso": TABLE5_SMC, "ladrc": TABLE6_LADRC}


def check_controller(controller: str) -> str:
    if controller not in LAYOUTS:
        raise ValueError(f"unknown controller {controller!r}; allowed: {list(CONTROLLERS)}")
    return controller


def paper_gains(controller: str = "nftsmc-leso") -> np.ndarray:
    """The paper's tuned gains for `controller` (Tables 2, 5 and 6) as a float array."""
    return np.array(_PAPER[check_controller(controller)], dtype=float)


def gain_layout(controller: str) -> GainLayout:
    return LAYOUTS[check_controller(controller)]
