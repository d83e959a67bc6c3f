"""Compiled step helpers of the envs: action writing, observation, one packed single-env step.

No dynamics here (the residual observation's base torque is the kernel's own ``_law``):
:func:`step_single` calls the kernel's ``sequential_range`` (the same
compiled ``_advance_one`` as ``task.evaluate``, without the lanes a single episode never uses,
which keeps their compile time out of the env's) and everything else is read off the kernel's
state and accumulators through the named offsets of :mod:`quad_att_env.kernel` and
:mod:`quad_att_env.env.layout`.
"""
from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

from .. import kernel
from .._jitcache import CACHE
from ..boxmap import unit_to_value
from .layout import (
    AM_LOG,
    AM_LOWER,
    AM_TORQUE,
    AM_UPPER,
    NAMAP,
    NOUT,
    NR0,
    O_COST,
    O_ITSE,
    O_ME,
    O_REWARD,
    OBS_PER_CH,
    OBS_T,
    OBS_UBASE,
    PAR_BOUNDED,
    PAR_HORIZON,
    PAR_INV_N,
    PAR_PENALTY,
    PAR_TAIL_W,
    PAR_W,
    R0_R,
    R0_RD,
    R0_RDD,
)

# step_single's return codes (>= 0: index of the first invalid action value); STEP_DIVERGED:
# the numerical guard or the loss-of-control rule ended the episode (status DIVERGED or LOST)
STEP_RUNNING, STEP_HORIZON, STEP_DIVERGED, STEP_NOT_RUNNING = -1, -2, -3, -4


@njit(inline="always", cache=CACHE, nogil=True)
def _check_actions(a):
    """-1, or the flat index of the first value of the actions (B', d) outside [-1, 1] (NaN
    and inf included)."""
    nb, d = a.shape
    for i in range(nb):
        for j in range(d):
            v = a[i, j]
            if not (v >= -1.0 and v <= 1.0):
                return i * d + j
    return -1


@njit(cache=CACHE, nogil=True)
def check_actions(a):
    """:func:`_check_actions` (the check :func:`write_actions` makes first), on its own: the
    vector env checks all actions before its threads write theirs."""
    return _check_actions(a)


