"""Gymnasium environments over the compiled closed loop: gain scheduling or direct torque control.

:class:`QuadAttitudeEnv` is one episode of a :class:`~quad_att_env.tasks.Task`;
:class:`QuadAttitudeVectorEnv` steps N of them in one kernel call. Neither re-implements any
dynamics: both drive the task's :class:`~quad_att_env.sim.Simulator` state with the same
compiled kernel as ``task.evaluate``, so a constant ``gains`` action returns exactly minus the
task cost of that gain vector for the episode's gust seed.
"""
from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba import njit

from . import kernel as K
from . import metrics as M
from .params import CHANNELS
from .sim import BatchState, _check_seed
from .tasks import TASKS, Task, make_task

ACTION_MODES = ("gains", "torque")
OBS_QUANTITIES = ("e", "e_dot", "f_hat", "r")
OBS_NAMES = tuple(f"{q}_{ch}" for ch in CHANNELS for q in OBS_QUANTITIES) + ("t_norm",)
OBS_DIM = len(OBS_NAMES)
F_HAT_MAX = 1e6  # rad/s^2, observation bound of the LESO disturbance estimate x3_hat
SEED_HIGH = 2 ** 31 - 1  # gust seeds are drawn from [0, SEED_HIGH)


# --------------------------------------------------------------------------------------------
# configuration shared by the single and the vector env
# --------------------------------------------------------------------------------------------
class _Setup:
    """Task, kernel arrays, spaces and the action mapping, built once per env."""

    def __init__(self, task, action_mode, control_period, leso_gains, overrides):
        if action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {action_mode!r}; "
                             f"allowed: {list(ACTION_MODES)}")
        if not (isinstance(control_period, (int, float)) and not isinstance(control_period, bool)
                and math.isfinite(control_period) and control_period > 0):
            raise ValueError(f"control_period must be a finite number > 0 s, "
                             f"got {control_period!r}")
        task = _resolve_task(task, overrides, action_mode, control_period)
        cfg = task.config
        hold = round(control_period / cfg.dt)
        if hold < 1 or abs(hold * cfg.dt - control_period) > 1e-9 * control_period:
            raise ValueError(f"control_period = {control_period!r} s must be a whole multiple of "
                             f"the task step dt = {cfg.dt!r} s")
        self.task = task
        self.sim = sim = task.simulator
        self.action_mode = action_mode
        self.control_period = float(control_period)
        self.hold = int(hold)
        self.n = cfg.n_steps
        self.horizon = float(cfg.horizon)
        self.max_steps = -(-self.n // self.hold)  # a shorter last period if hold does not divide n
        self.weights = np.array(task.weights, dtype=float)
        self.penalty = float(task.penalty)
        self.layout = sim.layout
        self.space = task.space
        self.pc = sim.layout.per_channel

        # the kernel's gains before the first action (and the LESO bandwidths in torque mode)
        g0 = task.paper_gains().reshape(3, self.pc).copy()
        if leso_gains is not None:
            if action_mode != "torque":
                raise ValueError("leso_gains applies to action_mode='torque' only (in 'gains' "
                                 "mode the action sets w_o)")
            wo = np.broadcast_to(np.asarray(leso_gains, dtype=float), (3,)) \
                if np.ndim(leso_gains) == 0 else np.asarray(leso_gains, dtype=float)
            lo, hi = self.space.lower[0], self.space.upper[0]
            if wo.shape != (3,) or not np.all(np.isfinite(wo)) or np.any(wo < lo) \
                    or np.any(wo > hi):
                raise ValueError(f"leso_gains must be 1 or 3 observer bandwidths w_o in "
                                 f"[{lo}, {hi}] rad/s, got {leso_gains!r}")
            g0[:, 0] = wo
        self.g0 = g0.reshape(-1)
        self.g0_kernel = self.layout.to_kernel(self.g0[None, :])[0]

        if action_mode == "gains":
            self.action_space = spaces.Box(-1.0, 1.0, (self.space.dim,), dtype=np.float32)
            self.icfg = sim.icfg
            self.torque_limit = cfg.torque_limits()
        else:
            self.action_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
            self.icfg = sim.icfg_torque
            self.torque_limit = cfg.torque_limits()
            assert np.all(np.isfinite(self.torque_limit))
        self.adim = self.action_space.shape[0]
        self.ashape = (self.adim,)
        self.torque_mode = action_mode == "torque"
        amap = np.zeros((4, max(self.adim, self.space.dim)))
        amap[0, : self.space.dim] = self.space.lower
        amap[1, : self.space.dim] = self.space.upper
        amap[2, : self.space.dim] = self.space.log
        if self.torque_mode:
            amap[3, :3] = self.torque_limit
        self.amap = amap
        self.par = np.array([1.0 / self.n, self.penalty, self.horizon, *self.weights])

        # reference at every control instant: step start (right limit), t_N as the left limit
        ref = sim.ref
        r0 = np.empty((self.n + 1, 3, 2))
        r0[: self.n] = ref[:, 0, :, 0:2]
        r0[self.n] = ref[self.n - 1, 2, :, 0:2]
        self.r0 = r0
        r_max = np.maximum(np.abs(ref[..., 0]).max(axis=(0, 1)), 1.0)
        rd_max = np.abs(ref[..., 1]).max(axis=(0, 1))
        hi = np.empty(OBS_DIM)
        for c in range(3):
            hi[4 * c: 4 * c + 4] = (M.ANGLE_MAX + r_max[c], M.RATE_MAX + rd_max[c], F_HAT_MAX,
                                    r_max[c])
        hi[12] = 1.0
        lo = -hi
        lo[12] = 0.0
        # declared in float32; clipping uses the float32 values so obs always lie inside
        self.observation_space = spaces.Box(lo.astype(np.float32), hi.astype(np.float32),
                                            dtype=np.float32)
        self.lohi = np.stack([self.observation_space.low,
                              self.observation_space.high]).astype(float)

    # --- actions ------------------------------------------------------------------------------
    def apply_actions(self, st: BatchState, a: np.ndarray, rows: np.ndarray) -> None:
        """Check actions (B', adim) and write them (gains or held torques) into ``rows``."""
        bad = _write_actions(a, rows, self.torque_mode, self.amap, st.gains, st.uh)
        if bad >= 0:
            self.raise_bad_action(a, rows, bad)

    def raise_bad_action(self, a: np.ndarray, rows: np.ndarray, bad: int):
        i, j = divmod(int(bad), self.adim)
        where = f"action[{j}]" if a.shape[0] == 1 else f"action[{i}, {j}] (env {rows[i]})"
        raise ValueError(f"{where} = {float(a[i, j])!r} is outside the action space [-1, 1] "
                         f"(action_mode={self.action_mode!r}, {self.adim} components; values "
                         f"must be finite); action = {a[i].tolist()!r}")

    def seed_from_options(self, drawn: int, options) -> int:
        if options is None:
            return drawn
        if not isinstance(options, dict):
            raise ValueError(f"options must be a dict or None, got {options!r}")
        bad = sorted(set(options) - {"scenario", "gust_seed"})
        if bad:
            raise ValueError(f"unknown reset option(s) {bad}; allowed: ['gust_seed', 'scenario']")
        if "scenario" in options and "gust_seed" in options:
            raise ValueError("give options 'scenario' or 'gust_seed', not both")
        if "scenario" in options:
            i = options["scenario"]
            nb = len(self.task.seeds)
            if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)) \
                    or not 0 <= i < nb:
                raise ValueError(f"options['scenario'] must be an integer in [0, {nb - 1}] "
                                 f"(the task's gust bank {self.task.seeds}), got {i!r}")
            return self.task.seeds[int(i)]
        if "gust_seed" in options:
            return _check_seed(options["gust_seed"])
        return drawn

    def final_info(self, acc_row: np.ndarray, status: int) -> dict:
        with np.errstate(all="ignore"):
            mets = M.from_accumulators(acc_row[None, :])
            cost = float(M.cost(acc_row[None, :], np.array([status]), self.weights,
                                self.horizon)[0])
        return {"metrics": {ch: {k: float(v[0]) for k, v in mets[ch].items()} for ch in CHANNELS},
                "episode_cost": cost, "diverged": bool(status == K.DIVERGED),
                "t_end": float(acc_row[K.A_TDIV])}


