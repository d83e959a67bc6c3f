"""The single Gymnasium env ``QuadAttitude-v0``: one episode of a task's compiled loop."""
from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np

from .. import kernel as K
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
    nonlinear rigid-body rotation of eq. (2), the gust torques of eq. (3)-(7), a linear extended
    state observer (LESO, eq. 12-15) per channel and, in ``gains`` mode, the NFTSMC law of
    eq. (25)-(29). The env drives the task's compiled kernel (RK4 at ``dt`` = 1 ms by default);
    one env step is one control period (10 ms by default) of that kernel. The problem is the
    task's: ``paper-step`` (Case 1, steps of [1, -1, 0.5] rad, cost = ITSE of all three
    channels) or ``paper-cosine`` (Case 3, eq. (52) on roll, gust x10, cost = roll ITSE).

    Three action modes:

    * ``gains`` (default): the agent outputs the 12 NFTSMC-LESO gains, normalised to [-1, 1].
      A constant action is a fixed tuning (its return is minus ``task.evaluate`` of those gains);
      a state-dependent policy is gain scheduling.
    * ``torque``: the agent outputs the three body torques, normalised to the torque limits; the
      LESO still runs (bandwidths ``leso_gains``, default: Table 2's w_o) so its estimates can be
      observed. The NFTSMC law is not used.
    * ``residual``: the torque is the continuous NFTSMC-LESO law with fixed ``base_gains``
      (default: ``quad_att_env.tuned.RESIDUAL_BASE``, CMA-ES-tuned on torque-limited Case 1)
      plus the agent's correction, a fraction ``residual_scale`` of the torque limits, the sum
      clamped to the limits (kernel ``MODE_RESIDUAL``). A zero action is the base controller
      exactly: its return is minus ``task.evaluate(base_gains)`` for the same gust, to the last
      bit. The question "can a learned policy beat the tuned controller?" asked fairly.

    ## Action Space

    ``gains``: ``Box(-1, 1, (12,), float32)``, mapped onto the task's documented gain bounds by
    ``task.space.from_symmetric`` (geometric where the bounds span >= 2 decades) and held for
    one control period. Per channel c in (phi, theta, psi), indices 4c..4c+3:

    | Num    | Action      | Bounds (a = -1 .. +1)    | Scale | Unit          |
    |--------|-------------|--------------------------|-------|---------------|
    | 4c + 0 | w_o (LESO)  | 10 .. 2000               | log   | rad/s         |
    | 4c + 1 | beta        | 1e-3 .. 1                | log   | s^gamma       |
    | 4c + 2 | k1          | 1 .. 2000                | log   | 1/s           |
    | 4c + 3 | k2          | 1 .. 2000                | log   | rad^(1-p)/s   |

    (other controllers set with ``controller=`` use their own layout; see ``task.space``.)

    ``torque``: ``Box(-1, 1, (3,), float32)``; torque_c = a_c * limit_c, held for one control
    period. The limits are the task's; a task without limits (the default, as printed) gets the
    assumed limits ``params.PAPER_PARAMS.paper_torque_limit`` (docs/model.md #7),
    applied as the task's own actuator limits (also to the kernel's clipping).

    ``residual``: ``Box(-1, 1, (3,), float32)``; the held correction is
    ``a_c * residual_scale * limit_c`` (default scale 0.25), the applied torque
    ``clamp(u_law,c(t) + a_c * residual_scale * limit_c, +-limit_c)`` at every RK4 stage, the law
    continuous as in ``task.evaluate``. Limits as in torque mode (assumed when the task
    has none).

    ## Observation Space

    ``Box(13,) float32`` (``residual``: ``Box(16,)``). Per channel c (roll, pitch, yaw), indices
    4c..4c+3, then time, then (residual mode only) the base law's torque:

    | Num    | Observation                         | Bound +-    | Bound +-, rank | Unit    |
    |--------|-------------------------------------|-------------|----------------|---------|
    | 4c + 0 | tracking error e = r - angle        | E + Edot dt | 100 + r_b      | rad     |
    | 4c + 1 | estimated error rate r_dot - x2_hat | 2 Edot      | 1e4 + rd_b     | rad/s   |
    | 4c + 2 | LESO disturbance estimate x3_hat    | 1e6         | 1e6            | rad/s^2 |
    | 4c + 3 | reference r                         | r_b         | r_b            | rad     |
    | 12     | normalised time t / T               | [0, 1]      | [0, 1]         | -       |
    | 13 + c | residual only: u_law,c(t_k) / lim_c | 1 + scale   | 1 + scale      | -       |

    E, Edot: the loss-of-control bounds (``error_bound`` = pi/2 rad, ``error_rate_bound`` =
    500 rad/s): a running episode has |e| <= E, and the step that loses control adds about
    Edot dt (0.5 rad at dt = 1 ms); the rate observed is the LESO's estimate, given 2x room.
    r_b = max(1, max abs r of the channel in the task's reference table), rd_b = max abs r_dot;
    scale = ``residual_scale``. Values are clipped to
    the bounds (only the step that ends an episode can reach them) and NaN is reported as 0.
    Time is observed because ITSE weights the error by t: without it the reward is not
    stationary and the problem is not Markov. The residual policy also sees what the base law
    asks for at the step start (eq. 25-29 on the LESO state, the kernel's own law), over the
    limit: within +-1 the law is unsaturated; clipped at +-(1 + residual_scale), beyond which
    no residual can bring the sum back inside the limit (the saturation margin).

    ## Rewards

    Minus the task-weighted ITSE accrued over the step, ``-(w . (ITSE(t_k+1) - ITSE(t_k)))``,
    integrated online by the kernel with RK4's own quadrature. The undiscounted return of an
    episode is minus its task cost (``-task.evaluate`` for a constant ``gains`` action or a zero
    ``residual`` action and the same gust seed), failures included (``failure`` rule,
    :mod:`quad_att_env.metrics`, docs/model.md #26): each reward is nudged by at most a few
    ulps so that the float64 running sum in step order (``ret += r``) is exactly
    ``-info["episode_cost"]``. The terminating step's reward is ``-(final cost - cost so far)``:

    * ``failure="bounded"`` (the default): losing control at t adds the ITSE the errors would
      have accrued at their bounds until T, ``sum_c w_c E_c^2 (T^2 - t^2) / 2``, so the return
      is ``-(ITSE(t) + sum_c w_c E_c^2 (T^2 - t^2) / 2)``, >= -C_max = -sum_c w_c E_c^2 T^2 / 2
      (-370.1 on paper-step, -123.4 on paper-cosine), and earlier losses return less. The
      numerical guard returns -C_max.
    * ``failure="rank"`` (on request): no loss rule; divergence returns
      ``-1e9 * (2 - t_div / T)``.

    Magnitudes (bounded rule, 20 seeds, default 10 s): paper-step, Table 2's gains 7e-3
    unlimited and 4.1 (median) under ``torque_limit="paper"``; torque mode at zero or random
    torque loses control after ~1.2-1.3 s and returns ~-366; non-terminal step rewards are
    1e-8 .. 5e-2. paper-cosine: Table 2's gains 2e-3; torque mode loses yaw to the x10 gust
    within 0.4 s (-123). For learning, scale the reward (e.g.
    ``gymnasium.wrappers.TransformReward(env, lambda r: r / 370.1)`` puts returns in [-1, 0])
    and normalise observations (SB3 ``VecNormalize``); SB3 on the native vector env:
    :mod:`quad_att_env.env.sb3`; worked example: ``python -m experiments.rl_demo``.

    ``info`` of every step: ``t`` [s], ``itse`` (3,) running per-channel ITSE, ``me`` (3,)
    running max abs e [rad], ``cost`` (running weighted ITSE), ``gust_seed``. The last step's
    ``info`` adds the episode's full metric set ``metrics`` (per channel: itse, rmse, me,
    mean_e, mae, robustness, max_abs_u, tv_u; :func:`metrics.from_accumulators`),
    ``episode_cost`` (the task cost, failure price included), ``diverged`` (numerical guard),
    ``lost_control`` (loss-of-control rule) and ``t_end``.

    ## Starting State

    Zero attitude, rates and observer state at t = 0. The gust realisation is drawn per episode:
    its seed comes from ``self.np_random`` (``integers(0, 2**31 - 1)``, drawn at every reset),
    unless ``options={"scenario": i}`` selects ``task.seeds[i]`` of the task's gust bank or
    ``options={"gust_seed": s}`` gives one. ``reset(seed=...)`` seeds ``self.np_random``: the
    same seed gives the same episode bit for bit.

    ## Episode End

    * Termination: loss of control, some channel's |e| beyond E = pi/2 rad or |e_dot|
      beyond Edot = 500 rad/s (checked at every 1 ms kernel step, zero-weight channels
      included: beyond pi/2 the attitude model itself no longer holds); or the numerical guard
      (an angle beyond +-100 rad, a rate beyond +-1e4 rad/s, a non-finite state). With
      ``failure="rank"``: the guard only. Either with the failure return above.
    * Truncation: the task horizon T (10 s by default), i.e. ``ceil(T / control_period)``
      steps (1000 by default). The env truncates itself; the registration sets no fixed
      ``max_episode_steps``, and ``env.spec.max_episode_steps`` reports this env's own episode
      length, whatever ``horizon`` and ``control_period`` were given to ``gym.make``.

    ## Arguments

    ```python
    gym.make("QuadAttitude-v0", task="paper-step", action_mode="gains", control_period=0.01,
             render_mode=None, leso_gains=None, base_gains=None, residual_scale=None,
             **overrides)
    ```

    * ``task``: ``"paper-step"``, ``"paper-cosine"`` or a :class:`~quad_att_env.tasks.Task`.
    * ``action_mode``: ``"gains"``, ``"torque"`` or ``"residual"``.
    * ``control_period``: seconds per env step, a whole multiple of the task's ``dt`` (else
      ``ValueError``). With a task name it is also the task's ``control_period`` (the hold of
      ``control="sampled"``).
    * ``render_mode``: ``None`` or ``"rgb_array"`` (attitude and torque traces, matplotlib Agg).
    * ``leso_gains``: torque mode only, 1 or 3 LESO bandwidths w_o [rad/s].
    * ``base_gains``: residual mode only, the base law's gain vector (the task's controller
      layout, within its documented bounds); default ``tuned.residual_base_gains()``
      (NFTSMC-LESO; other controllers need explicit gains).
    * ``residual_scale``: residual mode only, in (0, 2]: the fraction of the torque limits an
      action of +-1 adds (default 0.25). Residual mode needs ``control="continuous"``.
    * ``**overrides``: task overrides, i.e. any ``SimConfig`` field (``gust``, ``amplitude``,
      ``torque_limit``, ``reference``, ``horizon``, ``dt``, ``integrator``, ``control``,
      ``controller``, ``inertia_scale``, ``failure``, ``error_bound``, ``error_rate_bound``,
      ...) and ``seed``/``seeds``/``weights``. Unknown names raise ``TypeError``.
      ``failure="bounded"`` is the default; ``failure="rank"`` gives the earlier rule.

    ## Version History

    * v0 (quad-att-env 0.2): the one registered version. Loss-of-control termination
      (|e| > pi/2 rad or |e_dot| > 500 rad/s) and the bounded ITSE failure return; observation
      bounds follow the loss bounds; ``info["lost_control"]``; ``action_mode="residual"``;
      returns summed exactly. The rule of the first release (1e9 divergence penalty, no loss
      rule, observation bounds of the guard) is ``gym.make("QuadAttitude-v0",
      failure="rank")``, with ``make_task(..., failure="rank")`` as its tuning objective. (The
      development id ``QuadAttitude-v1`` of the bounded rule is gone: while it was registered,
      Gymnasium warned at every ``gym.make("QuadAttitude-v0")`` that v0 was out of date.)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, task: str | Task = "paper-step", action_mode: str = "gains",
                 control_period: float = 0.01, render_mode: str | None = None,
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
                                       gust=None)
        st.x[:] = 0.0
        st.uh[:] = 0.0
        st.acc[:] = 0.0
        st.k[:] = 0
        st.status[:] = K.RUNNING
        st.gains[0] = s.g0_kernel
        st.gust = s.sim.gust_for(gs)[None]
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
        code = step_packed(a, self._F, self._I, s.sim.ref, st.gust, self._obs)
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
        observe(st.x, st.acc, st.k, st.status, self._rows, s.r0, s.lohi, s.par, self._obs,
                self._out, st.gains, s.sim.cfg, s.icfg)

    def _record(self) -> np.ndarray:
        st, s = self._st, self._s
        k = int(st.k[0])
        row = np.empty(10)  # the layout plots.render_history reads: t, angle (3), r (3), u (3)
        row[0] = k * s.task.config.dt
        row[1:4] = st.x[0, K.X_ANGLE:K.X_ANGLE + 3]
        row[4:7] = s.r0[k, :, R0_R]
        row[7:10] = st.acc[0, K.A_UPREV:K.A_UPREV + 3] if k > 0 else 0.0
        return row
