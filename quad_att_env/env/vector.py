"""The native vector env of ``QuadAttitude-v0``: N episodes advanced by one kernel call per step."""
from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import crew, kernel, metrics
from ..params import CHANNELS
from ..sim import BatchState, n_chunks, threads_for
from ..tasks import Task
from .compiled import (
    check_actions,
    new_outputs,
    observe,
    step_chunks,
    step_outputs,
)
from .layout import NOUT, SEED_HIGH
from .setup import EnvSetup

#: chunks per thread of an env step (:func:`quad_att_env.sim.n_chunks`; 1024 envs on 2 threads:
#: 8 chunks of 128). The threads take them in turn inside one compiled job each
#: (:func:`~quad_att_env.env.compiled.step_chunks`), so that a thread slowed by the shared
#: machine takes fewer and the step waits for it about one chunk at most. Measured 2026-12-24
#: (2-core VM, 1024 envs, alternate pieces of 100 steps against the batch kernel, 187 pieces
#: each; env / batch, median and interquartile range): 1 chunk per thread 1.207x
#: (1.182-1.253), 2: 1.221x (1.196-1.296), 4: 1.202x (1.184-1.227), 8: 1.215x (1.187-1.245).
ENV_CHUNKS = 4
#: action dtypes the compiled step takes as they come (others, and non-contiguous arrays, are
#: converted to float64 first): float32, what policies emit, is read without a float64 copy
#: (its values convert exactly, so the envs' numbers do not depend on it)
_ACTION_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