def _resolve_task(task, overrides: dict, action_mode: str, control_period: float) -> Task:
    if isinstance(task, Task):
        if overrides:
            task = task.with_(**overrides)
    elif isinstance(task, str):  # make_task refuses unknown names
        # also the hold of control="sampled"
        task = make_task(task, **{**overrides, "control_period": control_period})
    else:
        raise ValueError(f"task must be a task name {sorted(TASKS)} or a Task, got {task!r}")
    if action_mode == "torque":
        lim = task.config.torque_limits()
        if not np.all(np.isfinite(lim)):
            # READING #7: unlimited tasks get the Table-1-derived limits in torque mode
            paper = task.config.params.paper_torque_limit
            task = task.with_(torque_limit=tuple(np.where(np.isfinite(lim), lim, paper)))
    return task


@njit(cache=True, nogil=True)
def _write_actions(a, rows, torque_mode, amap, gains, uh):
    """Check actions (B', d) against [-1, 1] and write them into the kernel state of rows.

    ``amap`` rows: lower, upper, log flag (gains mode), torque limits (torque mode, first 3).
    Returns -1, or the flat index of the first value outside [-1, 1] (NaN and inf included),
    in which case nothing is written. The gain map is ``Space.from_symmetric``'s formula.
    """
    nb, d = a.shape
    for i in range(nb):
        for j in range(d):
            v = a[i, j]
            if not (v >= -1.0 and v <= 1.0):
                return i * d + j
    pc = d // 3
    for i in range(nb):
        b = rows[i]
        if torque_mode:
            for c in range(3):
                uh[b, c] = a[i, c] * amap[3, c]
        else:
            for j in range(d):
                lower = amap[0, j]
                upper = amap[1, j]
                u = (a[i, j] + 1.0) / 2.0
                u = min(max(u, 0.0), 1.0)
                if amap[2, j] > 0.0:
                    v = lower * (upper / lower) ** u
                else:
                    v = lower + u * (upper - lower)
                gains[b, j // pc, j % pc] = min(max(v, lower), upper)
    return -1


@njit(cache=True, nogil=True)
def _observe(x, acc, k, status, rows, r0, lohi, par, obs, out):
    """Observations (float32) and, in ``out`` (B, 8), reward, running weighted ITSE, ITSE (3)
    and max|e| (3) of the given rows. ``par`` = (1/N, penalty, T, w_roll, w_pitch, w_yaw).
    No dynamics here: everything is read off the kernel's state and accumulators."""
    inv_n = par[0]
    penalty = par[1]
    horizon = par[2]
    for i in range(rows.shape[0]):
        b = rows[i]
        kb = k[b]
        for c in range(3):
            r = r0[kb, c, 0]
            v0 = r - x[b, c]
            v1 = r0[kb, c, 1] - x[b, 7 + 3 * c]
            v2 = x[b, 8 + 3 * c]
            for j in range(4):
                v = v0 if j == 0 else (v1 if j == 1 else (v2 if j == 2 else r))
                o = 4 * c + j
                if v != v:  # NaN only on a diverged step: report 0
                    v = 0.0
                elif v < lohi[0, o]:
                    v = lohi[0, o]
                elif v > lohi[1, o]:
                    v = lohi[1, o]
                obs[b, o] = v
            out[b, 2 + c] = acc[b, 12 * c]  # ITSE
            out[b, 5 + c] = acc[b, 12 * c + 9]  # max |e|
        obs[b, 12] = kb * inv_n
        cnow = par[3] * acc[b, 0] + par[4] * acc[b, 12] + par[5] * acc[b, 24]
        if status[b] == 2:  # DIVERGED: the return becomes -penalty * (2 - t_div / T)
            out[b, 0] = -(penalty * (2.0 - acc[b, 3 * 12 + 3] / horizon) - out[b, 1])
        else:
            out[b, 0] = -(cnow - out[b, 1])
        out[b, 1] = cnow


@njit(cache=True, nogil=True)
def _step_single(a, rows, torque_mode, amap, x, uh, acc, k, status, gains, nsteps, ref, gust,
                 gidx, cfg, icfg, r0, lohi, par, obs, out):
    """One env step of row 0 in one call: actions, the task's kernel, observation.

    Returns -1 (running), -2 (horizon reached), -3 (diverged), -4 (not running: no step), or the
    index of the first invalid action value (nothing done).
    """
    if status[0] != 0:
        return -4
    bad = _write_actions(a, rows, torque_mode, amap, gains, uh)
    if bad >= 0:
        return bad
    K.advance_serial(x, uh, acc, k, status, gains, nsteps, ref, gust, gidx, cfg, icfg)
    _observe(x, acc, k, status, rows, r0, lohi, par, obs, out)
    return -1 - status[0]


assert (K.NA, K.A_ITSE, K.A_ME, K.A_TDIV, K.DIVERGED) == (12, 0, 9, 39, 2)  # _observe's indices


# The single env's state and constants live in one float and one int array, so that one env
# step is one compiled call of 6 arguments: numba's per-argument dispatch costs ~60 ns, which
# matters at ~8 us per step. _pack() below lays them out; _step_packed() takes views of them.
_F_PARTS = ("amap", "cfg", "r0", "lohi", "par", "x", "uh", "acc", "gains", "out")
_I_PARTS = ("rows", "k", "status", "gidx", "icfg")
_I_META = 2 * len(_F_PARTS) + 2 * len(_I_PARTS)  # (offset, size) pairs, then scalars


@njit(cache=True, nogil=True)
def _step_packed(a, F, I, ref, gust, obs):
    """:func:`_step_single` on the views of :func:`_pack`'s arrays (``a`` is (1, d))."""
    o = I[: _I_META]
    m = I[_I_META:]  # torque_mode, hold, amap width, n + 1
    d = m[2]
    amap = F[o[0]: o[0] + o[1]].reshape(4, d)
    cfg = F[o[2]: o[2] + o[3]]
    r0 = F[o[4]: o[4] + o[5]].reshape(m[3], 3, 2)
    lohi = F[o[6]: o[6] + o[7]].reshape(2, OBS_DIM)
    par = F[o[8]: o[8] + o[9]]
    x = F[o[10]: o[10] + o[11]].reshape(1, K.NX)
    uh = F[o[12]: o[12] + o[13]].reshape(1, 3)
    acc = F[o[14]: o[14] + o[15]].reshape(1, K.NACC)
    gains = F[o[16]: o[16] + o[17]].reshape(1, 3, 4)
    out = F[o[18]: o[18] + o[19]].reshape(1, 8)
    rows = I[o[20]: o[20] + o[21]]
    k = I[o[22]: o[22] + o[23]]
    status = I[o[24]: o[24] + o[25]]
    gidx = I[o[26]: o[26] + o[27]]
    icfg = I[o[28]: o[28] + o[29]]
    return _step_single(a, rows, m[0] == 1, amap, x, uh, acc, k, status, gains, m[1], ref, gust,
                        gidx, cfg, icfg, r0, lohi, par, obs, out)


def _pack(s: "_Setup"):
    """(F, I, views): one float and one int array holding a single env's state and constants."""
    f_init = {"amap": s.amap, "cfg": s.sim.cfg, "r0": s.r0, "lohi": s.lohi, "par": s.par,
              "x": np.zeros((1, K.NX)), "uh": np.zeros((1, 3)), "acc": np.zeros((1, K.NACC)),
              "gains": s.g0_kernel[None].copy(), "out": np.zeros((1, 8))}
    i_init = {"rows": np.zeros(1, np.int64), "k": np.zeros(1, np.int64),
              "status": np.zeros(1, np.int64), "gidx": np.zeros(1, np.int64), "icfg": s.icfg}
    meta: list[int] = []
    views: dict[str, np.ndarray] = {}

    def lay_out(buf, parts, init, off):
        for p in parts:
            arr = np.asarray(init[p], dtype=buf.dtype)
            views[p] = buf[off: off + arr.size].reshape(arr.shape)
            views[p][...] = arr
            meta.extend((off, arr.size))
            off += arr.size

    F = np.empty(sum(f_init[p].size for p in _F_PARTS))
    lay_out(F, _F_PARTS, f_init, 0)
    I = np.empty(_I_META + 4 + sum(i_init[p].size for p in _I_PARTS), dtype=np.int64)
    lay_out(I, _I_PARTS, i_init, _I_META + 4)
    I[: _I_META] = meta
    I[_I_META: _I_META + 4] = (int(s.torque_mode), s.hold, s.amap.shape[1], s.r0.shape[0])
    return F, I, views


# --------------------------------------------------------------------------------------------
# the single env
# --------------------------------------------------------------------------------------------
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

    Two action modes:

    * ``gains`` (default): the agent outputs the 12 NFTSMC-LESO gains, normalised to [-1, 1].
      A constant action is a fixed tuning (its return is minus ``task.evaluate`` of those gains);
      a state-dependent policy is gain scheduling.
    * ``torque``: the agent outputs the three body torques, normalised to the torque limits; the
      LESO still runs (bandwidths ``leso_gains``, default: Table 2's w_o) so its estimates can be
      observed. The NFTSMC law is not used.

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
    Table-1-derived limits ``params.paper_torque_limit`` = (1.884, 1.884, 0.302) N m (READING
    #7), applied as the task's own actuator limits (also to the kernel's clipping).

    ## Observation Space

    ``Box(13,) float32``. Per channel c (roll, pitch, yaw), indices 4c..4c+3, then time:

    | Num    | Observation                                   | Bound (+-)          | Unit     |
    |--------|-----------------------------------------------|---------------------|----------|
    | 4c + 0 | tracking error e = r - angle                  | 100 + r_b           | rad      |
    | 4c + 1 | estimated error rate r_dot - x2_hat           | 1e4 + max abs r_dot | rad/s    |
    | 4c + 2 | LESO disturbance estimate x3_hat              | 1e6                 | rad/s^2  |
    | 4c + 3 | reference r                                   | r_b                 | rad      |
    | 12     | normalised time t / T                         | [0, 1]              | -        |

    r_b = max(1, max abs r of the channel in the task's reference table). Values are clipped to
    the bounds (only a diverging state can reach them: angles beyond 100 rad or rates beyond
    1e4 rad/s end the episode) and NaN is reported as 0. Time is observed because ITSE weights
    the error by t: without it the reward is not stationary and the problem is not Markov.

    ## Rewards

    Minus the task-weighted ITSE accrued over the step, ``-(w . (ITSE(t_k+1) - ITSE(t_k)))``,
    integrated online by the kernel with RK4's own quadrature. The undiscounted return of an
    episode is therefore minus its task cost (exactly ``-task.evaluate`` for a constant
    ``gains`` action and the same gust seed). On divergence the terminating step's reward is
    ``-(PENALTY * (2 - t_div / T) - cost so far)``, so the return is the task's finite penalty
    ``-1e9 * (2 - t_div / T)``.

    ``info`` of every step: ``t`` [s], ``itse`` (3,) running per-channel ITSE, ``me`` (3,)
    running max abs e [rad], ``cost`` (running weighted ITSE), ``gust_seed``. The last step's
    ``info`` adds the episode's full metric set ``metrics`` (per channel: itse, rmse, me,
    mean_e, mae, robustness, max_abs_u, tv_u; :func:`metrics.from_accumulators`),
    ``episode_cost`` (the task cost, penalty included), ``diverged`` and ``t_end``.

    ## Starting State

    Zero attitude, rates and observer state at t = 0. The gust realisation is drawn per episode:
    its seed comes from ``self.np_random`` (``integers(0, 2**31 - 1)``, drawn at every reset),
    unless ``options={"scenario": i}`` selects ``task.seeds[i]`` of the task's gust bank or
    ``options={"gust_seed": s}`` gives one. ``reset(seed=...)`` seeds ``self.np_random``: the
    same seed gives the same episode bit for bit.

    ## Episode End

    * Termination: divergence (an angle beyond +-100 rad, a rate beyond +-1e4 rad/s or a
      non-finite state), with the penalty return above.
    * Truncation: the task horizon T (10 s by default; ``ceil(T / control_period)`` steps, 1000
      by default). ``gym.make`` also applies a ``TimeLimit`` of 1000 steps (the defaults'
      horizon); with a longer episode pass ``max_episode_steps=env.unwrapped.max_episode_steps``.

    ## Arguments

    ```python
    gym.make("QuadAttitude-v0", task="paper-step", action_mode="gains", control_period=0.01,
             render_mode=None, leso_gains=None, **overrides)
    ```

    * ``task``: ``"paper-step"``, ``"paper-cosine"`` or a :class:`~quad_att_env.tasks.Task`.
    * ``action_mode``: ``"gains"`` or ``"torque"``.
    * ``control_period``: seconds per env step, a whole multiple of the task's ``dt`` (else
      ``ValueError``). With a task name it is also the task's ``control_period`` (the hold of
      ``control="sampled"``).
    * ``render_mode``: ``None`` or ``"rgb_array"`` (attitude and torque traces, matplotlib Agg).
    * ``leso_gains``: torque mode only, 1 or 3 LESO bandwidths w_o [rad/s].
    * ``**overrides``: task overrides, i.e. any ``SimConfig`` field (``gust``, ``amplitude``,
      ``torque_limit``, ``reference``, ``horizon``, ``dt``, ``integrator``, ``control``,
      ``controller``, ``inertia_scale``, ...) and ``seed``/``seeds``/``weights``. Unknown
      names raise ``TypeError``.

    ## Version History

    * v0: initial version (quad-att-env 0.1.0).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, task: str | Task = "paper-step", action_mode: str = "gains",
                 control_period: float = 0.01, render_mode: str | None = None,
                 leso_gains=None, **overrides):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; allowed: "
                             f"{[None] + self.metadata['render_modes']}")
        self._s = s = _Setup(task, action_mode, control_period, leso_gains, overrides)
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
        self._F, self._I, v = _pack(s)
        self._out = v["out"]  # reward, running cost, ITSE (3), max|e| (3)
        self._out0 = v["out"][0]
        self._obs = np.zeros((1, OBS_DIM), dtype=np.float32)
        self._obs0 = self._obs[0]
        self._rows = v["rows"]
        self._views = v
        self._gust_seed = 0
        self._history: list[np.ndarray] = []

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
        code = _step_packed(a, self._F, self._I, s.sim.ref, st.gust, self._obs)
        if code >= 0:
            s.raise_bad_action(a, self._rows, code)
        if code == -4:
            raise RuntimeError("the episode has ended; call reset()")
        out = self._out0
        run = out[2:8].copy()  # one fresh array per step, never shared between infos
        info = {"t": float(st.k[0]) * self._dt, "itse": run[:3], "me": run[3:],
                "cost": float(out[1]), "gust_seed": self._gust_seed}
        terminated = code == -3
        truncated = code == -2
        if code != -1:
            info.update(s.final_info(st.acc[0], int(st.status[0])))
        if self.render_mode is not None:
            self._history.append(self._record())
        return self._obs0.copy(), float(out[0]), terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return _draw(np.array(self._history) if self._history else np.zeros((0, 10)),
                     self._s.horizon)

    def close(self):
        self._history = []

    # --- internals ----------------------------------------------------------------------------
    def _observe(self) -> None:
        s, st = self._s, self._st
        _observe(st.x, st.acc, st.k, st.status, self._rows, s.r0, s.lohi, s.par, self._obs,
                 self._out)

    def _record(self) -> np.ndarray:
        st, s = self._st, self._s
        k = int(st.k[0])
        row = np.empty(10)
        row[0] = k * s.task.config.dt
        row[1:4] = st.x[0, 0:3]
        row[4:7] = s.r0[k, :, 0]
        row[7:10] = st.acc[0, K.A_UPREV:K.A_UPREV + 3] if k > 0 else 0.0
        return row


