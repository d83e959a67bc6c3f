"""The single Gymnasium env ``QuadAttitude-v0``: one episode of a task's compiled loop."""
from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np

from .. import kernel
from ..plots import render_history
from ..sim import BatchState
from ..tasks import Task
from .compiled import (
    STEP_DIVERGED,
    STEP_HORIZON,
    STEP_NOT_RUNNING,
    STEP_RUNNING,
    observe,
    pack,
    step_packed,
)
from .layout import O_COST, O_ITSE, O_ME, O_REWARD, R0_R, SEED_HIGH
from .setup import EnvSetup


class QuadAttitudeEnv(gym.Env):
    """
    ## Description

    Attitude control of the X450 quadrotor of Ding & Li (2020) under crosswind gusts: the
    rigid-body rotation of eq. (2), the gust torques of eq. (3)-(7), a LESO per channel
    (eq. 12-15) and, in ``gains`` mode, the NFTSMC law of eq. (25)-(29), run by the task's
    compiled kernel (RK4 at ``dt`` = 1 ms by default). One env step is one control period
    (10 ms by default). The problem is the task's: ``paper-step`` (Case 1, cost = ITSE of the
    three channels) or ``paper-cosine`` (Case 3, cost = roll ITSE). ``action_mode``:
    ``gains`` (the 12 gains; a constant action is a fixed tuning, its return minus
    ``task.evaluate`` of those gains), ``torque`` (the body torques; the LESO still runs) or
    ``residual`` (the continuous law with fixed ``base_gains`` plus a correction; a zero
    action is the base controller, its return minus ``task.evaluate(base_gains)`` to the last
    bit). Tuning advice, magnitudes and SB3 recipes: docs/env.md.

    ## Action Space

    ``gains``: ``Box(-1, 1, (12,), float32)``, mapped onto the task's gain bounds by
    ``task.space.from_symmetric`` and held for one control period; channel c = phi, theta, psi:

    | Num    | Action      | Bounds (a = -1 .. +1)    | Scale | Unit          |
    |--------|-------------|--------------------------|-------|---------------|
    | 4c + 0 | w_o (LESO)  | 10 .. 2000               | log   | rad/s         |
    | 4c + 1 | beta        | 1e-3 .. 1                | log   | s^gamma       |
    | 4c + 2 | k1          | 1 .. 2000                | log   | 1/s           |
    | 4c + 3 | k2          | 1 .. 2000                | log   | rad^(1-p)/s   |

    (other ``controller=`` layouts: ``task.space``). ``torque``: ``Box(-1, 1, (3,), float32)``,
    torque_c = a_c limit_c. ``residual``: ``Box(-1, 1, (3,), float32)``, applied torque
    ``clamp(u_law,c + a_c residual_scale limit_c, +-limit_c)`` at every RK4 stage. The limits
    are the task's, or ``PAPER_PARAMS.paper_torque_limit`` when it has none (docs/model.md #7).

    ## Observation Space

    ``Box(13,) float32`` (``residual``: ``Box(16,)``); channel c = roll, pitch, yaw:

    | Num    | Observation                         | Bound +-    | Bound +-, rank | Unit    |
    |--------|-------------------------------------|-------------|----------------|---------|
    | 4c + 0 | tracking error e = r - y (measured)  | E + Edot dt | 100 + r_b      | rad     |
    | 4c + 1 | estimated error rate r_dot - x2_hat | 2 Edot      | 1e4 + rd_b     | rad/s   |
    | 4c + 2 | LESO disturbance estimate x3_hat    | 1e6         | 1e6            | rad/s^2 |
    | 4c + 3 | reference r                         | r_b         | r_b            | rad     |
    | 12     | normalised time t / T               | [0, 1]      | [0, 1]         | -       |
    | 13 + c | residual only: u_law,c(t_k) / lim_c | 1 + scale   | 1 + scale      | -       |

    E, Edot: ``error_bound`` (pi/2 rad) and ``error_rate_bound`` (500 rad/s); r_b = max(1,
    max abs r of the channel), rd_b = max abs r_dot; scale = ``residual_scale``. Values are
    clipped to the bounds, NaN is reported as 0. y is the angle the law measures: the true
    angle, plus the episode's angle noise at t_k with ``sensor_noise`` on (docs/model.md #30;
    the reward and the metrics use the true angle).

    ## Rewards

    ``-(w . (ITSE(t_k+1) - ITSE(t_k)))``, the task-weighted ITSE accrued over the step (the
    kernel's online RK4 quadrature). The float64 sum of the rewards in step order is exactly
    ``-info["episode_cost"]``, the task's cost with its ``failure`` rule: ``"bounded"``
    (default) prices a loss of control at t as ``sum_c w_c E_c^2 (T^2 - t^2) / 2`` more ITSE,
    the numerical guard as ``sum_c w_c E_c^2 T^2 / 2`` (370.1 on paper-step); ``"rank"``
    returns ``-1e9 (2 - t_div / T)`` on divergence. ``info``: ``t``, ``itse`` (3,), ``me``
    (3,), ``cost``, ``gust_seed``; the last step adds ``metrics``, ``episode_cost``,
    ``diverged``, ``lost_control`` and ``t_end``.

    ## Starting State

    Zero attitude, rates and observer state at t = 0. The gust seed is drawn from
    ``self.np_random`` at every reset, unless ``options={"scenario": i}`` (``task.seeds[i]``)
    or ``options={"gust_seed": s}``; the same ``reset(seed=...)`` gives the same episode.

    ## Episode End

    * Termination: loss of control (some channel's |e| > E or |e_dot| > Edot, checked at every
      kernel step) or the numerical guard (an angle beyond 100 rad, a rate beyond 1e4 rad/s, a
      non-finite state); with ``failure="rank"`` the guard only.
    * Truncation: the task horizon T, ``ceil(T / control_period)`` steps (1000 by default),
      which ``env.spec.max_episode_steps`` reports.

    ## Arguments

    ```python
    gym.make("QuadAttitude-v0", task="paper-step", action_mode="gains", control_period=0.01,
             render_mode=None, leso_gains=None, base_gains=None, residual_scale=None,
             **overrides)
    ```

    * ``task``: ``"paper-step"``, ``"paper-cosine"`` or a :class:`~quad_att_env.tasks.Task`.
    * ``action_mode``: ``"gains"``, ``"torque"`` or ``"residual"``.
    * ``control_period``: seconds per env step, a whole multiple of the task's ``dt``
      (default None: the task's own ``SimConfig.control_period``, 0.01 s unless the task
      says otherwise; `realistic` samples its law at 0.002 s).
    * ``render_mode``: ``None`` or ``"rgb_array"``.
    * ``leso_gains``: torque mode only, 1 or 3 LESO bandwidths w_o [rad/s].
    * ``base_gains``, ``residual_scale`` (in (0, 2], default 0.25): residual mode only.
    * ``**overrides``: any ``SimConfig`` field and ``seed``/``seeds``/``weights``; unknown
      names raise ``TypeError``.

    ## Version History

    * v0 (quad-att-env 0.2): the one registered version; loss-of-control termination and the
      bounded failure return, ``action_mode="residual"``, returns summed exactly. The first
      release's rule is ``gym.make("QuadAttitude-v0", failure="rank")``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, task: str | Task = "paper-step", action_mode: str = "gains",
                 control_period: float | None = None, render_mode: str | None = None,
                 leso_gains=None, base_gains=None, residual_scale: float | None = None,
                 **overrides):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; allowed: "
                             f"{[None] + self.metadata['render_modes']}")
        self._s = s = EnvSetup(task, action_mode, control_period, leso_gains, overrides,
                               base_gains, residual_scale)
        self.task = s.task
        self.action_mode = action_mode
        self.control_period = s.control_period
        self.max_episode_steps = s.max_steps
        self.action_space = s.action_space
        self.observation_space = s.observation_space
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / s.control_period))}
        self._st: BatchState | None = None
        self._dt = float(s.task.config.dt)
        self._F, self._I, v = pack(s)
        self._out = v["out"]  # layout O_* of env.layout
        self._out0 = v["out"][0]
        self._obs = np.zeros((1, s.obs_dim), dtype=np.float32)
        self._obs0 = self._obs[0]
        self._rows = v["rows"]
        self._views = v
        self._gust_seed = 0
        self._history: list[np.ndarray] = []

    # --- spec: the episode length follows the horizon ---------------------------------------
    @property
    def spec(self):
        return self.__dict__.get("_spec")

    @spec.setter
    def spec(self, value) -> None:
        # gym.make assigns the registered spec after construction; keep its max_episode_steps
        # truthful (the registration has none: the env truncates at its own horizon)
        if value is not None and value.max_episode_steps != self.max_episode_steps:
            value = dataclasses.replace(value, max_episode_steps=self.max_episode_steps)
        self.__dict__["_spec"] = value

    # --- gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        s = self._s
        drawn = int(self.np_random.integers(0, SEED_HIGH))
        self._gust_seed = gs = s.seed_from_options(drawn, options)
        # the state of Simulator.reset_batch, with the arrays reused and the (read-only) cached
        # gust table viewed rather than copied
        st = self._st
        if st is None:  # views into the packed arrays of _pack()
            v = self._views
            self._st = st = BatchState(x=v["x"], uh=v["uh"], acc=v["acc"], k=v["k"],
                                       status=v["status"], gains=v["gains"], gidx=v["gidx"],
                                       gust=None, noise=None, plant=None)
        st.x[:] = 0.0
        st.uh[:] = 0.0
        st.acc[:] = 0.0
        st.k[:] = 0
        st.status[:] = kernel.RUNNING
        st.gains[0] = s.g0_kernel
        st.gust = s.sim.gust_for(gs)[None]
        st.noise = s.sim.noise_for(gs)[None]  # docs/model.md #30 (off: a row never read)
        st.plant = s.sim.plant_for(gs)[None]  # docs/model.md #32 (off: a row never read)
        self._out[:] = 0.0
        self._observe()
        if self.render_mode is not None:
            self._history = [self._record()]
        return self._obs0.copy(), {"t": 0.0, "gust_seed": gs}

    def step(self, action):
        st = self._st
        if st is None:
            raise RuntimeError("call reset() before step()")
        s = self._s
        # float32 (the action space's dtype) goes to the kernel as is: it widens exactly
        a = action if type(action) is np.ndarray and action.dtype == np.float32 \
            else np.asarray(action, dtype=np.float64)
        if a.shape != s.ashape:
            raise ValueError(f"action must have shape ({s.adim},) (action_mode="
                             f"{self.action_mode!r}), got shape {a.shape}: {action!r}")
        a = a.reshape(1, s.adim)
        code = step_packed(a, self._F, self._I, s.sim.ref, st.gust, st.noise, st.plant,
                           self._obs)
        if code >= 0:
            s.raise_bad_action(a, self._rows, code)
        if code == STEP_NOT_RUNNING:
            raise RuntimeError("the episode has ended; call reset()")
        out = self._out0
        run = out[O_ITSE: O_ME + 3].copy()  # one fresh array per step, never shared
        info = {"t": float(st.k[0]) * self._dt, "itse": run[:3], "me": run[O_ME - O_ITSE:],
                "cost": float(out[O_COST]), "gust_seed": self._gust_seed}
        terminated = code == STEP_DIVERGED
        truncated = code == STEP_HORIZON
        if code != STEP_RUNNING:
            info.update(s.final_info(st.acc[0], int(st.status[0])))
        if self.render_mode is not None:
            self._history.append(self._record())
        return self._obs0.copy(), float(out[O_REWARD]), terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return render_history(np.array(self._history) if self._history else np.zeros((0, 10)),
                              self._s.horizon)

    def close(self):
        self._history = []

    # --- internals ----------------------------------------------------------------------------
    def _observe(self) -> None:
        s, st = self._s, self._st
        observe(tuple(st.batch(s.sim.ref, s.sim.cfg, s.icfg)), self._rows, s.r0, s.lohi, s.par,
                self._obs, self._out)

    def _record(self) -> np.ndarray:
        st, s = self._st, self._s
        k = int(st.k[0])
        row = np.empty(10)  # the layout plots.render_history reads: t, angle (3), r (3), u (3)
        row[0] = k * s.task.config.dt
        row[1:4] = st.x[0, kernel.X_ANGLE:kernel.X_ANGLE + 3]
        row[4:7] = s.r0[k, :, R0_R]
        row[7:10] = st.acc[0, kernel.A_UPREV:kernel.A_UPREV + 3] if k > 0 else 0.0
        return row