class QuadAttitudeVectorEnv(VectorEnv):
    """N independent :class:`QuadAttitudeEnv` episodes advanced by one kernel call per step.

    Same arguments as :class:`QuadAttitudeEnv` plus ``num_envs`` and ``max_episode_steps``
    (none by default: episodes are truncated at the task horizon, or at the earlier of it and
    ``max_episode_steps`` when one is given). No rendering.

    Autoreset (``autoreset_mode``): Gymnasium's ``NEXT_STEP`` (default): an env that ended is
    reset by the following ``step`` call, which ignores its action and returns its first
    observation with reward 0, ``terminated = truncated = False``. ``SAME_STEP`` (what SB3
    expects, :mod:`quad_att_env.env.sb3`): an env that ends is reset within the same ``step``,
    which returns its first observation; the last one is in ``infos["final_obs"]`` (an object
    array, None for the envs that did not end) and that step's infos in
    ``infos["final_info"]``, as ``SyncVectorEnv(..., autoreset_mode=SAME_STEP)`` does.

    Seeding: ``reset(seed=s)`` seeds sub-env i's generator with ``s + i`` (as ``SyncVectorEnv``
    does), ``reset(seed=[s_0, ..., s_N-1])`` with ``s_i``; each sub-env draws its gust seeds
    from its own generator exactly as a :class:`QuadAttitudeEnv` reset with that seed, so the
    vector env equals N single envs step for step. ``options`` takes ``scenario`` or
    ``gust_seed``, each one value for all envs or a sequence of N.

    ``infos``: ``t`` (N,), ``itse`` (N, 3), ``me`` (N, 3), ``cost`` (N,) every step; for the
    envs that ended: ``metrics`` {channel: {metric: (N,)}}, ``episode_cost``, ``diverged``,
    ``lost_control``, ``t_end`` (``SAME_STEP``: inside ``final_info``, with the ended
    episode's ``gust_seed``); for the envs that were reset: ``gust_seed``; each with its
    ``_key`` mask.

    ``parallel``: how the kernel steps the envs: None (default) over the numba threads when
    there are several envs and threads, False on the calling thread (better with a few dozen
    envs, or beside a policy network in the same process on shared cores: the kernel's pool
    threads and torch's then compete for the same cores; ``quadatt bench --only rl`` measures
    both), True always over the threads. Results never depend on it.

    Cost (``quadatt bench --only env``, rows ``vector_env`` and ``vector_env_options``: per env
    step against the batch kernel's; ``vector_env_changing`` with every action value changing
    at every step): a step checks the actions at once, then the calling thread and the
    kernel's helper threads (:mod:`quad_att_env.crew`) each run one compiled job without the
    GIL, taking chunks of envs in turn (:data:`ENV_CHUNKS` per thread), each of which they
    write the actions of, advance, observe and fill the step's arrays of; in gains mode only
    the action values that changed since an env's gains were written are mapped (a held gain
    costs no power).

    Memory: each env holds its gust realization as the law's nodes (zoh, 10 s: 101 x 3 values,
    2.4 kB); laws that do not depend on the seed (sine, none) share one row for all envs.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, task: str | Task = "paper-step",
                 action_mode: str = "gains", control_period: float | None = None,
                 leso_gains=None, max_episode_steps: int | None = None,
                 render_mode: str | None = None, base_gains=None,
                 residual_scale: float | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 parallel: bool | None = None, **overrides):
        self.autoreset_mode = _check_vector_args(num_envs, render_mode, autoreset_mode,
                                                 parallel)
        self.parallel = parallel
        self._same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self._s = s = EnvSetup(task, action_mode, control_period, leso_gains, overrides,
                               base_gains, residual_scale)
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
        self._st = _batch_state(s, n)
        self._obs = np.zeros((n, s.obs_dim), dtype=np.float32)
        self._out = np.zeros((n, NOUT))  # layout O_* of env.layout
        self._steps = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._any_autoreset = False  # _autoreset.any(), kept with it (it costs a numpy call)
        self._every = np.ones(n, dtype=bool)  # the step infos' masks are copies of it
        self._gust_seeds = np.zeros(n, dtype=np.int64)
        # gains mode: the action value each env's gain was last written from (NaN: none)
        self._held = np.full((n, s.adim), np.nan)
        self._rngs: list[np.random.Generator] | None = None
        self._all = np.arange(n, dtype=np.int64)
        self._cuts: dict[int, np.ndarray] = {}  # the chunks' bounds of a step, per thread count
        self._sim = s.sim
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
        self._any_autoreset = False
        self._started = True
        infos = {"t": np.zeros(n), "_t": np.ones(n, dtype=bool),
                 "gust_seed": self._gust_seeds.copy(), "_gust_seed": np.ones(n, dtype=bool)}
        return self._obs.copy(), infos

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        s, st, n = self._s, self._st, self.num_envs
        a = np.asarray(actions)
        if a.dtype not in _ACTION_DTYPES or not a.flags.c_contiguous:
            a = np.ascontiguousarray(a, dtype=np.float64)
        if a.shape != (n, s.adim):
            raise ValueError(f"actions must have shape ({n}, {s.adim}) (action_mode="
                             f"{self.action_mode!r}), got shape {a.shape}")
        resetting = self._autoreset  # NEXT_STEP: envs that ended at the previous step
        any_reset = self._any_autoreset
        if any_reset:
            self._advance(a, ~resetting)
            # envs that ended at the previous step start their next episode now
            self._reset_rows(np.flatnonzero(resetting), [None] * n)
            # the flags of the envs that ran (the reset ones have neither), their rewards
            outputs = new_outputs(n)
            step_outputs(self._out, st.k, s.task.config.dt, st.status, self._steps,
                         self.max_episode_steps, resetting, outputs)
        else:
            outputs = self._advance_all(a)
        rewards, terminated, truncated, ended, t, itse, me, cost = outputs
        infos = self._step_infos(resetting if any_reset else None, t, itse, me, cost)
        any_ended = bool(ended.any())
        if any_ended:  # rows that ended now were not reset above: their accumulators stand
            final = self._final_infos(ended, ~resetting)
            if self._same_step:
                infos = self._reset_same_step(ended, infos, final)
            else:
                infos.update(final)
        if not self._same_step:
            self._autoreset, self._any_autoreset = ended, any_ended
        return self._obs.copy(), rewards, terminated, truncated, infos

    def close_extras(self, **kwargs):
        self._started = False

    @property
    def episode_seeds(self) -> np.ndarray:
        """The gust seed of each env's current episode (N,)."""
        return self._gust_seeds.copy()

    # --- internals ----------------------------------------------------------------------------
    def _advance(self, a: np.ndarray, run: np.ndarray) -> None:
        """Apply the actions of the envs that run (``run``: some of them), step the kernel once
        for all of them and observe them."""
        s, st = self._s, self._st
        rows = np.flatnonzero(run)
        if rows.size:
            s.apply_actions(st, a[rows], rows)
            self._held[rows] = np.nan  # written without write_gains_held: forget them
            st.status[~run] = kernel.DONE  # ended envs must not move (they are reset after this)
            self._sim.run(st, s.hold, s.icfg, self.parallel, per_thread=ENV_CHUNKS)
            observe(tuple(st.batch(self._sim.ref, self._sim.cfg, s.icfg)), rows, s.r0,
                    s.lohi, s.par, self._obs, self._out)
        self._steps[rows] += 1

    def _advance_all(self, a: np.ndarray) -> tuple:
        """:meth:`_advance` of every env, returning the step's arrays (:func:`new_outputs`): the
        actions checked at once, then one compiled job per thread (:func:`step_chunks`, with
        no GIL): each thread takes chunks of envs (:data:`ENV_CHUNKS` per thread) in turn,
        and writes, advances and observes each."""
        s, st, sim, n = self._s, self._st, self._sim, self.num_envs
        bad = check_actions(a)
        if bad >= 0:
            s.raise_bad_action(a, self._all, bad)
        nthreads = threads_for(n, self.parallel)
        cuts = self._cuts.get(nthreads)
        if cuts is None:
            cuts = self._cuts[nthreads] = crew.cuts(n, n_chunks(n, nthreads, ENV_CHUNKS))
        dest = new_outputs(n)
        args = (tuple(st.batch(sim.ref, sim.cfg, s.icfg)), s.hold, np.zeros(1, dtype=np.int64),
                cuts, self._all, a, s.torque_mode, s.amap, self._held, s.r0, s.lohi, s.par,
                self._obs, self._out, self._steps, self.max_episode_steps, s.task.config.dt,
                self._autoreset, dest, kernel._NO_REC)
        crew.on_threads(lambda: step_chunks(*args), min(nthreads, cuts.size - 1))
        return dest

    def _step_infos(self, resetting: np.ndarray | None, t, itse, me, cost) -> dict[str, Any]:
        """The infos of every step; ``resetting``: the envs reset by this step (None: none)."""
        every = self._every
        infos: dict[str, Any] = {
            "t": t, "_t": every.copy(), "itse": itse, "_itse": every.copy(), "me": me,
            "_me": every.copy(), "cost": cost, "_cost": every.copy()}
        if resetting is not None:
            infos["gust_seed"] = np.where(resetting, self._gust_seeds, 0)
            infos["_gust_seed"] = resetting.copy()
        return infos

    def _final_infos(self, ended: np.ndarray, run: np.ndarray) -> dict[str, Any]:
        """The end-of-episode infos (masked by ``ended``) from the standing accumulators."""
        s, st = self._s, self._st
        status = st.status
        with np.errstate(all="ignore"):
            mets = metrics.from_accumulators(st.acc)
            cost = s.cost(st.acc, status)
        return {
            "metrics": {ch: {k: np.where(ended, v, 0.0) for k, v in mets[ch].items()}
                        for ch in CHANNELS}, "_metrics": ended.copy(),
            "episode_cost": np.where(ended, cost, 0.0), "_episode_cost": ended.copy(),
            "diverged": run & (status == kernel.DIVERGED), "_diverged": ended.copy(),
            "lost_control": run & (status == kernel.LOST), "_lost_control": ended.copy(),
            "t_end": np.where(ended, st.acc[:, kernel.A_TDIV], 0.0), "_t_end": ended.copy()}

    def _reset_same_step(self, ended: np.ndarray, infos: dict, final: dict) -> dict:
        """SAME_STEP: reset the envs that ended now. Their last observation and step infos
        move to ``final_obs`` / ``final_info`` (Gymnasium's keys); the top level reports their
        reset (``t`` = 0, the new ``gust_seed``), as ``SyncVectorEnv`` does."""
        rows = np.flatnonzero(ended)
        final_obs = np.full(self.num_envs, None, dtype=object)
        for b in rows:
            final_obs[b] = self._obs[b].copy()
        final_info = {k: (v.copy() if isinstance(v, np.ndarray) else v)
                      for k, v in infos.items()}
        for k in ("_t", "_itse", "_me", "_cost"):
            final_info[k] = ended.copy()
        final_info["gust_seed"] = np.where(ended, self._gust_seeds, 0)
        final_info["_gust_seed"] = ended.copy()
        final_info.update(final)
        self._reset_rows(rows, [None] * self.num_envs)
        for k in ("_itse", "_me", "_cost"):
            infos[k] = ~ended
        infos["t"] = np.where(ended, 0.0, infos["t"])
        infos["gust_seed"] = np.where(ended, self._gust_seeds, 0)
        infos["_gust_seed"] = ended.copy()
        infos.update(final_obs=final_obs, _final_obs=ended.copy(), final_info=final_info,
                     _final_info=ended.copy())
        return infos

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
            if _rows_per_env(self._sim):
                st.gust[b] = self._sim.gust_for(gs)
            if self._sim.noise_std is not None:
                st.noise[b] = self._sim.noise_for(gs)
            if self._sim.randomize is not None:
                st.plant[b] = self._sim.plant_for(gs)
        st.x[rows] = 0.0
        st.uh[rows] = 0.0
        st.acc[rows] = 0.0
        st.k[rows] = 0
        st.status[rows] = kernel.RUNNING
        st.gains[rows] = s.g0_kernel
        self._held[rows] = np.nan
        self._out[rows] = 0.0
        self._steps[rows] = 0
        observe(tuple(st.batch(self._sim.ref, self._sim.cfg, s.icfg)), rows, s.r0, s.lohi,
                s.par, self._obs, self._out)