def _draw(hist: np.ndarray, horizon: float) -> np.ndarray:
    """Attitude (with reference) and torque traces as an (H, W, 3) uint8 image."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as e:  # pragma: no cover
        raise ImportError("rendering needs matplotlib: pip install matplotlib") from e
    fig = Figure(figsize=(6.4, 4.8), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    colors = ("tab:blue", "tab:orange", "tab:green")
    for c, (ch, col) in enumerate(zip(CHANNELS, colors)):
        if len(hist):
            ax1.plot(hist[:, 0], hist[:, 1 + c], color=col, label=ch)
            ax1.plot(hist[:, 0], hist[:, 4 + c], color=col, ls="--", lw=0.8)
            ax2.step(hist[:, 0], hist[:, 7 + c], where="post", color=col, label=ch)
    ax1.set_ylabel("angle [rad]")
    ax1.legend(loc="upper right", fontsize=7)
    ax2.set_ylabel("torque [N m]")
    ax2.set_xlabel("t [s]")
    ax2.set_xlim(0.0, horizon)
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


# --------------------------------------------------------------------------------------------
# the native vector env
# --------------------------------------------------------------------------------------------
class QuadAttitudeVectorEnv(VectorEnv):
    """N independent :class:`QuadAttitudeEnv` episodes advanced by one kernel call per step.

    Same arguments as :class:`QuadAttitudeEnv` plus ``num_envs`` and ``max_episode_steps``
    (``gym.make_vec`` passes the registered 1000; episodes are truncated at the earlier of it
    and the horizon, as ``gym.make``'s ``TimeLimit`` does for the single env). No rendering.

    Autoreset: Gymnasium's ``NEXT_STEP`` mode. An env that ended is reset by the following
    ``step`` call, which ignores its action and returns its first observation with reward 0,
    ``terminated = truncated = False``.

    Seeding: ``reset(seed=s)`` seeds sub-env i's generator with ``s + i`` (as ``SyncVectorEnv``
    does), ``reset(seed=[s_0, ..., s_N-1])`` with ``s_i``; each sub-env draws its gust seeds
    from its own generator exactly as a :class:`QuadAttitudeEnv` reset with that seed, so the
    vector env equals N single envs step for step. ``options`` takes ``scenario`` or
    ``gust_seed``, each one value for all envs or a sequence of N.

    ``infos``: ``t`` (N,), ``itse`` (N, 3), ``me`` (N, 3), ``cost`` (N,) every step; for the
    envs that ended: ``metrics`` {channel: {metric: (N,)}}, ``episode_cost``, ``diverged``,
    ``t_end``; for the envs that were reset: ``gust_seed``; each with its ``_key`` mask.

    Memory: each env holds its gust table (10 s at 1 ms: 720 kB, i.e. 740 MB for 1024 envs).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, task: str | Task = "paper-step",
                 action_mode: str = "gains", control_period: float = 0.01,
                 leso_gains=None, max_episode_steps: int | None = None,
                 render_mode: str | None = None, **overrides):
        if isinstance(num_envs, (bool, np.bool_)) or not isinstance(num_envs, (int, np.integer)) \
                or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError(f"QuadAttitudeVectorEnv does not render; render_mode must be None, "
                             f"got {render_mode!r}")
        self._s = s = _Setup(task, action_mode, control_period, leso_gains, overrides)
        if max_episode_steps is not None and (
                isinstance(max_episode_steps, bool) or
                not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be an integer >= 1 or None, got "
                             f"{max_episode_steps!r}")
        self.num_envs = n = int(num_envs)
        self.task = s.task
        self.action_mode = action_mode
        self.control_period = s.control_period
        self.max_episode_steps = s.max_steps if max_episode_steps is None \
            else min(int(max_episode_steps), s.max_steps)
        self.render_mode = None
        self.single_action_space = s.action_space
        self.single_observation_space = s.observation_space
        self.action_space = batch_space(s.action_space, n)
        self.observation_space = batch_space(s.observation_space, n)
        sim = s.sim
        self._st = BatchState(
            x=np.zeros((n, K.NX)), uh=np.zeros((n, 3)), acc=np.zeros((n, K.NACC)),
            k=np.zeros(n, dtype=np.int64), status=np.full(n, K.DONE, dtype=np.int64),
            gains=np.repeat(s.g0_kernel[None], n, axis=0), gidx=np.arange(n, dtype=np.int64),
            gust=np.zeros((n, s.n, 3, 3)))
        self._obs = np.zeros((n, OBS_DIM), dtype=np.float32)
        self._out = np.zeros((n, 8))  # reward, running cost, ITSE (3), max|e| (3)
        self._steps = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._gust_seeds = np.zeros(n, dtype=np.int64)
        self._rngs: list[np.random.Generator] | None = None
        self._all = np.arange(n, dtype=np.int64)
        self._sim = sim
        self._started = False

    # --- gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"reset(seed=...) takes an int or {n} seeds, got {seed!r}")
        if seed is not None:
            super().reset(seed=seeds[0])
        if self._rngs is None or seed is not None:
            rngs = self._rngs or [None] * n
            for i, sd in enumerate(seeds):
                if sd is not None or rngs[i] is None:
                    rngs[i], _ = seeding.np_random(sd)
            self._rngs = rngs
        per_env = self._split_options(options)
        self._reset_rows(self._all, per_env)
        self._autoreset[:] = False
        self._started = True
        infos = {"t": np.zeros(n), "_t": np.ones(n, dtype=bool),
                 "gust_seed": self._gust_seeds.copy(), "_gust_seed": np.ones(n, dtype=bool)}
        return self._obs.copy(), infos

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        s, st, n = self._s, self._st, self.num_envs
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (n, s.adim):
            raise ValueError(f"actions must have shape ({n}, {s.adim}) (action_mode="
                             f"{self.action_mode!r}), got shape {a.shape}")
        resetting = self._autoreset
        run = ~resetting
        any_reset = bool(resetting.any())
        rows = np.flatnonzero(run) if any_reset else self._all
        if rows.size:
            s.apply_actions(st, a[rows] if any_reset else a, rows)
            if any_reset:  # ended envs must not move (they are reset below)
                st.status[resetting] = K.DONE
            self._sim._run(st, s.hold, s.icfg, None)
            _observe(st.x, st.acc, st.k, st.status, rows, s.r0, s.lohi, s.par, self._obs,
                     self._out)
        self._steps[rows] += 1
        status = st.status
        terminated = run & (status == K.DIVERGED)
        truncated = run & ~terminated & ((status == K.DONE) |
                                         (self._steps >= self.max_episode_steps))
        ended = terminated | truncated
        if any_reset:  # envs that ended at the previous step start their next episode now
            rr = np.flatnonzero(resetting)
            self._reset_rows(rr, [None] * n)
        rewards = self._out[:, 0].copy()
        if any_reset:
            rewards[rr] = 0.0
        infos: dict[str, Any] = {
            "t": st.k * s.task.config.dt, "_t": np.ones(n, dtype=bool),
            "itse": self._out[:, 2:5].copy(), "_itse": np.ones(n, dtype=bool),
            "me": self._out[:, 5:8].copy(), "_me": np.ones(n, dtype=bool),
            "cost": self._out[:, 1].copy(), "_cost": np.ones(n, dtype=bool)}
        if any_reset:
            infos["gust_seed"] = np.where(resetting, self._gust_seeds, 0)
            infos["_gust_seed"] = resetting.copy()
        if ended.any():  # rows that ended now were not reset above: their accumulators stand
            with np.errstate(all="ignore"):
                mets = M.from_accumulators(st.acc)
                cost = M.cost(st.acc, status, s.weights, s.horizon)
            infos["metrics"] = {ch: {k: np.where(ended, v, 0.0) for k, v in mets[ch].items()}
                                for ch in CHANNELS}
            infos["_metrics"] = ended.copy()
            infos["episode_cost"] = np.where(ended, cost, 0.0)
            infos["_episode_cost"] = ended.copy()
            infos["diverged"] = terminated.copy()
            infos["_diverged"] = ended.copy()
            infos["t_end"] = np.where(ended, st.acc[:, K.A_TDIV], 0.0)
            infos["_t_end"] = ended.copy()
        self._autoreset = ended
        return self._obs.copy(), rewards, terminated, truncated, infos

    def close_extras(self, **kwargs):
        self._started = False

    # --- internals ----------------------------------------------------------------------------
    def _split_options(self, options) -> list:
        n = self.num_envs
        if options is None:
            return [None] * n
        if not isinstance(options, dict):
            raise ValueError(f"options must be a dict or None, got {options!r}")
        out = [dict() for _ in range(n)]
        for key, val in options.items():
            vals = [val] * n if np.ndim(val) == 0 else list(val)
            if len(vals) != n:
                raise ValueError(f"options[{key!r}] must be one value or {n} values, got {val!r}")
            for i in range(n):
                out[i][key] = vals[i]
        return out

    def _reset_rows(self, rows: np.ndarray, per_env: list) -> None:
        s, st = self._s, self._st
        for b in rows:
            drawn = int(self._rngs[b].integers(0, SEED_HIGH))
            gs = s.seed_from_options(drawn, per_env[b])
            self._gust_seeds[b] = gs
            st.gust[b] = self._sim.gust_for(gs)
        st.x[rows] = 0.0
        st.uh[rows] = 0.0
        st.acc[rows] = 0.0
        st.k[rows] = 0
        st.status[rows] = K.RUNNING
        st.gains[rows] = s.g0_kernel
        self._out[rows] = 0.0
        self._steps[rows] = 0
        _observe(st.x, st.acc, st.k, st.status, rows, s.r0, s.lohi, s.par, self._obs, self._out)
