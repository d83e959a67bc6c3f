"""The one compiled closed-loop kernel: plant eq. (2) + observer + control law + online metrics.

Every path of the project (``Task.evaluate``, ``Task.simulate``, the Gymnasium env, the paper
reproductions) calls :func:`advance` / :func:`advance_serial` / :func:`advance_sequential` /
:func:`run_traced` below; the only
other copy of these equations is the readable plain-Python reference in :mod:`quad_att_env.pyref`,
which the tests hold this kernel against.

Layouts (all float64 unless noted)
----------------------------------
``x``      (B, NX)   state: angles phi, theta, psi [rad] at ``X_ANGLE + c``; rates [rad/s] at
                     ``X_RATE + c``; observer z[c, i] (i = 0, 1, 2) at ``X_Z + 3 c + i``.
``uh``     (B, 3)    held torque [N m] (sampled law or external torque modes).
``acc``    (B, NACC) online metrics: per channel ``c`` at ``c * NA`` the integrals
                     (ITSE, ISE, IE, IAE, int f, int fhat, int f^2, int fhat^2, int f fhat), then
                     max|e|, max|u|, total variation of u; then u_prev[3], t_div (the
                     time the run ended: T, or t_k of a DIVERGED or LOST step).
``k``      (B,) int64 step index reached; ``status`` (B,) int64: RUNNING, DONE, DIVERGED, LOST.
``gains``  (B, 3, 4) per-channel gain slots (see ``params.GainLayout.to_kernel``).
``ref``    (N, 3, 3, 3) reference [step, point, channel, (r, r_dot, r_ddot)], points being the
           step start (right limit), the midpoint, and the step end (left limit), so jumps on
           the step grid are resolved exactly ("jump-aware").
``gust``   (S, M, 3) gust realizations as the law's nodes [N m] [scenario, node, channel]
           (:func:`quad_att_env.gusts.gust_nodes`), sampled by :func:`_gust_at` at the same
           three points per step (kind ``icfg[I_GUST]``, node spacing ``cfg[C_GUST_STEP]``).
``gidx``   (B,) int64 scenario row of ``gust`` for each episode.
``cfg``/``icfg`` scalar configuration, indices ``C_*`` / ``I_*`` below.

The true lumped disturbance of eq. (8) is ``f = angle_ddot - b_nom u`` (coupling + gust +
inertia mismatch), evaluated at each stage.

Batches run in *lanes* (:func:`_advance_lanes`): 8 to 32 episodes at the same step advance in
lockstep on one thread, each formula applied across them in a loop that LLVM vectorizes. The
lanes call the same per-channel helpers as :func:`_advance_one`, in the same order, so their
numbers are bit-identical to one episode at a time (tests/core/test_lanes.py); a lone episode
(the single env) takes :func:`_advance_one` directly.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .gusts import GUST_DENSE, GUST_HOLD, HOLD_EPS

NX = 15
X_ANGLE, X_RATE, X_Z = 0, 3, 6  # offsets in a state row
NA = 12  # per-channel accumulator stride
A_ITSE, A_ISE, A_IE, A_IAE, A_SF, A_SFH, A_SFF, A_SFHFH, A_SFFH, A_ME, A_MAXU, A_TVU = range(NA)
A_UPREV = 3 * NA
A_TDIV = A_UPREV + 3
NACC = A_TDIV + 1
NQ = 9  # integrands per channel: laid out as the first NQ accumulators (A_ITSE .. A_SFFH)
# trace columns: t, r[3], angle[3], rate[3], z[9], f[3], u[3]
R_T, R_REF, R_ANGLE, R_RATE, R_Z, R_F, R_U = 0, 1, 4, 7, 10, 19, 22
NREC = 25

# status: DIVERGED is the numerical guard (exploding or non-finite state), LOST the
# loss-of-control rule (a channel's tracking error or its rate beyond its bound, docs/model.md #26)
RUNNING, DONE, DIVERGED, LOST = 0, 1, 2, 3

# cfg indices; C_E_MAX, C_EDOT_MAX: per-channel loss-of-control bounds on |e| [rad] and
# |e_dot| [rad/s] (inf: no such rule)
C_DT, C_B0, C_I0, C_LIM0, C_GAMMA, C_P, C_ALPHA1, C_ALPHA2, C_DELTA, C_ANGLE_MAX, C_RATE_MAX = (
    0, 1, 4, 7, 10, 11, 12, 13, 14, 15, 16)
C_GUST_STEP = 17
C_E_MAX, C_EDOT_MAX = 18, 21
NCFG = 24
# icfg indices
I_N, I_CTRL, I_OBS, I_INTEG, I_MODE, I_SIG, I_FAST, I_HOLD, I_GUST = range(9)
NICFG = 9

# P: per-episode physical constants as one tuple (registers in the hot loop), 3 channels each
# where plural: b, 1/b, 1/I, I, torque limit; then gamma, p, ESO alpha1, alpha2, delta.
P_B, P_INV_B, P_INV_I, P_I, P_LIM, P_GAMMA, P_P, P_ALPHA1, P_ALPHA2, P_DELTA = (
    0, 3, 6, 9, 12, 15, 16, 17, 18, 19)
# G: per-channel gain tuple of :func:`_gains`, stride NG: w_o, observer gains l1..l3 (eq. 14),
# the law's gains g1..g3 after w_o, and 1/(g1 gamma).
G_WO, G_L1, G_L2, G_L3, G_G1, G_G2, G_G3, G_INV_BG = range(8)
NG = 8
# F: integer flags tuple
F_CTRL, F_MODE, F_SIG, F_FAST, F_OBS = range(5)

CTRL_NFTSMC, CTRL_SMC, CTRL_LADRC = 0, 1, 2
OBS_LESO, OBS_ESO = 0, 1
INTEG_RK4, INTEG_EULER = 0, 1
# MODE_RESIDUAL: the continuous law plus the held torque ``uh`` (a learned residual), clamped
MODE_CONTINUOUS, MODE_SAMPLED, MODE_TORQUE, MODE_RESIDUAL = 0, 1, 2, 3
SIG_TANH, SIG_SIGN = 0, 1

_JIT = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)


@njit(inline="always", **_JIT)
def _gust_at(nodes, gi, kind, step, dt, k, pt, out, o):
    """Gust torque (3 channels) at point ``pt`` of step ``k`` into ``out[o:o + 3]``: the node
    :func:`_gust_index` picks, interpolated by :func:`_gust_lerp`. (The lanes use these two
    scalar helpers directly, see :func:`_guarded`.)"""
    j, interp, t, x0, x1 = _gust_index(nodes.shape[1], kind, step, dt, k, pt)
    for c in range(3):
        f0 = nodes[gi, j, c]
        out[o + c] = _gust_lerp(f0, nodes[gi, j + 1, c], t, x0, x1) if interp else f0


@njit(inline="always", **_JIT)
def _gust_lerp(f0, f1, t, x0, x1):
    """numpy.interp between nodes (x0, f0) and (x1, f1) at t."""
    return (f1 - f0) / (x1 - x0) * (t - x0) + f0


@njit(inline="always", **_JIT)
def _gust_index(m, kind, step, dt, k, pt):
    """(node j, interpolate?, t, x_j, x_j+1) of point ``pt`` of step ``k`` (m nodes).

    Points: the step start (right limit), midpoint, step end (left limit), the times and hold
    indices computed exactly as ``gusts.gust_table`` does, so zoh values are bit-identical to
    its table; ``GUST_LINEAR`` interpolates as ``numpy.interp``; ``GUST_DENSE`` has a node per
    point.
    """
    if kind == GUST_DENSE:
        return 3 * k + pt, False, 0.0, 0.0, 0.0
    kf = float(k)
    t = kf * dt if pt == 0 else ((kf + 0.5) * dt if pt == 1 else (kf + 1.0) * dt)
    if kind == GUST_HOLD:
        if pt == 2:
            j = int(math.ceil(t / step - HOLD_EPS)) - 1
        else:
            j = int(math.floor(t / step + HOLD_EPS))
        return min(max(j, 0), m - 1), False, t, 0.0, 0.0
    # GUST_LINEAR: numpy.interp on the grid x_j = j * step
    j = min(max(int(math.floor(t / step)), 0), m - 1)
    while j + 1 < m and (j + 1) * step <= t:
        j += 1
    while j > 0 and j * step > t:
        j -= 1
    x0 = j * step
    return j, j != m - 1 and t != x0, t, x0, (j + 1) * step


@njit(inline="always", **_JIT)
def _shape(v, sig_mode):
    """The shape function of sig: tanh(v) (eq. 25, Remark 6) or sign(v) (docs/model.md #11)."""
    if sig_mode == SIG_TANH:
        return math.tanh(v)
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@njit(inline="always", **_JIT)
def _sig(v, a, fast_sqrt, sig_mode):
    """sig(v)^a = |v|^a tanh(v) (eq. 25, Remark 6) or |v|^a sign(v) (docs/model.md #11 option)."""
    av = abs(v)
    mag = math.sqrt(av) if fast_sqrt else av ** a
    return mag * _shape(v, sig_mode)


@njit(inline="always", **_JIT)
def _nft_surface(e, ed, th, beta):
    """Fast path (gamma 1.5, p 0.5) of eq. (25) from e, e_dot and th = shape(e_dot):
    (s, sig(e_dot)^(2 - gamma))."""
    aed = abs(ed)
    sq = math.sqrt(aed)
    sig_g = aed * sq * th  # sig(e_dot)^gamma
    return e + beta * sig_g, sq * th  # eq. (25); sig(e_dot)^(2 - gamma)


@njit(inline="always", **_JIT)
def _nft_torque(s, sig_p, sig_2g, z3, rdd, g2, g3, inv_bg, inv_b):
    """eq. (26)-(29): u from the surface s, sig(s)^p and sig(e_dot)^(2 - gamma)."""
    u_e = sig_2g * inv_bg + rdd - z3  # eq. (26), docs/model.md #12: -x3hat
    u_r = g2 * s + g3 * sig_p  # eq. (28)
    return (u_e + u_r) * inv_b  # eq. (29)


@njit(inline="always", **_JIT)
def _law(ctrl, z1, z2, z3, r, rd, rdd, g1, g2, g3, inv_bg, inv_b, gamma, p, sig_mode, fast):
    """Control torque of one channel from the observer state and the reference.

    (g1, g2, g3) are the channel's gains after w_o; inv_b = 1/b; inv_bg = 1/(beta gamma).
    """
    if ctrl == CTRL_NFTSMC:
        # eq. (25)-(29), docs/model.md #10 (e = x_r - x1hat, e_dot = x_r_dot - x2hat), #12, #13
        beta = g1
        e = r - z1
        ed = rd - z2
        if fast:  # gamma = 1.5, p = 0.5: sqrt instead of pow
            s, sig_2g = _nft_surface(e, ed, _shape(ed, sig_mode), beta)
            sig_p = _sig(s, 0.5, True, sig_mode)
        else:
            sig_g = _sig(ed, gamma, False, sig_mode)
            sig_2g = _sig(ed, 2.0 - gamma, False, sig_mode)
            s = e + beta * sig_g  # eq. (25)
            sig_p = _sig(s, p, False, sig_mode)
        return _nft_torque(s, sig_p, sig_2g, z3, rdd, g2, g3, inv_bg, inv_b)
    if ctrl == CTRL_SMC:
        # eq. (55) with docs/model.md #15: e = x1hat - x_r, S = e_dot + c e
        c = g1
        e = z1 - r
        ed = z2 - rd
        S = ed + c * e
        return (-g2 * S - c * ed + rdd - z3) * inv_b
    # LADRC eq. (56), docs/model.md #16: standard u = (w_c^2 (x_r - x1hat) - 2 w_c x2hat - x3hat)/b
    wc = g1
    return (wc * wc * (r - z1) - 2.0 * wc * z2 - z3) * inv_b


@njit(inline="always", **_JIT)
def _fal(e, alpha, delta):
    """fal of eq. (54)."""
    if abs(e) <= delta:
        return e / delta ** (1.0 - alpha)
    s = 1.0 if e > 0.0 else -1.0
    return abs(e) ** alpha * s


@njit(inline="always", **_JIT)
def _gains(g, gamma):
    """Per-channel gain tuple: (w_o, 3 w_o, 3 w_o^2, w_o^3, g1, g2, g3, 1/(g1 gamma)) x 3."""
    out = (g[0, 0], 3.0 * g[0, 0], 3.0 * g[0, 0] ** 2, g[0, 0] ** 3, g[0, 1], g[0, 2], g[0, 3],
           1.0 / (g[0, 1] * gamma) if g[0, 1] != 0.0 else 0.0,
           g[1, 0], 3.0 * g[1, 0], 3.0 * g[1, 0] ** 2, g[1, 0] ** 3, g[1, 1], g[1, 2], g[1, 3],
           1.0 / (g[1, 1] * gamma) if g[1, 1] != 0.0 else 0.0,
           g[2, 0], 3.0 * g[2, 0], 3.0 * g[2, 0] ** 2, g[2, 0] ** 3, g[2, 1], g[2, 2], g[2, 3],
           1.0 / (g[2, 1] * gamma) if g[2, 1] != 0.0 else 0.0)
    return out


@njit(inline="always", **_JIT)
def _deriv(x, t, ref, kk, pt, gv, G, P, F, uh, dx, q, uo, fo):
    """Closed-loop derivative at time t (step kk, point pt); fills dx, integrands q, u, f.

    ``gv``: the step's gust torques, point ``pt`` channel ``c`` at ``3 pt + c`` (_gust_at).
    G: gain tuple of :func:`_gains` (offsets ``NG c + G_*``); P: physical constants (offsets
    ``P_*``); F: integer flags (offsets ``F_*``).
    """
    ctrl, mode, sig_mode, fast, obs = F
    for c in range(3):
        if mode == MODE_CONTINUOUS or mode == MODE_RESIDUAL:
            g = NG * c
            z = X_Z + 3 * c
            u = _law(ctrl, x[z], x[z + 1], x[z + 2], ref[kk, pt, c, 0], ref[kk, pt, c, 1],
                     ref[kk, pt, c, 2], G[g + G_G1], G[g + G_G2], G[g + G_G3], G[g + G_INV_BG],
                     P[P_INV_B + c], P[P_GAMMA], P[P_P], sig_mode, fast == 1)
            if mode == MODE_RESIDUAL:
                u += uh[c]  # law + 0.0 is the law to the last bit
        else:
            u = uh[c]
        uo[c] = _clamp(u, P[P_LIM + c])
    gp = 3 * pt
    a0, a1, a2 = _accel(uo[0], uo[1], uo[2], x[X_RATE], x[X_RATE + 1], x[X_RATE + 2], gv[gp],
                        gv[gp + 1], gv[gp + 2], P)
    for c in range(3):
        acc = a0 if c == 0 else (a1 if c == 1 else a2)
        dx[X_ANGLE + c] = x[X_RATE + c]
        dx[X_RATE + c] = acc
        b = P[P_B + c]
        f = acc - b * uo[c]  # true lumped disturbance, eq. (8)
        fo[c] = f
        z = X_Z + 3 * c
        g = NG * c
        z1 = x[z]
        z2 = x[z + 1]
        z3 = x[z + 2]
        if obs == OBS_LESO:
            dx[z], dx[z + 1], dx[z + 2] = _leso(x[X_ANGLE + c], z1, z2, z3, b * uo[c],
                                                G[g + G_L1], G[g + G_L2], G[g + G_L3])
        else:
            dx[z], dx[z + 1], dx[z + 2] = _eso(x[X_ANGLE + c], z1, z2, z3, b * uo[c],
                                               G[g + G_L1], G[g + G_L2], G[g + G_L3], P)
        o = NQ * c
        (q[o + A_ITSE], q[o + A_ISE], q[o + A_IE], q[o + A_IAE], q[o + A_SF], q[o + A_SFH],
         q[o + A_SFF], q[o + A_SFHFH], q[o + A_SFFH]) = _integrands(
            t, ref[kk, pt, c, 0] - x[X_ANGLE + c], f, z3)


@njit(inline="always", **_JIT)
def _accel(u0, u1, u2, p, q, r, d0, d1, d2, P):
    """eq. (2): angular accelerations from the torques, the rates p, q, r and the gust torques
    d (N m; d_i of eq. (7) times I)."""
    ixx = P[P_I]
    iyy = P[P_I + 1]
    izz = P[P_I + 2]
    return ((u0 + q * r * (iyy - izz) + d0) * P[P_INV_I],
            (u1 + p * r * (izz - ixx) + d1) * P[P_INV_I + 1],
            (u2 + p * q * (ixx - iyy) + d2) * P[P_INV_I + 2])


@njit(inline="always", **_JIT)
def _leso(y, z1, z2, z3, bu, l1, l2, l3):
    """eq. (13)-(15): LESO derivative, L = (3 w_o, 3 w_o^2, w_o^3), y = angle (docs/model.md
    #8, #9); bu = b u."""
    ey = y - z1
    return z2 + l1 * ey, z3 + bu + l2 * ey, l3 * ey


@njit(inline="always", **_JIT)
def _eso(y, z1, z2, z3, bu, l1, l2, l3, P):
    """eq. (53)-(54), docs/model.md #17: ESO derivative, beta = (3 w_o, 3 w_o^2, w_o^3),
    b0 = b; bu = b u."""
    e = z1 - y
    return (z2 - l1 * e, z3 - l2 * _fal(e, P[P_ALPHA1], P[P_DELTA]) + bu,
            -l3 * _fal(e, P[P_ALPHA2], P[P_DELTA]))


@njit(inline="always", **_JIT)
def _clamp(u, lim):
    """docs/model.md #7: the optional actuator limit |u| <= lim."""
    if u > lim:
        return lim
    if u < -lim:
        return -lim
    return u


@njit(inline="always", **_JIT)
def _integrands(t, e, f, fh):
    """Integrands of eq. (50), (51) and the RMSE/MeanE/MAE integrals (docs/model.md #22), in
    the accumulator order A_ITSE .. A_SFFH; e = r - angle, f true and fh = x3hat estimated
    disturbance."""
    return t * e * e, e * e, e, abs(e), f, fh, f * f, fh * fh, f * fh


@njit(inline="always", **_JIT)
def _sample(acc, k, uo, e0, e1, e2):
    """Per-sample metrics at a grid point: max|e|, max|u|, total variation of u."""
    for c in range(3):
        o = NA * c
        e = e0 if c == 0 else (e1 if c == 1 else e2)
        if abs(e) > acc[o + A_ME]:
            acc[o + A_ME] = abs(e)
        if abs(uo[c]) > acc[o + A_MAXU]:
            acc[o + A_MAXU] = abs(uo[c])
        if k > 0:
            acc[o + A_TVU] += abs(uo[c] - acc[A_UPREV + c])
        acc[A_UPREV + c] = uo[c]


@njit(inline="always", **_JIT)
def _record(rec, k, t, ref, kk, pt, x, fo, uo):
    rec[k, R_T] = t
    for c in range(3):
        rec[k, R_REF + c] = ref[kk, pt, c, 0]
        rec[k, R_ANGLE + c] = x[X_ANGLE + c]
        rec[k, R_RATE + c] = x[X_RATE + c]
        rec[k, R_F + c] = fo[c]
        rec[k, R_U + c] = uo[c]
    for i in range(9):
        rec[k, R_Z + i] = x[X_Z + i]


@njit(inline="always", **_JIT)
def _held_law(x, ref, kk, pt, G, P, F, uh):
    """Sample the control law into the held torque (digital controller)."""
    for c in range(3):
        g = NG * c
        z = X_Z + 3 * c
        uh[c] = _law(F[F_CTRL], x[z], x[z + 1], x[z + 2], ref[kk, pt, c, 0], ref[kk, pt, c, 1],
                     ref[kk, pt, c, 2], G[g + G_G1], G[g + G_G2], G[g + G_G3], G[g + G_INV_BG],
                     P[P_INV_B + c], P[P_GAMMA], P[P_P], F[F_SIG], F[F_FAST] == 1)


@njit(inline="always", **_JIT)
def _state_status(x, ref, kk, cfg):
    """Status after step kk, from the state x at its end t_(kk+1).

    DIVERGED (numerical guard, checked first, :func:`_guarded`): an angle beyond C_ANGLE_MAX, a
    rate beyond C_RATE_MAX, or an observer state beyond 1e200 or non-finite. LOST (loss of
    control, :func:`_in_control`, docs/model.md #26): some channel's tracking error
    e = r - angle or its rate e_dot = r_dot - angle_dot beyond C_E_MAX + c or C_EDOT_MAX + c,
    with r, r_dot the step end's left limits. Else RUNNING.
    """
    amax = cfg[C_ANGLE_MAX]
    rmax = cfg[C_RATE_MAX]
    for c in range(3):
        if not _guarded(x[X_ANGLE + c], x[X_RATE + c], amax, rmax):
            return DIVERGED
    for i in range(X_Z, NX):
        if _unbounded(x[i]):
            return DIVERGED
    for c in range(3):
        if not _in_control(ref[kk, 2, c, 0] - x[X_ANGLE + c], ref[kk, 2, c, 1] - x[X_RATE + c],
                           cfg[C_E_MAX + c], cfg[C_EDOT_MAX + c]):
            return LOST
    return RUNNING


@njit(inline="always", **_JIT)
def _guarded(angle, rate, amax, rmax):
    """Numerical guard on one channel: |angle| <= amax and |rate| <= rmax (NaN fails).
    (Helpers called in the hot loops take scalars only: an inlined helper with array
    arguments can cost numba an atomic reference-count pair per call.)"""
    return abs(angle) <= amax and abs(rate) <= rmax


@njit(inline="always", **_JIT)
def _in_control(e, ed, emax, edmax):
    """The loss-of-control rule on one channel (docs/model.md #26): |e| <= E, |e_dot| <= Edot."""
    return abs(e) <= emax and abs(ed) <= edmax


@njit(inline="always", **_JIT)
def _unbounded(z):
    """Numerical guard on one observer state: beyond 1e200 or non-finite (DIVERGED)."""
    return not (abs(z) < 1e200)


@njit(inline="always", **_JIT)
def _consts(cfg):
    """The P tuple (offsets ``P_*``) of the scalar configuration."""
    b0, b1, b2 = cfg[C_B0], cfg[C_B0 + 1], cfg[C_B0 + 2]
    i0, i1, i2 = cfg[C_I0], cfg[C_I0 + 1], cfg[C_I0 + 2]
    return (b0, b1, b2, 1.0 / b0, 1.0 / b1, 1.0 / b2, 1.0 / i0, 1.0 / i1, 1.0 / i2, i0, i1, i2,
            cfg[C_LIM0], cfg[C_LIM0 + 1], cfg[C_LIM0 + 2], cfg[C_GAMMA], cfg[C_P],
            cfg[C_ALPHA1], cfg[C_ALPHA2], cfg[C_DELTA])


@njit(inline="always", **_JIT)
def _flags(icfg):
    """The F tuple (offsets ``F_*``) of the integer configuration."""
    return (icfg[I_CTRL], icfg[I_MODE], icfg[I_SIG], icfg[I_FAST], icfg[I_OBS])


@njit(**_JIT)
def _advance_one(x, uh, acc, kst, g, nsteps, ref, gust, gi, cfg, icfg, rec, recording, work):
    """Advance one episode by up to nsteps steps; returns (status, step index reached)."""
    n = icfg[I_N]
    dt = cfg[C_DT]
    hold = icfg[I_HOLD]
    rk4 = icfg[I_INTEG] == INTEG_RK4
    mode = icfg[I_MODE]
    # scalar configuration as tuples: constants in registers inside the hot loop
    G = _gains(g, cfg[C_GAMMA])
    P = _consts(cfg)
    F = _flags(icfg)
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xs = work[4]
    q1 = work[5]
    q2 = work[6]
    q3 = work[7]
    q4 = work[8]
    uo = work[9]
    fo = work[10]
    gv = work[11]
    gkind = icfg[I_GUST]
    gstep = cfg[C_GUST_STEP]
    h2 = 0.5 * dt
    w = dt / 6.0
    k = kst
    kend = min(n, kst + nsteps)
    while k < kend:
        t = k * dt
        if mode == MODE_SAMPLED and k % hold == 0:  # digital controller: sample and hold
            _held_law(x, ref, k, 0, G, P, F, uh)
        for pt in range(3):
            _gust_at(gust, gi, gkind, gstep, dt, k, pt, gv, 3 * pt)
        _deriv(x, t, ref, k, 0, gv, G, P, F, uh, k1, q1, uo, fo)
        _sample(acc, k, uo, ref[k, 0, 0, 0] - x[X_ANGLE], ref[k, 0, 1, 0] - x[X_ANGLE + 1],
                ref[k, 0, 2, 0] - x[X_ANGLE + 2])
        if recording:
            _record(rec, k, t, ref, k, 0, x, fo, uo)
        if rk4:
            for i in range(NX):
                xs[i] = x[i] + h2 * k1[i]
            _deriv(xs, t + h2, ref, k, 1, gv, G, P, F, uh, k2, q2, uo, fo)
            for i in range(NX):
                xs[i] = x[i] + h2 * k2[i]
            _deriv(xs, t + h2, ref, k, 1, gv, G, P, F, uh, k3, q3, uo, fo)
            for i in range(NX):
                xs[i] = x[i] + dt * k3[i]
            _deriv(xs, t + dt, ref, k, 2, gv, G, P, F, uh, k4, q4, uo, fo)
            for i in range(NX):
                x[i] += w * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            for c in range(3):
                for j in range(NQ):
                    acc[NA * c + j] += w * (q1[NQ * c + j] + 2.0 * q2[NQ * c + j]
                                            + 2.0 * q3[NQ * c + j] + q4[NQ * c + j])
        else:
            for i in range(NX):
                x[i] += dt * k1[i]
            for c in range(3):
                for j in range(NQ):
                    acc[NA * c + j] += dt * q1[NQ * c + j]
        k += 1
        # numerical guard, then the loss-of-control rule: either ends the run at t_k
        st = _state_status(x, ref, k - 1, cfg)
        if st != RUNNING:
            acc[A_TDIV] = k * dt
            return st, k
    if k >= n:
        # final grid point t_N: one more evaluation for max|e|, max|u|, TV(u) and the trace
        if mode == MODE_SAMPLED and n % hold == 0:
            _held_law(x, ref, n - 1, 2, G, P, F, uh)
        _gust_at(gust, gi, gkind, gstep, dt, n - 1, 2, gv, 6)
        _deriv(x, n * dt, ref, n - 1, 2, gv, G, P, F, uh, k1, q1, uo, fo)
        _sample(acc, n, uo, ref[n - 1, 2, 0, 0] - x[X_ANGLE], ref[n - 1, 2, 1, 0] - x[X_ANGLE + 1],
                ref[n - 1, 2, 2, 0] - x[X_ANGLE + 2])
        if recording:
            _record(rec, n, n * dt, ref, n - 1, 2, x, fo, uo)
        acc[A_TDIV] = n * dt
        return DONE, k
    return RUNNING, k


@njit(**_JIT)
def _work():
    return np.zeros((12, NX + 3 * NQ))

# --- episode lanes ---------------------------------------------------------------------------
# Up to LANES episodes that stand at the same step advance in lockstep on one thread: every
# quantity of the step is a row of the work array W[row, lane], and each formula above is
# applied across the lanes in a loop over the lane index, which LLVM vectorizes (AVX2/AVX-512:
# 4-8 episodes per instruction) wherever the loop holds no call. The calls (libm tanh, pow) get
# loops of their own, so the lanes' independent calls overlap. Every lane performs exactly the
# operations of :func:`_advance_one`, in the same order: results are bit-identical to one
# episode at a time (tests/core/test_lanes.py), whatever the grouping.
LANES = 32
# below LANES_MIN lanes a group runs slower than one episode at a time (the loops run their
# scalar remainders): measured 0.56x at 2 lanes, 0.87x at 4, 1.13x at 8 (one thread, batch = group)
LANES_MIN = 8
W_X = 0  # state (NX rows), then the 4 stage derivatives, the stage state, the 4 stage integrands
W_K = W_X + NX
W_XS = W_K + 4 * NX
W_Q = W_XS + NX
W_ACC = W_Q + 4 * 3 * NQ  # accumulators (NACC rows)
W_G = W_ACC + NACC  # gain tuple of _gains (3 NG rows)
W_UH = W_G + 3 * NG  # held torque (3)
W_GV = W_UH + 3  # the step's gust torques (9)
W_U = W_GV + 9  # the stage's torques (3)
W_E, W_ED, W_TH, W_S, W_S2G, W_TH2 = (W_U + 3 + 3 * i for i in range(6))  # law temporaries (3)
NW = W_U + 3 + 18


@njit(**_JIT)
def _lane_law(W, nl, src, ref, kk, pt, P, F, dst):
    """Each lane's control torque of the three channels (unclamped) into rows dst .. dst + 2."""
    ctrl = F[F_CTRL]
    sig_mode = F[F_SIG]
    fast = F[F_FAST]
    for c in range(3):
        r = ref[kk, pt, c, 0]
        rd = ref[kk, pt, c, 1]
        rdd = ref[kk, pt, c, 2]
        z = src + X_Z + 3 * c
        g = W_G + NG * c
        inv_b = P[P_INV_B + c]
        if ctrl == CTRL_NFTSMC and fast == 1:
            # _law's fast path, split at its two shape functions
            for ln in range(nl):
                W[W_E + c, ln] = r - W[z, ln]
                W[W_ED + c, ln] = rd - W[z + 1, ln]
            for ln in range(nl):
                W[W_TH + c, ln] = _shape(W[W_ED + c, ln], sig_mode)
            for ln in range(nl):
                W[W_S + c, ln], W[W_S2G + c, ln] = _nft_surface(
                    W[W_E + c, ln], W[W_ED + c, ln], W[W_TH + c, ln], W[g + G_G1, ln])
            for ln in range(nl):
                W[W_TH2 + c, ln] = _shape(W[W_S + c, ln], sig_mode)
            for ln in range(nl):
                sv = W[W_S + c, ln]
                W[dst + c, ln] = _nft_torque(sv, math.sqrt(abs(sv)) * W[W_TH2 + c, ln],
                                             W[W_S2G + c, ln], W[z + 2, ln], rdd,
                                             W[g + G_G2, ln], W[g + G_G3, ln],
                                             W[g + G_INV_BG, ln], inv_b)
        else:
            for ln in range(nl):
                W[dst + c, ln] = _law(ctrl, W[z, ln], W[z + 1, ln], W[z + 2, ln], r, rd, rdd,
                                      W[g + G_G1, ln], W[g + G_G2, ln], W[g + G_G3, ln],
                                      W[g + G_INV_BG, ln], inv_b, P[P_GAMMA], P[P_P], sig_mode,
                                      fast == 1)


@njit(**_JIT)
def _lane_deriv(W, nl, src, dst, qo, t, ref, kk, pt, P, F):
    """:func:`_deriv` for every lane: state rows src, derivative rows dst, integrands rows qo,
    torques rows W_U."""
    mode = F[F_MODE]
    obs = F[F_OBS]
    if mode == MODE_CONTINUOUS or mode == MODE_RESIDUAL:
        _lane_law(W, nl, src, ref, kk, pt, P, F, W_U)
        if mode == MODE_RESIDUAL:
            for c in range(3):
                for ln in range(nl):
                    W[W_U + c, ln] += W[W_UH + c, ln]
        for c in range(3):
            lim = P[P_LIM + c]
            for ln in range(nl):
                W[W_U + c, ln] = _clamp(W[W_U + c, ln], lim)
    else:
        for c in range(3):
            lim = P[P_LIM + c]
            for ln in range(nl):
                W[W_U + c, ln] = _clamp(W[W_UH + c, ln], lim)
    gp = W_GV + 3 * pt
    xr = src + X_RATE
    dr = dst + X_RATE
    for ln in range(nl):
        W[dr, ln], W[dr + 1, ln], W[dr + 2, ln] = _accel(
            W[W_U, ln], W[W_U + 1, ln], W[W_U + 2, ln], W[xr, ln], W[xr + 1, ln],
            W[xr + 2, ln], W[gp, ln], W[gp + 1, ln], W[gp + 2, ln], P)
    for c in range(3):
        b = P[P_B + c]
        r = ref[kk, pt, c, 0]
        z = src + X_Z + 3 * c
        dz = dst + X_Z + 3 * c
        g = W_G + NG * c
        o = qo + NQ * c
        for ln in range(nl):
            acc = W[dr + c, ln]
            u = W[W_U + c, ln]
            W[dst + X_ANGLE + c, ln] = W[xr + c, ln]
            f = acc - b * u  # eq. (8)
            y = W[src + X_ANGLE + c, ln]
            z1 = W[z, ln]
            z2 = W[z + 1, ln]
            z3 = W[z + 2, ln]
            if obs == OBS_LESO:
                W[dz, ln], W[dz + 1, ln], W[dz + 2, ln] = _leso(
                    y, z1, z2, z3, b * u, W[g + G_L1, ln], W[g + G_L2, ln], W[g + G_L3, ln])
            else:
                W[dz, ln], W[dz + 1, ln], W[dz + 2, ln] = _eso(
                    y, z1, z2, z3, b * u, W[g + G_L1, ln], W[g + G_L2, ln], W[g + G_L3, ln], P)
            (W[o + A_ITSE, ln], W[o + A_ISE, ln], W[o + A_IE, ln], W[o + A_IAE, ln],
             W[o + A_SF, ln], W[o + A_SFH, ln], W[o + A_SFF, ln], W[o + A_SFHFH, ln],
             W[o + A_SFFH, ln]) = _integrands(t, r - y, f, z3)


@njit(inline="always", **_JIT)
def _lane_sample(W, nl, k, ref, kk, pt):
    """:func:`_sample` for every lane (errors from the state rows W_X, torques from W_U)."""
    for c in range(3):
        r = ref[kk, pt, c, 0]
        o = W_ACC + NA * c
        for ln in range(nl):
            e = abs(r - W[W_X + X_ANGLE + c, ln])
            if e > W[o + A_ME, ln]:
                W[o + A_ME, ln] = e
            au = abs(W[W_U + c, ln])
            if au > W[o + A_MAXU, ln]:
                W[o + A_MAXU, ln] = au
        if k > 0:
            for ln in range(nl):
                W[o + A_TVU, ln] += abs(W[W_U + c, ln] - W[W_ACC + A_UPREV + c, ln])
        for ln in range(nl):
            W[W_ACC + A_UPREV + c, ln] = W[W_U + c, ln]


@njit(**_JIT)
def _advance_lanes(x, uh, acc, k, status, gains, nsteps, ref, gust, gidx, cfg, icfg, rows, nl,
                   W):
    """Advance episodes ``rows[:nl]`` (RUNNING, all at the same step) by up to nsteps steps in
    lockstep; a lane whose run ends leaves the group at once (its row written back, the last
    lane moved into its place), the rest go on while there are LANES_MIN of them. Returns the
    number of lanes handed back RUNNING (their rows in ``rows[:nl]``, at the group's step)."""
    n = icfg[I_N]
    dt = cfg[C_DT]
    hold = icfg[I_HOLD]
    rk4 = icfg[I_INTEG] == INTEG_RK4
    mode = icfg[I_MODE]
    P = _consts(cfg)
    F = _flags(icfg)
    amax = cfg[C_ANGLE_MAX]
    rmax = cfg[C_RATE_MAX]
    gkind = icfg[I_GUST]
    gstep = cfg[C_GUST_STEP]
    ng = gust.shape[1]
    h2 = 0.5 * dt
    w = dt / 6.0
    kk = k[rows[0]]
    kend = min(n, kk + nsteps)
    for ln in range(nl):
        b = rows[ln]
        for i in range(NX):
            W[W_X + i, ln] = x[b, i]
        for i in range(NACC):
            W[W_ACC + i, ln] = acc[b, i]
        for c in range(3):
            W[W_UH + c, ln] = uh[b, c]
        G = _gains(gains[b], cfg[C_GAMMA])
        for i in range(3 * NG):
            W[W_G + i, ln] = G[i]
    while kk < kend and nl >= LANES_MIN:
        t = kk * dt
        if mode == MODE_SAMPLED and kk % hold == 0:
            _lane_law(W, nl, W_X, ref, kk, 0, P, F, W_UH)
        for pt in range(3):  # as in _advance_one
            j, interp, tg, x0, x1 = _gust_index(ng, gkind, gstep, dt, kk, pt)
            for ln in range(nl):
                gi = gidx[rows[ln]]
                for c in range(3):
                    f0 = gust[gi, j, c]
                    W[W_GV + 3 * pt + c, ln] = (_gust_lerp(f0, gust[gi, j + 1, c], tg, x0, x1)
                                                if interp else f0)
        _lane_deriv(W, nl, W_X, W_K, W_Q, t, ref, kk, 0, P, F)
        _lane_sample(W, nl, kk, ref, kk, 0)
        if rk4:
            for i in range(NX):
                for ln in range(nl):
                    W[W_XS + i, ln] = W[W_X + i, ln] + h2 * W[W_K + i, ln]
            _lane_deriv(W, nl, W_XS, W_K + NX, W_Q + 3 * NQ, t + h2, ref, kk, 1, P, F)
            for i in range(NX):
                for ln in range(nl):
                    W[W_XS + i, ln] = W[W_X + i, ln] + h2 * W[W_K + NX + i, ln]
            _lane_deriv(W, nl, W_XS, W_K + 2 * NX, W_Q + 6 * NQ, t + h2, ref, kk, 1, P, F)
            for i in range(NX):
                for ln in range(nl):
                    W[W_XS + i, ln] = W[W_X + i, ln] + dt * W[W_K + 2 * NX + i, ln]
            _lane_deriv(W, nl, W_XS, W_K + 3 * NX, W_Q + 9 * NQ, t + dt, ref, kk, 2, P, F)
            for i in range(NX):
                for ln in range(nl):
                    W[W_X + i, ln] += w * (W[W_K + i, ln] + 2.0 * W[W_K + NX + i, ln]
                                           + 2.0 * W[W_K + 2 * NX + i, ln]
                                           + W[W_K + 3 * NX + i, ln])
            for c in range(3):
                for j in range(NQ):
                    m = NQ * c + j
                    a = W_ACC + NA * c + j
                    for ln in range(nl):
                        W[a, ln] += w * (W[W_Q + m, ln] + 2.0 * W[W_Q + 3 * NQ + m, ln]
                                         + 2.0 * W[W_Q + 6 * NQ + m, ln]
                                         + W[W_Q + 9 * NQ + m, ln])
        else:
            for i in range(NX):
                for ln in range(nl):
                    W[W_X + i, ln] += dt * W[W_K + i, ln]
            for c in range(3):
                for j in range(NQ):
                    for ln in range(nl):
                        W[W_ACC + NA * c + j, ln] += dt * W[W_Q + NQ * c + j, ln]
        kk += 1
        # a lane whose run ends is written back and replaced by the last lane
        ln = 0
        while ln < nl:
            st = RUNNING  # _state_status of the lane
            for c in range(3):
                if not _guarded(W[W_X + X_ANGLE + c, ln], W[W_X + X_RATE + c, ln], amax, rmax):
                    st = DIVERGED
            for i in range(X_Z, NX):
                if _unbounded(W[W_X + i, ln]):
                    st = DIVERGED
            if st == RUNNING:
                for c in range(3):
                    if not _in_control(ref[kk - 1, 2, c, 0] - W[W_X + X_ANGLE + c, ln],
                                       ref[kk - 1, 2, c, 1] - W[W_X + X_RATE + c, ln],
                                       cfg[C_E_MAX + c], cfg[C_EDOT_MAX + c]):
                        st = LOST
            if st == RUNNING:
                ln += 1
                continue
            W[W_ACC + A_TDIV, ln] = kk * dt
            _lane_store(W, ln, rows[ln], x, uh, acc)
            status[rows[ln]] = st
            k[rows[ln]] = kk
            nl -= 1
            if ln < nl:
                for i in range(NW):
                    W[i, ln] = W[i, nl]
                rows[ln] = rows[nl]
    for ln in range(nl):
        _lane_store(W, ln, rows[ln], x, uh, acc)
        k[rows[ln]] = kk
    return nl


@njit(inline="always", **_JIT)
def _lane_store(W, ln, b, x, uh, acc):
    for i in range(NX):
        x[b, i] = W[W_X + i, ln]
    for i in range(NACC):
        acc[b, i] = W[W_ACC + i, ln]
    for c in range(3):
        uh[b, c] = W[W_UH + c, ln]



@njit(inline="always", **_JIT)
def _sequential(x, uh, acc, k, status, gains, nsteps, ref, gust, gidx, cfg, icfg, b0, b1):
    """Episodes b0 .. b1 - 1 one after another through :func:`_advance_one`."""
    rec = np.zeros((1, NREC))
    work = _work()
    for b in range(b0, b1):
        if status[b] == RUNNING:
            status[b], k[b] = _advance_one(x[b], uh[b], acc[b], k[b], gains[b], nsteps, ref,
                                           gust, gidx[b], cfg, icfg, rec, False, work)


@njit(**_JIT)
def _advance_range(x, uh, acc, k, status, gains, nsteps, ref, gust, gidx, cfg, icfg, b0, b1):
    """Episodes b0 .. b1 - 1 by up to nsteps steps each.

    Consecutive RUNNING episodes at the same step go in groups of LANES_MIN .. LANES lanes
    (:func:`_advance_lanes`); fewer, and whatever a group hands back (its last LANES_MIN - 1
    lanes, and every finished run's final grid point t_N), go one at a time through
    :func:`_advance_one`. The results do not depend on the grouping.
    """
    if b1 - b0 < LANES_MIN:
        _sequential(x, uh, acc, k, status, gains, nsteps, ref, gust, gidx, cfg, icfg, b0, b1)
        return
    rec = np.zeros((1, NREC))
    work = _work()
    rows = np.empty(LANES, dtype=np.int64)
    W = np.empty((NW, LANES))
    n = icfg[I_N]
    b = b0
    while b < b1:
        if status[b] != RUNNING:
            b += 1
            continue
        nl = 1
        rows[0] = b
        e = b + 1
        while e < b1 and nl < LANES and (status[e] != RUNNING or k[e] == k[b]):
            if status[e] == RUNNING:
                rows[nl] = e
                nl += 1
            e += 1
        target = min(n, k[b] + nsteps)
        if nl >= LANES_MIN:
            nl = _advance_lanes(x, uh, acc, k, status, gains, target - k[b], ref, gust, gidx,
                                cfg, icfg, rows, nl, W)
        for ln in range(nl):  # to the target step, and the final grid point if it is t_N
            r = rows[ln]
            status[r], k[r] = _advance_one(x[r], uh[r], acc[r], k[r], gains[r], target - k[r],
                                           ref, gust, gidx[r], cfg, icfg, rec, False, work)
        b = e


@njit(parallel=True, **_JIT)
def advance(x, uh, acc, k, status, gains, nsteps, ref, gust, gidx, cfg, icfg, nchunks):
    """Advance a batch of episodes by nsteps steps each, in parallel over ``nchunks`` chunks.

    Call it with ``numba.set_parallel_chunksize(1)`` (as ``Simulator`` does) and chunks are
    handed out one at a time, so a thread whose core is busy with another process takes fewer
    of them; results never depend on the schedule.
    """
    nb = x.shape[0]
    for ch in prange(nchunks):
        b0 = (ch * nb) // nchunks
        b1 = ((ch + 1) * nb) // nchunks
        _advance_range(x, uh, acc, k, status, gains, nsteps, ref, gust, gidx, cfg, icfg, b0, b1)


@njit(**_JIT)
def advance_serial(x, uh, acc, k, status, gains, nsteps, ref, gust, gidx, cfg, icfg):
    """Same as :func:`advance` on the calling thread (lowest call overhead: the env's path)."""
    _advance_range(x, uh, acc, k, status, gains, nsteps, ref, gust, gidx, cfg, icfg, 0, x.shape[0])


@njit(**_JIT)
def advance_sequential(x, uh, acc, k, status, gains, nsteps, ref, gust, gidx, cfg, icfg):
    """:func:`advance_serial` without lanes: one episode after another through
    :func:`_advance_one` (the single env's path, and the baseline the tests and
    ``quadatt bench`` hold the lanes against)."""
    _sequential(x, uh, acc, k, status, gains, nsteps, ref, gust, gidx, cfg, icfg, 0, x.shape[0])


@njit(**_JIT)
def run_traced(x, uh, acc, k, status, gains, ref, gust, gidx, cfg, icfg, rec):
    """Run one episode (row 0) to the end, recording the trace at every grid point into rec."""
    work = _work()
    st, kb = _advance_one(x[0], uh[0], acc[0], k[0], gains[0], icfg[I_N], ref, gust, gidx[0],
                          cfg, icfg, rec, True, work)
    status[0] = st
    k[0] = kb


@njit(**_JIT)
def sample_gust(nodes, gi, kind, step, dt, n):
    """The gust torques (n, 3 points, 3 channels) the kernel sees for scenario row ``gi``:
    :func:`_gust_at` at every step (the tests hold it against ``gusts.gust_table``)."""
    out = np.empty((n, 3, 3))
    row = np.empty(3)
    for k in range(n):
        for pt in range(3):
            _gust_at(nodes, gi, kind, step, dt, k, pt, row, 0)
            for c in range(3):
                out[k, pt, c] = row[c]
    return out