def _check_vector_args(num_envs, render_mode, autoreset_mode, parallel) -> AutoresetMode:
    """ValueError for a bad argument of :class:`QuadAttitudeVectorEnv`; the autoreset mode."""
    if isinstance(num_envs, (bool, np.bool_)) or not isinstance(num_envs, (int, np.integer)) \
            or num_envs < 1:
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    if render_mode is not None:
        raise ValueError(f"QuadAttitudeVectorEnv does not render; render_mode must be None, "
                         f"got {render_mode!r}")
    modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
    allowed = [m.value for m in modes]
    if not (isinstance(autoreset_mode, AutoresetMode) or autoreset_mode in allowed) or \
            AutoresetMode(autoreset_mode) not in modes:
        raise ValueError(f"autoreset_mode must be one of {allowed} (or AutoresetMode."
                         f"NEXT_STEP / SAME_STEP), got {autoreset_mode!r}")
    if not (parallel is None or isinstance(parallel, bool)):
        raise ValueError(f"parallel must be None, True or False, got {parallel!r}")
    return AutoresetMode(autoreset_mode)


def _batch_state(s: EnvSetup, n: int) -> BatchState:
    """The kernel state of n envs before their first reset (all DONE)."""
    sim = s.sim
    st = BatchState(
        x=np.zeros((n, kernel.NX)), uh=np.zeros((n, 3)), acc=np.zeros((n, kernel.NACC)),
        k=np.zeros(n, dtype=np.int64), status=np.full(n, kernel.DONE, dtype=np.int64),
        gains=np.repeat(s.g0_kernel[None], n, axis=0), gidx=np.arange(n, dtype=np.int64),
        gust=np.zeros((n,) + sim.gust_for(0).shape),
        noise=np.zeros((n,) + sim.noise_for(0).shape) if sim.noise_std is not None
        else np.zeros((1, 1, 3)),  # the sensor noise (docs/model.md #30; off: never read)
        plant=np.repeat(sim.plant_for(0)[None], n, axis=0) if sim.randomize is not None
        else sim.plant_for(0)[None])  # the randomized plants (docs/model.md #32; off: unread)
    if not _rows_per_env(sim):
        # one realization for every seed (sine, none): one shared row; with the noise or the
        # randomized plant on, the rows of gidx are the envs' own (the noise's or the plant's,
        # and the gusts' copied into them)
        st.gust = sim.gust_for(0)[None]
        st.gidx[:] = 0
    return st


def _rows_per_env(sim) -> bool:
    """Whether each env needs scenario rows of its own: a seeded gust, the sensor noise or a
    randomized plant."""
    return sim.gust_seeded or sim.noise_std is not None or sim.randomize is not None