@njit(cache=CACHE, nogil=True)
def write_actions(a, rows, torque_mode, amap, gains, uh):
    """Check actions (B', d) against [-1, 1] and write them into the kernel state of ``rows``.

    Gains mode: ``unit_to_value((a + 1) / 2, ...)``, the map of ``Space.from_symmetric``.
    Torque and residual modes (``torque_mode``): held torque ``a * amap[AM_TORQUE]`` (the limit,
    or residual_scale x the limit). Returns -1, or the flat index of the first value outside
    [-1, 1] (NaN and inf included), in which case nothing is written.
    """
    bad = _check_actions(a)
    if bad >= 0:
        return bad
    if torque_mode:
        _write_torques(a, rows, amap, uh)
        return -1
    nb, d = a.shape
    pc = d // 3
    for i in range(nb):
        b = rows[i]
        for j in range(d):
            gains[b, j // pc, j % pc] = _gain_of(a[i, j], amap, j)
    return -1


@njit(inline="always", cache=CACHE, nogil=True)
def _write_torques(a, rows, amap, uh):
    """Torque and residual modes' :func:`write_actions` of actions (B', 3) already checked."""
    for i in range(a.shape[0]):
        for c in range(3):
            uh[rows[i], c] = a[i, c] * amap[AM_TORQUE, c]


@njit(inline="always", cache=CACHE, nogil=True)
def _gain_of(v, amap, j):
    """Gain j of an action value v in [-1, 1]: ``unit_to_value((v + 1) / 2, ...)``."""
    return unit_to_value((v + 1.0) / 2.0, amap[AM_LOWER, j], amap[AM_UPPER, j],
                         amap[AM_LOG, j] > 0.0)


@njit(cache=CACHE, nogil=True)
def write_gains_held(a, rows, amap, gains, held):
    """Gains mode's :func:`write_actions` of actions (B', d) already checked, into ``rows``,
    mapping only the values that differ from ``held`` (N, d): the action value each env's gain
    was last written from (NaN: none, e.g. after a reset), updated here.

    An equal value maps to the same gain to the last bit (-0.0 and 0.0 too: (v + 1) / 2 is 0.5
    for both), so the gains stand as :func:`write_actions` would write them; a gain the agent
    holds costs no map (a power per value on a log axis, the cost that matters here).
    """
    nb, d = a.shape
    pc = d // 3
    for i in range(nb):
        b = rows[i]
        for j in range(d):
            v = a[i, j]
            if v != held[b, j]:
                gains[b, j // pc, j % pc] = _gain_of(v, amap, j)
                held[b, j] = v


@njit(inline="always", cache=CACHE, nogil=True)
def exact_step_reward(paid, total):
    """The reward that moves a return of ``-paid`` to exactly ``-total`` in float64.

    ``-(total - paid)`` rounds; so does the user's running sum ``ret += r``. The reward is
    nudged by ulps until ``-paid + r == -total`` holds exactly, so that the float64 sum of the
    rewards in step order is exactly minus the episode cost (the return identity to the last
    bit). Always reachable when 0 <= paid <= total (then |r| <= total: r is at least as finely
    resolved as the sum); a few nudges at most, bounded here.
    """
    goal = -total
    r = -(total - paid)
    for _ in range(8):
        s = -paid + r
        if s == goal:
            break
        r = np.nextafter(r, -np.inf) if s > goal else np.nextafter(r, np.inf)
    return r


@njit(inline="always", cache=CACHE, nogil=True)
def _clip_obs(v, lo, hi):
    """NaN (only on a diverged step) is reported as 0; else clipped to [lo, hi]."""
    if v != v:
        return 0.0
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


@njit(cache=CACHE, nogil=True)
def observe_base_torque(bt, rows, r0, lohi, obs):
    """Residual mode: the base law's torque per channel over the limit, into ``OBS_UBASE + c``.

    The kernel's own law (:func:`kernel._law`, eq. 25-29 for NFTSMC) at the step start t_k, from
    the observer state, the reference (r, r_dot, r_ddot) and the row's base gains: the torque the
    base controller asks for at the instant the residual action is applied.
    """
    x, k, icfg = bt.x, bt.k, bt.icfg
    P = kernel._consts(bt.cfg)
    ctrl, sig, fast = icfg[kernel.I_CTRL], icfg[kernel.I_SIG], icfg[kernel.I_FAST] == 1
    for i in range(rows.shape[0]):
        b = rows[i]
        kb = k[b]
        G = kernel._gains(bt.gains[b], P[kernel.P_GAMMA])
        for c in range(3):
            g = kernel.NG * c
            z = kernel.X_Z + 3 * c
            u = kernel._law(ctrl, x[b, z], x[b, z + 1], x[b, z + 2], r0[kb, c, R0_R],
                            r0[kb, c, R0_RD], r0[kb, c, R0_RDD], G[g + kernel.G_G1],
                            G[g + kernel.G_G2], G[g + kernel.G_G3], G[g + kernel.G_INV_BG],
                            P[kernel.P_INV_B + c], P[kernel.P_GAMMA], P[kernel.P_P], sig, fast)
            o = OBS_UBASE + c
            obs[b, o] = _clip_obs(u / P[kernel.P_LIM + c], lohi[0, o], lohi[1, o])


@njit(cache=CACHE, nogil=True)
def observe(arrays, rows, r0, lohi, par, obs, out):
    """Observations (float32) of ``rows`` of the batch ``arrays`` (a ``kernel.Batch`` as a
    plain tuple, as the kernel's entry points take it) and their ``out`` entries (layout
    ``O_*``).

    The reward is the decrease of the running weighted ITSE since the last call
    (:func:`exact_step_reward`); on a failure it makes the return exactly minus the task's cost
    of the run (:func:`metrics.cost`): 'bounded' rule, LOST: ITSE + tail_w (T^2 - t_loss^2),
    DIVERGED: tail_w T^2; 'rank' rule: ``PENALTY (2 - t_div / T)``.
    """
    bt = kernel.Batch(*arrays)
    x, acc, k, status = bt.x, bt.acc, bt.k, bt.status
    inv_n = par[PAR_INV_N]
    penalty = par[PAR_PENALTY]
    horizon = par[PAR_HORIZON]
    bounded = par[PAR_BOUNDED] > 0.0
    tail_w = par[PAR_TAIL_W]
    noise = bt.icfg[kernel.I_NOISE] == 1
    n_last = bt.icfg[kernel.I_N] - 1
    for i in range(rows.shape[0]):
        b = rows[i]
        kb = k[b]
        for c in range(3):
            r = r0[kb, c, R0_R]
            z = kernel.X_Z + 3 * c
            y = x[b, kernel.X_ANGLE + c]
            if noise:  # the angle the law measures at t_k (docs/model.md #30), not the true one
                y += bt.noise[bt.gidx[b], min(kb, n_last), c]
            v0 = r - y  # e
            v1 = r0[kb, c, R0_RD] - x[b, z + 1]  # r_dot - x2_hat
            v2 = x[b, z + 2]  # x3_hat
            for j in range(OBS_PER_CH):
                v = v0 if j == 0 else (v1 if j == 1 else (v2 if j == 2 else r))
                o = OBS_PER_CH * c + j
                obs[b, o] = _clip_obs(v, lohi[0, o], lohi[1, o])
            out[b, O_ITSE + c] = acc[b, kernel.NA * c + kernel.A_ITSE]
            out[b, O_ME + c] = acc[b, kernel.NA * c + kernel.A_ME]
        obs[b, OBS_T] = kb * inv_n
        cnow = (par[PAR_W] * acc[b, kernel.A_ITSE]
                + par[PAR_W + 1] * acc[b, kernel.NA + kernel.A_ITSE]
                + par[PAR_W + 2] * acc[b, 2 * kernel.NA + kernel.A_ITSE])
        st = status[b]
        if st == kernel.DIVERGED or st == kernel.LOST:
            te = acc[b, kernel.A_TDIV]
            if not bounded:
                cnow = penalty * (2.0 - te / horizon)
            elif st == kernel.LOST:
                cnow = cnow + tail_w * (horizon * horizon - te * te)
            else:
                cnow = tail_w * horizon * horizon
        out[b, O_REWARD] = exact_step_reward(out[b, O_COST], cnow)
        out[b, O_COST] = cnow
    if bt.icfg[kernel.I_MODE] == kernel.MODE_RESIDUAL:
        observe_base_torque(bt, rows, r0, lohi, obs)


@njit(inline="always", cache=CACHE, nogil=True)
def _outputs_into(out, k, dt, status, steps, max_steps, resetting, rows, dest):
    """Rows ``rows`` of the step's arrays ``dest`` (:func:`new_outputs`) from ``out`` (layout
    ``O_*``), the kernel's step index and status, the env steps taken and the autoreset mask
    ``resetting`` (those envs: reward 0, neither flag). terminated:
    DIVERGED or LOST; truncated: else DONE (the horizon) or ``max_steps`` env steps; ended:
    either; t = k dt, as numpy computes it."""
    rewards, term, trunc, ended, t, itse, me, cost = dest
    for i in range(rows.shape[0]):
        b = rows[i]
        run = not resetting[b]
        st = status[b]
        te = run and (st == kernel.DIVERGED or st == kernel.LOST)
        tr = run and not te and (st == kernel.DONE or steps[b] >= max_steps)
        term[b] = te
        trunc[b] = tr
        ended[b] = te or tr
        rewards[b] = out[b, O_REWARD] if run else 0.0
        t[b] = k[b] * dt
        for c in range(3):
            itse[b, c] = out[b, O_ITSE + c]
            me[b, c] = out[b, O_ME + c]
        cost[b] = out[b, O_COST]


def new_outputs(n: int) -> tuple:
    """The step's arrays of n envs, new at every step (they are returned): (rewards,
    terminated, truncated, ended, t, itse, me, cost), filled by :func:`step_outputs` or, a
    chunk at a time, by :func:`observe_step`."""
    e = np.empty
    return (e(n), e(n, dtype=np.bool_), e(n, dtype=np.bool_), e(n, dtype=np.bool_), e(n),
            e((n, 3)), e((n, 3)), e(n))


@njit(cache=CACHE, nogil=True)
def step_outputs(out, k, dt, status, steps, max_steps, resetting, dest):
    """The step's arrays ``dest`` (:func:`new_outputs`) of every env in one pass, see
    :func:`_outputs_into`."""
    _outputs_into(out, k, dt, status, steps, max_steps, resetting, np.arange(out.shape[0]),
                  dest)


@njit(cache=CACHE, nogil=True)
def observe_step(arrays, rows, r0, lohi, par, obs, out, steps, max_steps, dt, resetting, dest):
    """After the kernel advanced ``rows`` by one env step (none of them in the autoreset mask
    ``resetting``): count the step in ``steps``, :func:`observe` them and write their rows of
    the step's arrays ``dest`` (:func:`new_outputs`, :func:`_outputs_into`): the last part of
    a chunk of :func:`step_chunks`, on the chunk's thread."""
    for i in range(rows.shape[0]):
        steps[rows[i]] += 1
    observe(arrays, rows, r0, lohi, par, obs, out)
    bt = kernel.Batch(*arrays)
    _outputs_into(out, bt.k, dt, bt.status, steps, max_steps, resetting, rows, dest)


@intrinsic
def ticket(typingctx, counter):
    """The value of ``counter[0]`` (int64), incremented atomically by one: in a ``nogil``
    compiled job that runs on several threads (:func:`quad_att_env.crew.on_threads`), each
    value goes to one thread, so that they share out numbered pieces of work as each is
    free."""
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64):
        return None
    sig = types.int64(counter)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        one = context.get_constant(types.int64, 1)
        return builder.atomic_rmw("add", ary.data, one, "seq_cst")
    return sig, codegen


@njit(cache=CACHE, nogil=True)
def step_chunks(arrays, nsteps, counter, cuts, rows, a, torque_mode, amap, held, r0, lohi, par,
                obs, out, steps, max_steps, dt, resetting, dest, rec):
    """The vector env's step of every env (none resetting) as one compiled job per thread
    (:func:`quad_att_env.crew.on_threads`): each thread takes the next chunk of envs from
    ``counter`` (:func:`ticket`; chunk ch: ``rows[cuts[ch]:cuts[ch + 1]]``) until none is
    left, and for each writes its actions (checked already: :func:`_write_torques` in torque
    and residual modes, :func:`write_gains_held` in gains mode), advances it by nsteps kernel
    steps (:func:`kernel.advance_range`, ``rec``: none) and observes it
    (:func:`observe_step`). Without the GIL from start to end, so that the threads never wait
    for each other but at the end of the step."""
    bt = kernel.Batch(*arrays)
    while True:
        ch = ticket(counter)
        if ch >= cuts.shape[0] - 1:
            break
        b0, b1 = cuts[ch], cuts[ch + 1]
        if torque_mode:
            _write_torques(a[b0:b1], rows[b0:b1], amap, bt.uh)
        else:
            write_gains_held(a[b0:b1], rows[b0:b1], amap, bt.gains, held)
        kernel.advance_range(arrays, nsteps, b0, b1, rec)
        observe_step(arrays, rows[b0:b1], r0, lohi, par, obs, out, steps, max_steps, dt,
                     resetting, dest)


@njit(cache=CACHE, nogil=True)
def step_single(a, rows, torque_mode, amap, arrays, nsteps, r0, lohi, par, obs, out):
    """One env step of row 0 of the batch ``arrays`` (a ``kernel.Batch`` as a plain tuple) in
    one call: actions, the task's kernel, observation.

    Returns a ``STEP_*`` code, or the index of the first invalid action value (nothing done).
    """
    bt = kernel.Batch(*arrays)
    status = bt.status
    if status[0] != kernel.RUNNING:
        return STEP_NOT_RUNNING
    bad = write_actions(a, rows, torque_mode, amap, bt.gains, bt.uh)
    if bad >= 0:
        return bad
    kernel.sequential_range(arrays, nsteps)
    observe(arrays, rows, r0, lohi, par, obs, out)
    if status[0] == kernel.RUNNING:
        return STEP_RUNNING
    return STEP_HORIZON if status[0] == kernel.DONE else STEP_DIVERGED


# The single env's state and constants live in one float and one int array, so that one env
# step is one compiled call of 6 arguments: numba's per-argument dispatch costs ~60 ns, which
# matters at ~8 us per step. pack() lays them out; step_packed() takes views of them.
# Part indices; part i's (offset, size) pair sits at I[2 i], I[2 i + 1] (float parts first).
FP_AMAP, FP_CFG, FP_R0, FP_LOHI, FP_PAR, FP_X, FP_UH, FP_ACC, FP_GAINS, FP_OUT = range(10)
F_PARTS = ("amap", "cfg", "r0", "lohi", "par", "x", "uh", "acc", "gains", "out")
IP_ROWS, IP_K, IP_STATUS, IP_GIDX, IP_ICFG = range(len(F_PARTS), len(F_PARTS) + 5)
I_PARTS = ("rows", "k", "status", "gidx", "icfg")
I_META = 2 * (len(F_PARTS) + len(I_PARTS))  # then the scalars M_* at I[I_META + M_*]
M_TORQUE, M_HOLD, M_AMAP_W, M_NREF, M_OBS_DIM = range(5)
NMETA = 5


@njit(inline="always", cache=CACHE, nogil=True)
def _part(buf, meta, i):
    """Flat view of part ``i`` of ``buf`` (offsets and sizes in ``meta``)."""
    return buf[meta[2 * i]: meta[2 * i] + meta[2 * i + 1]]


@njit(cache=CACHE, nogil=True)
def step_packed(a, F, I, ref, gust, noise, plant, obs):
    """:func:`step_single` on the views of :func:`pack`'s arrays (``a`` is (1, d))."""
    o = I[:I_META]
    m = I[I_META:]
    w = m[M_AMAP_W]
    amap = _part(F, o, FP_AMAP).reshape(NAMAP, w)
    cfg = _part(F, o, FP_CFG)
    r0 = _part(F, o, FP_R0).reshape(m[M_NREF], 3, NR0)
    lohi = _part(F, o, FP_LOHI).reshape(2, m[M_OBS_DIM])
    par = _part(F, o, FP_PAR)
    x = _part(F, o, FP_X).reshape(1, kernel.NX)
    uh = _part(F, o, FP_UH).reshape(1, 3)
    acc = _part(F, o, FP_ACC).reshape(1, kernel.NACC)
    gains = _part(F, o, FP_GAINS).reshape(1, 3, 4)
    out = _part(F, o, FP_OUT).reshape(1, NOUT)
    rows = _part(I, o, IP_ROWS)
    k = _part(I, o, IP_K)
    status = _part(I, o, IP_STATUS)
    gidx = _part(I, o, IP_GIDX)
    icfg = _part(I, o, IP_ICFG)
    arrays = (x, uh, acc, k, status, gains, gidx, ref, gust, noise, plant, cfg, icfg)  # Batch
    return step_single(a, rows, m[M_TORQUE] == 1, amap, arrays, m[M_HOLD], r0, lohi, par, obs,
                       out)


def pack(s):
    """(F, I, views) for an :class:`~quad_att_env.env.setup.EnvSetup` ``s``: one float and one
    int array holding a single env's state and constants, and named views into them."""
    f_init = {"amap": s.amap, "cfg": s.sim.cfg, "r0": s.r0, "lohi": s.lohi, "par": s.par,
              "x": np.zeros((1, kernel.NX)), "uh": np.zeros((1, 3)),
              "acc": np.zeros((1, kernel.NACC)),
              "gains": s.g0_kernel[None].copy(), "out": np.zeros((1, NOUT))}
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

    F = np.empty(sum(f_init[p].size for p in F_PARTS))
    lay_out(F, F_PARTS, f_init, 0)
    I = np.empty(I_META + NMETA + sum(i_init[p].size for p in I_PARTS), dtype=np.int64)
    lay_out(I, I_PARTS, i_init, I_META + NMETA)
    I[:I_META] = meta
    scalars = np.empty(NMETA, dtype=np.int64)
    scalars[M_TORQUE] = int(s.torque_mode)
    scalars[M_HOLD] = s.hold
    scalars[M_AMAP_W] = s.amap.shape[1]
    scalars[M_NREF] = s.r0.shape[0]
    scalars[M_OBS_DIM] = s.obs_dim
    I[I_META: I_META + NMETA] = scalars
    return F, I, views
