"""Validated simulation configuration and the Python face of the compiled kernel.

:class:`Simulator` turns a :class:`SimConfig` into the kernel's arrays once (reference table,
scalar configuration, gust tables cached per seed) and exposes the three calls every other
module uses: :meth:`Simulator.evaluate` (a batch of gain vectors, in parallel),
:meth:`Simulator.simulate` (one episode with traces) and the resumable
:meth:`Simulator.reset_batch` / :meth:`Simulator.advance` (the Gymnasium env's path).
All input is checked here, before any simulation runs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numba
import numpy as np

from . import crew, kernel, metrics
from .gusts import GUST_LAWS, GustSpec, gust_nodes, gust_sampling, gust_seeded
from .params import CHANNELS, CONTROLLER_CODE, PAPER_PARAMS, QuadParams, gain_layout
from .references import make_reference, reference_table

OBSERVERS = ("leso", "eso")
#: The sensor noise's stream (docs/model.md #30): its generator is keyed by the episode's gust
#: seed and this id (``SeedSequence(seed, spawn_key=(NOISE_STREAM,))``), a stream apart from
#: the gust's (``default_rng(seed)``), so that the gusts do not move when the noise is on.
NOISE_STREAM = 0x6E6F697365  # "noise"
#: The randomized plant's stream (docs/model.md #32): ``SeedSequence(seed, spawn_key=
#: (PLANT_STREAM,))`` of the episode's gust seed, apart from the gust's and the noise's.
PLANT_STREAM = 0x706C616E74  # "plant"
INTEGRATORS = ("rk4", "euler")
CONTROL_MODES = ("continuous", "sampled")
SIG_MODES = ("tanh", "sign")


def _choice(name: str, value, allowed) -> None:
    if value not in allowed:
        raise ValueError(f"unknown {name} {value!r}; allowed: {list(allowed)}")


def _vec3(name: str, value, *, allow_inf: bool = False) -> np.ndarray:
    v = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy() \
        if np.ndim(value) == 0 else np.asarray(value, dtype=float)
    if v.shape != (3,):
        raise ValueError(f"{name} must be a number or 3 numbers (roll, pitch, yaw), got {value!r}")
    ok = (v > 0) & (np.isfinite(v) | allow_inf)
    if not ok.all():
        raise ValueError(f"{name} must be > 0{'' if allow_inf else ' and finite'}, got {value!r}")
    return v


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines one closed loop except the gains and the gust seed.

    controller     'nftsmc-leso' (eq. 25-29), 'smc-leso' (eq. 55) or 'ladrc' (eq. 56)
    observer       'leso' (eq. 12-15) or 'eso' (eq. 53-54)
    reference      'paper-step', 'paper-cosine', 3 step angles [rad], or a callable
    gust           :class:`GustSpec` or a law name ('zoh', 'filtered', 'sine', 'none', 'dryden':
                   the turbulence of docs/model.md #31)
    amplitude      gust torque scale (docs/model.md #4); overrides ``gust.amplitude`` when given
    horizon, dt    [s]; dt must divide the horizon; RK4 (default) or Euler
    control        'continuous' (law evaluated at every stage, the Simulink reading) or
                   'sampled' (evaluated every ``control_period`` s and held)
    torque_limit   None (as printed), 'paper' (assumed, docs/model.md #7) or N m (1 or 3)
    inertia_scale  plant inertia = scale x Table 1; observers/laws keep the nominal b = 1/I
    sig            'tanh' (eq. 25) or 'sign' (docs/model.md #11 option); gamma, p: Remark 8
    failure        'bounded' (default) or 'rank': how a failed run is priced and whether the
                   loss-of-control rule applies (:mod:`quad_att_env.metrics`, docs/model.md #26)
    error_bound    E [rad] (1 or 3): a run whose |e| passes it has lost control ('bounded')
    error_rate_bound  Edot [rad/s] (1 or 3): the same for |e_dot| ('bounded')
    motor_tau      None or 0 (off, the default: the commanded torque is applied), or the time
                   constant [s] (1 or 3, each >= dt) of a first-order lag from the commanded to
                   the applied torque, tau_dot = (u_cmd - tau) / motor_tau (docs/model.md #28)
    delay_steps    0 (off, the default) or d, a whole number of control periods (<= 32): the
                   transport delay d x control_period [s] of the sampled law's torque, which
                   reaches the actuators d samples after it is commanded (only with
                   control='sampled'; docs/model.md #29)
    sensor_noise   0 (off, the default) or the standard deviation [rad] (1 or 3, each finite
                   and >= 0) of white Gaussian noise on the angles the observer measures, one
                   draw per step dt held over it; the plant, the metrics and the reference
                   stay on the true state (docs/model.md #30)
    randomize      None or (0, 0) (off, the default), or (a, b), each in [0, 1): every episode's
                   plant drawn from its gust seed's own stream, the inertia of each axis scaled
                   by a factor in [1 - a, 1 + a) (on top of ``inertia_scale``) and the torque
                   of each channel's actuators by a gain in [1 - b, 1 + b); the observers and
                   laws keep the nominal b (docs/model.md #32)
    """

    controller: str = "nftsmc-leso"
    observer: str = "leso"
    reference: Any = "paper-step"
    gust: Any = "zoh"
    amplitude: float | None = None
    horizon: float = 10.0
    dt: float = 1e-3
    integrator: str = "rk4"
    control: str = "continuous"
    control_period: float = 0.01
    torque_limit: Any = None
    inertia_scale: Any = 1.0
    sig: str = "tanh"
    gamma: float = 1.5
    p: float = 0.5
    eso_alpha1: float = 0.5
    eso_alpha2: float = 0.25
    eso_delta: float = 0.01
    failure: str = "bounded"
    error_bound: Any = metrics.ERROR_BOUND
    error_rate_bound: Any = metrics.ERROR_RATE_BOUND
    motor_tau: Any = None
    delay_steps: int = 0  # control periods (the delay is delay_steps x control_period s)
    sensor_noise: Any = 0.0  # rad, the std of the angle measurement noise (1 or 3)
    randomize: Any = None  # (inertia_frac, torque_gain_frac), each in [0, 1): the plant per episode
    params: QuadParams = field(default=PAPER_PARAMS)

    def __post_init__(self) -> None:
        gain_layout(self.controller)
        _choice("observer", self.observer, OBSERVERS)
        _choice("integrator", self.integrator, INTEGRATORS)
        _choice("control mode", self.control, CONTROL_MODES)
        _choice("sig", self.sig, SIG_MODES)
        make_reference(self.reference)
        if isinstance(self.gust, str):
            _choice("gust law", self.gust, GUST_LAWS)
        elif not isinstance(self.gust, GustSpec):
            raise ValueError(f"gust must be a law name {list(GUST_LAWS)} or a GustSpec, "
                             f"got {self.gust!r}")
        if self.amplitude is not None and not (
                isinstance(self.amplitude, (int, float)) and math.isfinite(self.amplitude)
                and self.amplitude >= 0):
            raise ValueError(f"gust amplitude must be a finite number >= 0, got {self.amplitude!r}")
        for name in ("horizon", "dt", "control_period"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0 s, got {v!r}")
        if self.horizon > metrics.HORIZON_MAX:
            raise ValueError(f"horizon must be <= {metrics.HORIZON_MAX} s, got {self.horizon!r}")
        n = round(self.horizon / self.dt)
        if n < 1 or abs(n * self.dt - self.horizon) > 1e-9 * self.horizon:
            raise ValueError(f"dt = {self.dt!r} s must divide the horizon {self.horizon!r} s "
                             f"into a whole number of steps")
        m = round(self.control_period / self.dt)
        if m < 1 or abs(m * self.dt - self.control_period) > 1e-9 * self.control_period:
            raise ValueError(f"control_period = {self.control_period!r} s must be a whole "
                             f"multiple of dt = {self.dt!r} s")
        if not (1.0 < self.gamma < 2.0):
            raise ValueError(f"gamma must lie in (1, 2) (eq. 25), got {self.gamma!r}")
        if not (0.0 < self.p < 1.0):
            raise ValueError(f"p must lie in (0, 1) (eq. 27), got {self.p!r}")
        if not (0 < self.eso_delta < 1) or not (0 < self.eso_alpha1 <= 1) \
                or not (0 < self.eso_alpha2 <= 1):
            raise ValueError("ESO needs 0 < delta < 1 and 0 < alpha <= 1 (eq. 54), got "
                             f"delta={self.eso_delta!r}, alpha1={self.eso_alpha1!r}, "
                             f"alpha2={self.eso_alpha2!r}")
        self.torque_limits()
        _vec3("inertia_scale", self.inertia_scale)
        _choice("failure rule", self.failure, metrics.FAILURE_RULES)
        self.loss_bounds()
        self.motor_taus()
        self._check_delay()
        self.sensor_noise_std()
        self.randomize_fracs()

    # --- derived -----------------------------------------------------------------------------
    @property
    def n_steps(self) -> int:
        return int(round(self.horizon / self.dt))

    @property
    def hold_steps(self) -> int:
        return int(round(self.control_period / self.dt))

    @property
    def gust_spec(self) -> GustSpec:
        spec = GustSpec(law=self.gust) if isinstance(self.gust, str) else self.gust
        if self.amplitude is not None:
            spec = replace(spec, amplitude=float(self.amplitude))
        return spec

    def torque_limits(self) -> np.ndarray:
        """Torque limits (3,) in N m; inf where unlimited."""
        tl = self.torque_limit
        if tl is None:
            return np.full(3, np.inf)
        if isinstance(tl, str):
            if tl != "paper":
                raise ValueError(f"torque_limit must be None, 'paper' or > 0 N m, got {tl!r}")
            return self.params.paper_torque_limit
        return _vec3("torque_limit", tl, allow_inf=True)

    def motor_taus(self) -> np.ndarray | None:
        """Actuator lag time constants (3,) in s, or None when the lag is off (docs/model.md
        #28). Each must be finite and at least dt: RK4 is stable on the lag for dt / tau below
        2.785, and a lag shorter than the step is not resolved by it."""
        tau = self.motor_tau
        if tau is None or (np.ndim(tau) == 0 and not isinstance(tau, (bool, np.bool_))
                           and isinstance(tau, (int, float, np.integer, np.floating))
                           and tau == 0):
            return None
        allowed = (f"allowed: None or 0 (off), or 1 or 3 finite numbers >= dt = {self.dt!r} s "
                   f"(typical: 0.005-0.05 s, docs/model.md #28)")
        try:
            v = np.asarray(tau, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"motor_tau must be a number of seconds, got {tau!r}; "
                             f"{allowed}") from None
        if isinstance(tau, (bool, np.bool_, str)) or v.shape not in ((), (3,)) \
                or np.asarray(tau).dtype.kind not in "iuf":      # no text, no booleans
            raise ValueError(f"motor_tau must be a number or 3 numbers (roll, pitch, yaw) of "
                             f"seconds, got {tau!r}; {allowed}")
        v = np.broadcast_to(v, (3,)).copy()
        if not (np.all(np.isfinite(v)) and np.all(v >= self.dt)):
            raise ValueError(f"motor_tau = {tau!r} s is out of range; {allowed}")
        return v

    def _check_delay(self) -> None:
        """delay_steps: an integer 0 .. kernel.DELAY_MAX, and > 0 only under the sampled law
        (docs/model.md #29)."""
        d = self.delay_steps
        allowed = (f"allowed: an integer 0 (off) .. {kernel.DELAY_MAX} control periods "
                   f"(typical: 1-6 ms of delay, docs/model.md #29)")
        if isinstance(d, (bool, np.bool_)) or not isinstance(d, (int, np.integer)):
            raise ValueError(f"delay_steps must be a whole number of control periods, got "
                             f"{d!r}; {allowed}")
        if not 0 <= d <= kernel.DELAY_MAX:
            raise ValueError(f"delay_steps = {d!r} is out of range; {allowed}")
        if d > 0 and self.control != "sampled":
            raise ValueError(f"delay_steps = {d!r} needs control='sampled' (the delay holds the "
                             f"sampled law's torques, control_period = {self.control_period!r} s "
                             f"each), got control={self.control!r}")

    @property
    def delay(self) -> float:
        """The transport delay [s]: delay_steps control periods (0.0 when off)."""
        return self.delay_steps * self.control_period

    def sensor_noise_std(self) -> np.ndarray | None:
        """The sensor noise's standard deviations (3,) in rad, or None when it is off (0, or
        0 on every channel; docs/model.md #30)."""
        sn = self.sensor_noise
        allowed = ("allowed: 0 (off), or 1 or 3 finite numbers >= 0 of rad (typical: "
                   "0.001-0.01 rad, docs/model.md #30)")
        try:
            kind, shape = np.asarray(sn).dtype.kind, np.shape(sn)
        except ValueError:  # ragged
            kind, shape = "O", None
        if isinstance(sn, (bool, np.bool_, str)) or kind not in "iuf" or shape not in ((), (3,)):
            raise ValueError(f"sensor_noise must be a number or 3 numbers (roll, pitch, yaw) of "
                             f"rad, got {sn!r}; {allowed}")
        v = np.broadcast_to(np.asarray(sn, dtype=float), (3,)).copy()
        if not (np.all(np.isfinite(v)) and np.all(v >= 0)):
            raise ValueError(f"sensor_noise = {sn!r} rad is out of range; {allowed}")
        return v if np.any(v > 0) else None

    def randomize_fracs(self) -> tuple[float, float] | None:
        """The randomized plant's half-widths (inertia_frac a, torque_gain_frac b), or None when
        it is off (None, or a = b = 0; docs/model.md #32)."""
        rz = self.randomize
        if rz is None:
            return None
        allowed = ("allowed: None (off), or (inertia_frac, torque_gain_frac), two finite "
                   "numbers in [0, 1) (e.g. (0.2, 0.1): inertia x [0.8, 1.2], actuator gain x "
                   "[0.9, 1.1], docs/model.md #32)")
        try:
            kind, shape = np.asarray(rz).dtype.kind, np.shape(rz)
        except ValueError:  # ragged
            kind, shape = "O", None
        flags = isinstance(rz, (list, tuple)) and any(isinstance(v, (bool, np.bool_))
                                                        for v in rz)
        if isinstance(rz, (str, bytes)) or flags or kind not in "iuf" or shape != (2,):
            raise ValueError(f"randomize must be None or two numbers (inertia_frac, "
                             f"torque_gain_frac), got {rz!r}; {allowed}")
        a, b = (float(v) for v in np.asarray(rz, dtype=float))
        if not all(math.isfinite(v) and 0.0 <= v < 1.0 for v in (a, b)):
            raise ValueError(f"randomize = {rz!r} is out of range; {allowed}")
        return None if a == b == 0.0 else (a, b)

    def loss_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Loss-of-control bounds (E [rad], Edot [rad/s]), (3,) each; inf under 'rank'."""
        e = _vec3("error_bound", self.error_bound)
        ed = _vec3("error_rate_bound", self.error_rate_bound)
        if self.failure == "rank":
            return np.full(3, np.inf), np.full(3, np.inf)
        return e, ed

    def with_(self, **changes) -> "SimConfig":
        names = {f.name for f in fields(self)}
        bad = sorted(set(changes) - names)
        if bad:
            raise TypeError(f"unknown simulation option(s) {bad}; allowed: {sorted(names)}")
        return replace(self, **changes)


@dataclass
class BatchState:
    """Resumable state of B episodes (arrays laid out as in :mod:`quad_att_env.kernel`)."""

    x: np.ndarray
    uh: np.ndarray
    acc: np.ndarray
    k: np.ndarray
    status: np.ndarray
    gains: np.ndarray
    gidx: np.ndarray
    gust: np.ndarray  # (S, M, 3) realizations as nodes (kernel layout ``gust``)
    noise: np.ndarray  # (S, N, 3) sensor noise (kernel layout ``noise``; off: never read)
    plant: np.ndarray  # (S, NPL) randomized plants (kernel layout ``plant``; off: never read)

    @property
    def itse(self) -> np.ndarray:
        """ITSE accrued so far, (B, 3)."""
        return self.acc[:, [kernel.NA * c + kernel.A_ITSE for c in range(3)]]

    def batch(self, ref: np.ndarray, cfg: np.ndarray, icfg: np.ndarray) -> kernel.Batch:
        """These episodes with the reference and configuration they run under, as the
        :data:`kernel.Batch` every kernel entry point takes (views, no copies)."""
        return kernel.Batch(self.x, self.uh, self.acc, self.k, self.status, self.gains, self.gidx,
                            ref, self.gust, self.noise, self.plant, cfg, icfg)


@dataclass
class EpisodeResult:
    """One episode: traces on the step grid, per-channel metrics, cost, divergence (the
    numerical guard) or loss of control, and the time ``t_div`` the run ended if either."""

    traces: dict[str, np.ndarray]
    metrics: dict[str, dict[str, float]]
    cost: float
    diverged: bool
    t_div: float | None
    lost: bool = False  # loss of control (status LOST); t_div is then t_loss

    def to_json(self) -> dict:
        def clean(v):
            return None if not np.isfinite(v) else float(v)
        return {"metrics": {ch: {k: clean(self.metrics[ch][k]) for k in metrics.METRIC_NAMES}
                            for ch in CHANNELS},
                "cost": float(self.cost), "diverged": bool(self.diverged),
                "lost": bool(self.lost), "t_div": self.t_div}


class Simulator:
    """Compiled closed loop for one :class:`SimConfig`."""

    def __init__(self, config: SimConfig | None = None, **overrides):
        config = (config or SimConfig()).with_(**overrides)
        self.config = config
        self.layout = gain_layout(config.controller)
        n, dt = config.n_steps, config.dt
        self.ref = reference_table(config.reference, n, dt)
        self._spec = config.gust_spec
        self.gust_kind, self.gust_step = gust_sampling(self._spec, dt)
        self.gust_seeded = gust_seeded(self._spec)
        self._gust_cache: dict[int, np.ndarray] = {}
        self._bank_key: tuple | None = None
        self._bank = None
        self.noise_std = config.sensor_noise_std()  # None: off
        self._noise_cache: dict[int, np.ndarray] = {}
        self._noise_key: tuple | None = None
        self._noise_bank = None
        self.randomize = config.randomize_fracs()  # None: off (docs/model.md #32)
        self._plant_key: tuple | None = None
        self._plant_bank = None
        cfg = np.zeros(kernel.NCFG)
        cfg[kernel.C_DT] = dt
        cfg[kernel.C_B0:kernel.C_B0 + 3] = config.params.b
        scale = _vec3("inertia_scale", config.inertia_scale)
        cfg[kernel.C_I0:kernel.C_I0 + 3] = config.params.inertia * scale
        cfg[kernel.C_LIM0:kernel.C_LIM0 + 3] = config.torque_limits()
        cfg[kernel.C_GAMMA] = config.gamma
        cfg[kernel.C_P] = config.p
        cfg[kernel.C_ALPHA1] = config.eso_alpha1
        cfg[kernel.C_ALPHA2] = config.eso_alpha2
        cfg[kernel.C_DELTA] = config.eso_delta
        cfg[kernel.C_ANGLE_MAX] = metrics.ANGLE_MAX
        cfg[kernel.C_RATE_MAX] = metrics.RATE_MAX
        cfg[kernel.C_GUST_STEP] = self.gust_step
        e_max, edot_max = config.loss_bounds()
        cfg[kernel.C_E_MAX:kernel.C_E_MAX + 3] = e_max
        cfg[kernel.C_EDOT_MAX:kernel.C_EDOT_MAX + 3] = edot_max
        taus = config.motor_taus()
        if taus is not None:  # docs/model.md #28; off: 0 and I_LAG 0
            cfg[kernel.C_INV_TAU:kernel.C_INV_TAU + 3] = 1.0 / taus
        # a reference jump (the start from rest included) as large as E loses control at once
        jump = np.abs(np.concatenate([self.ref[:1, 0, :, 0],
                                      self.ref[1:, 0, :, 0] - self.ref[:-1, 2, :, 0]])).max(0)
        if np.any(jump >= e_max):
            raise ValueError(f"reference jumps {jump.tolist()} rad reach error_bound "
                             f"{e_max.tolist()} rad: the run would lose control at once; "
                             f"give a larger error_bound or failure='rank'")
        self.cfg = cfg
        self.icfg = self._icfg(kernel.MODE_CONTINUOUS if config.control == "continuous"
                               else kernel.MODE_SAMPLED)
        self.icfg_torque = self._icfg(kernel.MODE_TORQUE)
        self.icfg_residual = self._icfg(kernel.MODE_RESIDUAL)  # continuous law + held uh

    def _icfg(self, mode: int) -> np.ndarray:
        c = self.config
        ic = np.zeros(kernel.NICFG, dtype=np.int64)
        ic[kernel.I_N] = c.n_steps
        ic[kernel.I_CTRL] = CONTROLLER_CODE[c.controller]
        ic[kernel.I_OBS] = OBSERVERS.index(c.observer)
        ic[kernel.I_INTEG] = INTEGRATORS.index(c.integrator)
        ic[kernel.I_MODE] = mode
        ic[kernel.I_SIG] = SIG_MODES.index(c.sig)
        ic[kernel.I_FAST] = int(c.gamma == 1.5 and c.p == 0.5)
        ic[kernel.I_HOLD] = c.hold_steps
        ic[kernel.I_GUST] = self.gust_kind
        ic[kernel.I_LAG] = int(c.motor_taus() is not None)
        # the delay acts on the sampled law's torques; external torques are applied as given
        ic[kernel.I_DELAY] = c.delay_steps if mode == kernel.MODE_SAMPLED else 0
        ic[kernel.I_NOISE] = int(self.noise_std is not None)  # the observer's, in every mode
        ic[kernel.I_RAND] = int(self.randomize is not None)  # the plant's, in every mode
        return ic

    # --- gusts -------------------------------------------------------------------------------
    def gust_for(self, seed: int) -> np.ndarray:
        """The realization of one gust seed as the kernel reads it: nodes (M, 3) in N m
        (:func:`quad_att_env.gusts.gust_nodes`). Depends only on the gust law, seed and
        horizon; seed-independent laws (sine, none) give one shared, read-only array."""
        seed = check_seed(seed)
        key = seed if self.gust_seeded else 0
        nodes = self._gust_cache.get(key)
        if nodes is None:
            _, _, nodes = gust_nodes(self._spec, key, self.config.n_steps, self.config.dt,
                                     self.config.params)
            nodes.setflags(write=False)
            if len(self._gust_cache) >= 4096:  # 2.4 kB each at the defaults
                self._gust_cache.clear()
            self._gust_cache[key] = nodes
        return nodes

    def gust_table(self, seed: int) -> np.ndarray:
        """The gust torques (N, 3 points, 3 channels) the kernel samples for one seed (for
        baselines and plots; the kernel itself never builds this table)."""
        nodes = self.gust_for(seed)[None]
        return kernel.sample_gust(nodes, 0, self.gust_kind, self.gust_step, self.config.dt,
                             self.config.n_steps)

    def gust_bank(self, seeds) -> np.ndarray:
        """Stacked realizations (S, M, 3); the last bank is kept (tasks reuse theirs)."""
        key = tuple(seeds)
        if self._bank_key != key:
            self._bank = np.stack([self.gust_for(s) for s in key])
            self._bank_key = key
        return self._bank

    # --- sensor noise (docs/model.md #30) ----------------------------------------------------
    def noise_for(self, seed: int) -> np.ndarray:
        """The sensor noise of one gust seed as the kernel reads it: (N, 3) in rad, step k's
        noise on each channel's measured angle in row k, from its own stream (:data:`NOISE_STREAM`)
        and read-only; with the noise off one shared row of zeros (1, 3)."""
        seed = check_seed(seed)
        if self.noise_std is None:
            return _NOISE_OFF[0]
        table = self._noise_cache.get(seed)
        if table is None:
            table = noise_table(self.noise_std, seed, self.config.n_steps)
            table.setflags(write=False)
            if len(self._noise_cache) >= 64:  # 240 kB each at the defaults
                self._noise_cache.clear()
            self._noise_cache[seed] = table
        return table

    def noise_bank(self, seeds) -> np.ndarray:
        """Stacked noise tables (S, N, 3) of the seeds; with the noise off (1, 1, 3) zeros,
        never read. The last bank is kept, as :meth:`gust_bank` keeps its own."""
        if self.noise_std is None:
            return np.zeros((1, 1, 3))
        key = tuple(seeds)
        if self._noise_key != key:
            self._noise_bank = np.stack([self.noise_for(s) for s in key])
            self._noise_key = key
        return self._noise_bank

    # --- randomized plants (docs/model.md #32) -----------------------------------------------
    def plant_scales(self, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """The plant of one gust seed: (inertia factors (3,), actuator gains (3,)), drawn by
        :func:`plant_draw` (ones with the option off)."""
        seed = check_seed(seed)
        if self.randomize is None:
            return np.ones(3), np.ones(3)
        return plant_draw(self.randomize, seed)

    def plant_for(self, seed: int) -> np.ndarray:
        """The plant of one gust seed as the kernel reads it: a row (NPL,) of inertia [kg m^2]
        (Table 1 x inertia_scale x the drawn factor), its inverse and the actuator gains; with
        the option off the nominal plant (never read)."""
        s, g = self.plant_scales(seed)
        inertia = self.cfg[kernel.C_I0:kernel.C_I0 + 3] * s
        row = np.empty(kernel.NPL)
        row[kernel.PL_I:kernel.PL_I + 3] = inertia
        row[kernel.PL_INV_I:kernel.PL_INV_I + 3] = 1.0 / inertia
        row[kernel.PL_KG:kernel.PL_KG + 3] = g
        return row

    def plant_bank(self, seeds) -> np.ndarray:
        """Stacked plant rows (S, NPL) of the seeds; with the option off one nominal row, never
        read. The last bank is kept, as :meth:`gust_bank` keeps its own."""
        if self.randomize is None:
            return self.plant_for(0)[None]
        key = tuple(seeds)
        if self._plant_key != key:
            self._plant_bank = np.stack([self.plant_for(s) for s in key])
            self._plant_key = key
        return self._plant_bank

    def forget_scenarios(self) -> None:
        """Drop the cached realizations (gust nodes, noise tables, plant rows and their banks):
        the next use of a seed generates them again, as a fresh seed would (``quadatt bench``
        times that generation on both sides of a row)."""
        self._gust_cache.clear()
        self._noise_cache.clear()
        self._bank_key = self._noise_key = self._plant_key = None

    # --- resumable batch ---------------------------------------------------------------------
    def reset_batch(self, gains, seeds, *, check_bounds: bool = True) -> BatchState:
        """Initial state of len(seeds) episodes (zero attitude, rates and observer state)."""
        seeds = list(seeds)
        g = self.layout.validate(gains, check_bounds=check_bounds)
        if g.shape[0] == 1 and len(seeds) > 1:
            g = np.repeat(g, len(seeds), axis=0)
        if g.shape[0] != len(seeds):
            raise ValueError(f"{g.shape[0]} gain rows for {len(seeds)} seeds")
        uniq = sorted(set(seeds))
        pos = {s: i for i, s in enumerate(uniq)}
        gust = self.gust_bank(uniq)
        b = len(seeds)
        return BatchState(x=np.zeros((b, kernel.NX)), uh=np.zeros((b, 3)),
                          acc=np.zeros((b, kernel.NACC)),
                          k=np.zeros(b, dtype=np.int64), status=np.zeros(b, dtype=np.int64),
                          gains=self.layout.to_kernel(g),
                          gidx=np.array([pos[s] for s in seeds], dtype=np.int64),
                          gust=gust, noise=self.noise_bank(uniq), plant=self.plant_bank(uniq))

    def advance(self, st: BatchState, nsteps: int, *, gains=None, torque=None,
                parallel: bool | None = None) -> BatchState:
        """Advance every running episode by ``nsteps`` steps, with new gains or torques.

        ``gains`` (B, d) replaces the gain vectors (bounds are the caller's business: the env
        maps its action box onto them). ``torque`` (B, 3) in N m switches these steps to
        external torque, held over the call (the env's torque mode; limits still apply).
        """
        if gains is not None:
            st.gains[:] = self.layout.to_kernel(self.layout.validate(gains, check_bounds=False))
        icfg = self.icfg
        if torque is not None:
            tq = np.asarray(torque, dtype=float).reshape(st.x.shape[0], 3)
            if not np.all(np.isfinite(tq)):
                raise ValueError(f"torques must be finite, got {tq!r}")
            st.uh[:] = tq
            icfg = self.icfg_torque
        self.run(st, int(nsteps), icfg, parallel)
        return st

    def run(self, st: BatchState, nsteps: int, icfg=None, parallel: bool | None = None,
            per_thread: int = 4) -> None:
        """Advance every running episode of ``st`` by ``nsteps`` steps with the kernel flags
        ``icfg`` (default: this configuration's control law; ``icfg_torque`` holds ``st.uh``).

        ``parallel`` None: over the numba threads when there are several episodes and threads.
        ``per_thread``: at most so many chunks per thread (:func:`n_chunks`).
        No validation here (the caller built ``st`` with :meth:`reset_batch`).
        """
        if icfg is None:
            icfg = self.icfg
        b = st.x.shape[0]
        nthreads = threads_for(b, parallel)
        bt = st.batch(self.ref, self.cfg, icfg)
        if nthreads > 1:
            crew.advance(bt, nsteps, n_chunks(b, nthreads, per_thread), nthreads)
        else:
            kernel.advance_serial(bt, nsteps)

    # --- whole episodes ----------------------------------------------------------------------
    def run_batch(self, gains, seeds, parallel: bool | None = None) -> BatchState:
        st = self.reset_batch(gains, seeds)
        self.run(st, self.config.n_steps, self.icfg, parallel)
        return st

    def simulate(self, gains, seed: int = 0, weights=(1.0, 1.0, 1.0)) -> EpisodeResult:
        """One episode with traces at every grid point t_0 .. t_N."""
        st = self.reset_batch(gains, [seed])
        n = self.config.n_steps
        rec = np.full((n + 1, kernel.NREC), np.nan)
        kernel.run_traced(st.batch(self.ref, self.cfg, self.icfg), rec)
        kk = int(st.k[0])
        diverged = bool(st.status[0] == kernel.DIVERGED)
        lost = bool(st.status[0] == kernel.LOST)
        rec = rec[: kk + 1] if not (diverged or lost) else rec[:kk]
        traces = {
            "t": rec[:, 0], "reference": rec[:, 1:4], "angle": rec[:, 4:7],
            "rate": rec[:, 7:10], "observer": rec[:, 10:19].reshape(-1, 3, 3),
            "disturbance": rec[:, kernel.R_F:kernel.R_F + 3],
            "torque": rec[:, kernel.R_U:kernel.R_U + 3],  # commanded (clamped)
            # what the plant sees: the lag's state, else the delayed torque, else the command
            "applied_torque": rec[:, kernel.R_TAU:kernel.R_TAU + 3],
            # what the observer measures: the angle plus the sensor noise (docs/model.md #30)
            "measured_angle": rec[:, kernel.R_Y:kernel.R_Y + 3],
        }
        mets = metrics.from_accumulators(st.acc)
        per_channel = {ch: {k: float(v[0]) for k, v in mets[ch].items()} for ch in CHANNELS}
        c = float(self.cost(st.acc, st.status, weights)[0])
        return EpisodeResult(traces, per_channel, c, diverged,
                             float(st.acc[0, kernel.A_TDIV]) if diverged or lost else None, lost)

    def cost(self, acc, status, weights) -> np.ndarray:
        """:func:`metrics.cost` of runs of this configuration (its failure rule and bounds)."""
        c = self.config
        return metrics.cost(acc, status, weights, c.horizon, c.failure, _vec3("error_bound",
                                                                        c.error_bound))


def threads_for(b: int, parallel: bool | None) -> int:
    """The threads a run of b episodes takes: the numba threads if ``parallel`` (None: when
    there are several episodes), else 1."""
    if parallel or (parallel is None and b > 1):
        return numba.get_num_threads()
    return 1


def n_chunks(b: int, nthreads: int, per_thread: int = 4) -> int:
    """How many chunks :func:`crew.advance` splits b episodes into on nthreads threads.

    While every thread can have a chunk of at least ``LANES_MIN`` episodes (so that the
    kernel runs them in lanes), a multiple of nthreads: one chunk per thread, or up to
    ``per_thread`` per thread of at least ``LANES`` episodes each, handed out dynamically so
    that a core shared with another process takes fewer of them. Fewer episodes: up to 4
    chunks per thread. Results never depend on the chunking.
    """
    if b >= kernel.LANES_MIN * nthreads:
        return nthreads * max(1, min(per_thread, b // (kernel.LANES * nthreads)))
    return max(1, min(b, 4 * nthreads))


def noise_table(std, seed: int, n: int) -> np.ndarray:
    """Sensor noise (n, 3) in rad: white Gaussian, standard deviation ``std`` (3,) per channel,
    from the generator of ``SeedSequence(seed, spawn_key=(NOISE_STREAM,))`` (docs/model.md #30):
    one standard normal per step and channel, in that order, scaled by the channel's std."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(NOISE_STREAM,)))
    return rng.standard_normal((n, 3)) * np.asarray(std, dtype=float)


def plant_draw(fracs, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A randomized plant (docs/model.md #32): six uniforms u in [0, 1) from the generator of
    ``SeedSequence(seed, spawn_key=(PLANT_STREAM,))``, in that order; the inertia factors
    1 + a (2 u[0:3] - 1) in [1 - a, 1 + a) per axis and the actuator gains 1 + b (2 u[3:6] - 1)
    in [1 - b, 1 + b) per channel, (a, b) = ``fracs``."""
    a, b = fracs
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(PLANT_STREAM,)))
    u = rng.random(6)
    return 1.0 + a * (2.0 * u[:3] - 1.0), 1.0 + b * (2.0 * u[3:] - 1.0)


#: The noise the kernel is given with the sensor noise off: one read-only row of zeros, never
#: read (read-only, as a cached table is, so that the single env compiles one signature).
_NOISE_OFF = np.zeros((1, 1, 3))
_NOISE_OFF.setflags(write=False)


def check_seed(seed) -> int:
    """A gust seed as an int; ValueError unless it is an integer >= 0 (bools refused)."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"gust seed must be an integer >= 0, got {seed!r}")
    return int(seed)
