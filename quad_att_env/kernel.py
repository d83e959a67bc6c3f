"""The one compiled closed-loop kernel: plant eq. (2) + observer + control law + online metrics.

Every path of the project (``Task.evaluate``, ``Task.simulate``, the Gymnasium env, the paper
reproductions) calls :func:`advance_serial` / :func:`advance_sequential` / :func:`run_traced` below,
or :func:`advance_range` on several threads through :func:`quad_att_env.crew.advance`; the only
other copy of these equations is the readable plain-Python reference in :mod:`quad_att_env.pyref`,
which the tests hold this kernel against.

Layouts (all float64 unless noted)
----------------------------------
``x``      (B, NX)   state: angles phi, theta, psi [rad] at ``X_ANGLE + c``; rates [rad/s] at
                     ``X_RATE + c``; observer z[c, i] (i = 0, 1, 2) at ``X_Z + 3 c + i``; the
                     applied torque [N m] at ``X_TAU + c`` (a state only with the actuator lag
                     ``motor_tau`` on, docs/model.md #28; else it stays 0); the transport
                     delay's queue (``delay_steps`` d > 0, docs/model.md #29): slot j < d,
                     channel c at ``X_Q + 3 j + c``, the torques [N m] the sampled law
                     commanded d - j samples ago, slot 0 applied now (else it stays 0).
``uh``     (B, 3)    held torque [N m] (sampled law or external torque modes): with the delay
                     on, the command of the last sample, which the plant sees d samples later.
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
``noise``  (S, N, 3) measurement noise [rad] on the angles the observer sees [scenario, step,
           channel], held over each step (``sensor_noise``, docs/model.md #30); with the noise
           off (``icfg[I_NOISE]`` 0) any (S, >= 1, 3) array, never read.
``plant``  (S, NPL) the randomized plant of each scenario (``randomize``, docs/model.md #32):
           inertia [kg m^2] at ``PL_I + c``, its inverse at ``PL_INV_I + c``, actuator gain at
           ``PL_KG + c``; with it off (``icfg[I_RAND]`` 0) any (S, NPL) array, never read.
``gidx``   (B,) int64 scenario row of ``gust``, ``noise`` and ``plant`` for each episode.
``cfg``/``icfg`` scalar configuration, indices ``C_*`` / ``I_*`` below.
These thirteen arrays travel together as one :data:`Batch` (x, uh, acc, k, status, gains,
gidx: the episodes' own rows; then ref, gust, noise, plant, cfg, icfg: what they share), into
every entry point and through the kernel.

The true lumped disturbance of eq. (8) is ``f = angle_ddot - b_nom u`` (coupling + gust +
inertia mismatch, and the actuator gain's error when the plant is randomized), evaluated at each
stage.

Batches run in *lanes* (the ``_lane_*`` functions, :data:`LANES_MIN` to :data:`LANES` episodes
at a time): the episodes at the same step advance in lockstep on one thread, each formula
applied across them in a loop that LLVM vectorizes. The lanes call the same scalar helpers as
:func:`_advance_one`, in the same order, so their numbers are bit-identical to one episode at a
time (tests/core/test_lanes.py); a lone episode (the single env) takes :func:`_advance_one`
directly. tanh is :func:`_tanh`, our own branch-free arithmetic (libm's is a call, which keeps a
loop scalar), in both paths.

Entry points, each taking a :data:`Batch` first: :func:`quad_att_env.crew.advance` (on
threads), :func:`advance_serial`, :func:`run_traced` and :func:`advance_sequential` (one at a
time, the baseline of the lanes). They call two compiled functions, :func:`advance_range` (lanes
and one at a time, traces) and :func:`sequential_range` (one at a time, also the env's step),
which take the batch as a plain tuple in :data:`Batch`'s order: numba types a tuple of arrays in
its C dispatcher, a namedtuple through Python (about 0.8 us more a call). Numba re-optimizes
every compiled entry point with all it calls, so the lanes are reached through one entry
point only.
"""
from __future__ import annotations

import contextlib
import math
from collections import namedtuple

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from ._jitcache import CACHE
from .gusts import GUST_DENSE, GUST_HOLD, HOLD_EPS

X_ANGLE, X_RATE, X_Z = 0, 3, 6  # offsets in a state row
NXP = 15  # the plant's and observers' part of a state row: angles, rates, z
X_TAU = NXP  # applied torques (actuator lag, docs/model.md #28), integrated only when it is on
X_Q = X_TAU + 3  # the transport delay's queue (docs/model.md #29), shifted once per sample
DELAY_MAX = 32  # the queue's room: at most 32 control periods of delay
NX = X_Q + 3 * DELAY_MAX
NA = 12  # per-channel accumulator stride
A_ITSE, A_ISE, A_IE, A_IAE, A_SF, A_SFH, A_SFF, A_SFHFH, A_SFFH, A_ME, A_MAXU, A_TVU = range(NA)
A_UPREV = 3 * NA
A_TDIV = A_UPREV + 3
NACC = A_TDIV + 1
NQ = 9  # integrands per channel: laid out as the first NQ accumulators (A_ITSE .. A_SFFH)
# trace columns: t, r[3], angle[3], rate[3], z[9], f[3], u[3] (commanded), applied torque[3],
# measured angle[3] (what the observer sees: the angle plus the sensor noise)
R_T, R_REF, R_ANGLE, R_RATE, R_Z, R_F, R_U, R_TAU, R_Y = 0, 1, 4, 7, 10, 19, 22, 25, 28
NREC = 31

# status: DIVERGED is the numerical guard (exploding or non-finite state), LOST the
# loss-of-control rule (a channel's tracking error or its rate beyond its bound, docs/model.md #26)
RUNNING, DONE, DIVERGED, LOST = 0, 1, 2, 3

# cfg indices; C_E_MAX, C_EDOT_MAX: per-channel loss-of-control bounds on |e| [rad] and
# |e_dot| [rad/s] (inf: no such rule)
C_DT, C_B0, C_I0, C_LIM0, C_GAMMA, C_P, C_ALPHA1, C_ALPHA2, C_DELTA, C_ANGLE_MAX, C_RATE_MAX = (
    0, 1, 4, 7, 10, 11, 12, 13, 14, 15, 16)
C_GUST_STEP = 17
C_E_MAX, C_EDOT_MAX = 18, 21
C_INV_TAU = 24  # per channel 1 / motor_tau [1/s] (0: no actuator lag, docs/model.md #28)
NCFG = 27
# icfg indices; I_LAG: 1 when the actuator lag is on; I_DELAY: the transport delay d in control
# periods (0: off; > 0 only with MODE_SAMPLED, docs/model.md #29); I_NOISE: 1 when the sensor
# noise is on (docs/model.md #30); I_RAND: 1 when each scenario's plant is randomized
# (docs/model.md #32)
(I_N, I_CTRL, I_OBS, I_INTEG, I_MODE, I_SIG, I_FAST, I_HOLD, I_GUST, I_LAG, I_DELAY,
 I_NOISE, I_RAND) = range(13)
NICFG = 13
# plant row offsets (the randomized plant of a scenario, docs/model.md #32): inertia, its
# inverse, actuator gain, 3 channels each
PL_I, PL_INV_I, PL_KG = 0, 3, 6
NPL = 9

# P: per-episode physical constants as one tuple (registers in the hot loop), 3 channels each
# where plural: b, 1/b, 1/I, I, torque limit; then gamma, p, ESO alpha1, alpha2, delta; then
# 1 / motor_tau (3); then the actuator gains (3; 1 unless the plant is randomized, and read
# only then).
P_B, P_INV_B, P_INV_I, P_I, P_LIM, P_GAMMA, P_P, P_ALPHA1, P_ALPHA2, P_DELTA, P_INV_TAU = (
    0, 3, 6, 9, 12, 15, 16, 17, 18, 19, 20)
P_KG = 23
# G: per-channel gain tuple of :func:`_gains`, stride NG: w_o, observer gains l1..l3 (eq. 14),
# the law's gains g1..g3 after w_o, and 1/(g1 gamma).
G_WO, G_L1, G_L2, G_L3, G_G1, G_G2, G_G3, G_INV_BG = range(8)
NG = 8
# F: integer flags tuple
F_CTRL, F_MODE, F_SIG, F_FAST, F_OBS, F_LAG, F_DELAY, F_NOISE, F_RAND = range(9)

CTRL_NFTSMC, CTRL_SMC, CTRL_LADRC = 0, 1, 2
OBS_LESO, OBS_ESO = 0, 1
INTEG_RK4, INTEG_EULER = 0, 1
# MODE_RESIDUAL: the continuous law plus the held torque ``uh`` (a learned residual), clamped
MODE_CONTINUOUS, MODE_SAMPLED, MODE_TORQUE, MODE_RESIDUAL = 0, 1, 2, 3
SIG_TANH, SIG_SIGN = 0, 1

_JIT = dict(cache=CACHE, fastmath=False, error_model="numpy", nogil=True)

#: The arrays of a batch as the kernel passes them around (the layouts above): the episodes'
#: own rows, then what they share.
Batch = namedtuple("Batch", ("x", "uh", "acc", "k", "status", "gains", "gidx", "ref", "gust",
                             "noise", "plant", "cfg", "icfg"))


# --- tanh --------------------------------------------------------------------------------------
# tanh(x) = (e^y - 1) / (e^y + 1), y = 2|x|, sign restored at the end. e^y = 2^k e^r with
# k = round(y / ln 2), r = y - k ln 2 (Cody-Waite: ln 2 in two parts, k ln2_hi exact), and
# e^r = (2 + r + R) / (2 - r + R), R = r^2 P(r^2), the rational form of fdlibm's e_exp.c (its
# P1..P5, |error| < 2^-59 on |r| <= ln2 / 2). Written out, tanh = num / den with
#   num = 2 (s - 1) + (r (s + 1) + R (s - 1)),  den = 2 (s + 1) + (r (s - 1) + R (s + 1)),
# s = 2^k: one division, no cancellation (at k = 0, num = 2 r exactly), no branch. Max error
# 2.4 ulp against mpmath (tests/core/test_tanh.py); y is capped at 40, where tanh is 1 to
# the last bit. The rounding of k uses the 1.5 * 2^52 shifter, whose low bits then hold k.
TANH_Y_MAX = 40.0
_SHIFTER = 6755399441055744.0  # 1.5 * 2^52: y / ln2 + _SHIFTER rounds y / ln2 to an integer
_INV_LN2 = 1.44269504088896338700e+00
_LN2_HI = 6.93147180369123816490e-01  # ln 2 to 32 bits: k * _LN2_HI is exact for k < 2^21
_LN2_LO = 1.90821492927058770002e-10
_EXP_P1 = 1.66666666666666019037e-01
_EXP_P2 = -2.77777777770155933842e-03
_EXP_P3 = 6.61375632143793436117e-05
_EXP_P4 = -1.65339022054652515390e-06
_EXP_P5 = 4.13813679705723846039e-08


@intrinsic
def _pow2_shifted(typingctx, sh):
    """2^k as a float64 for ``sh = k + 1.5 * 2^52`` (0 <= k < 3072): the low bits of ``sh``
    hold k, so ``(bits(sh) + 1023) << 52`` is the IEEE pattern of 2^k (integer operations
    LLVM vectorizes, where ``math.ldexp`` would be a call)."""
    def codegen(context, builder, signature, args):
        i64 = ir.IntType(64)
        bits = builder.bitcast(args[0], i64)
        bits = builder.shl(builder.add(bits, ir.Constant(i64, 1023)), ir.Constant(i64, 52))
        return builder.bitcast(bits, ir.DoubleType())
    return types.float64(types.float64), codegen


@njit(inline="always", **_JIT)
def _tanh(x):
    """tanh(x), branch-free (see the notes above); NaN gives NaN, +-inf +-1, -0.0 -0.0."""
    y = 2.0 * abs(x)
    y = TANH_Y_MAX if y > TANH_Y_MAX else y  # NaN stays NaN
    sh = y * _INV_LN2 + _SHIFTER
    kf = sh - _SHIFTER
    r = (y - kf * _LN2_HI) - kf * _LN2_LO
    t = r * r
    t2 = t * t
    rr = t * ((_EXP_P1 + t * _EXP_P2) + t2 * ((_EXP_P3 + t * _EXP_P4) + t2 * _EXP_P5))
    s = _pow2_shifted(sh)
    sm = s - 1.0
    sp = s + 1.0
    num = 2.0 * sm + (r * sp + rr * sm)
    den = 2.0 * sp + (r * sm + rr * sp)
    return math.copysign(num / den, x)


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
        return _tanh(v)
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@njit(inline="always", **_JIT)
def _sig(v, a, fast_sqrt, sig_mode):
    """sig(v)^a = |v|^a tanh(v) (eq. 25, Remark 6) or |v|^a sign(v) (docs/model.md #11 option)."""
    av = abs(v)
    mag = math.sqrt(av) if fast_sqrt else av ** a
    return mag * _shape(v, sig_mode)


@njit(inline="always", **_JIT)
def _nft_torque(s, sig_p, sig_2g, z3, rdd, g2, g3, inv_bg, inv_b):
    """eq. (26)-(29): u from the surface s, sig(s)^p and sig(e_dot)^(2 - gamma)."""
    u_e = sig_2g * inv_bg + rdd - z3  # eq. (26), docs/model.md #12: -x3hat
    u_r = g2 * s + g3 * sig_p  # eq. (28)
    return (u_e + u_r) * inv_b  # eq. (29)


@njit(inline="always", **_JIT)
def _nftsmc_fast(e, ed, z3, rdd, beta, g2, g3, inv_bg, inv_b, sig_mode):
    """NFTSMC torque, eq. (25)-(29), for gamma = 1.5, p = 0.5 (sqrt instead of pow); e, ed:
    the tracking error and its rate against the observer (docs/model.md #10)."""
    aed = abs(ed)
    sq = math.sqrt(aed)
    th = _shape(ed, sig_mode)
    s = e + beta * (aed * sq * th)  # eq. (25), sig(e_dot)^gamma = |e_dot| sqrt|e_dot| th
    return _nft_torque(s, _sig(s, 0.5, True, sig_mode), sq * th, z3, rdd, g2, g3, inv_bg, inv_b)


@njit(inline="always", **_JIT)
def _nftsmc_pow(e, ed, z3, rdd, beta, g2, g3, inv_bg, inv_b, gamma, p, sig_mode):
    """NFTSMC torque, eq. (25)-(29), any gamma and p."""
    s = e + beta * _sig(ed, gamma, False, sig_mode)  # eq. (25)
    return _nft_torque(s, _sig(s, p, False, sig_mode), _sig(ed, 2.0 - gamma, False, sig_mode),
                       z3, rdd, g2, g3, inv_bg, inv_b)


@njit(inline="always", **_JIT)
def _smc(z1, z2, z3, r, rd, rdd, c, k, inv_b):
    """eq. (55) with docs/model.md #15: e = x1hat - x_r, S = e_dot + c e."""
    e = z1 - r
    ed = z2 - rd
    S = ed + c * e
    return (-k * S - c * ed + rdd - z3) * inv_b


@njit(inline="always", **_JIT)
def _ladrc(z1, z2, z3, r, wc, inv_b):
    """LADRC eq. (56), docs/model.md #16: u = (w_c^2 (x_r - x1hat) - 2 w_c x2hat - x3hat)/b."""
    return (wc * wc * (r - z1) - 2.0 * wc * z2 - z3) * inv_b


@njit(inline="always", **_JIT)
def _law(ctrl, z1, z2, z3, r, rd, rdd, g1, g2, g3, inv_bg, inv_b, gamma, p, sig_mode, fast):
    """Control torque of one channel from the observer state and the reference.

    (g1, g2, g3) are the channel's gains after w_o; inv_b = 1/b; inv_bg = 1/(beta gamma).
    """
    if ctrl == CTRL_NFTSMC:
        # eq. (25)-(29), docs/model.md #10 (e = x_r - x1hat, e_dot = x_r_dot - x2hat), #12, #13
        if fast:
            return _nftsmc_fast(r - z1, rd - z2, z3, rdd, g1, g2, g3, inv_bg, inv_b, sig_mode)
        return _nftsmc_pow(r - z1, rd - z2, z3, rdd, g1, g2, g3, inv_bg, inv_b, gamma, p,
                           sig_mode)
    if ctrl == CTRL_SMC:
        return _smc(z1, z2, z3, r, rd, rdd, g1, g2, inv_b)
    return _ladrc(z1, z2, z3, r, g1, inv_b)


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
def _accel(u0, u1, u2, p, q, r, d0, d1, d2, P):
    """eq. (2): angular accelerations from the torques, the rates p, q, r and the gust torques
    d (N m; d_i of eq. (7) times I), with the inertia of P."""
    return _accel_i(u0, u1, u2, p, q, r, d0, d1, d2, P[P_I], P[P_I + 1], P[P_I + 2],
                    P[P_INV_I], P[P_INV_I + 1], P[P_INV_I + 2])


@njit(inline="always", **_JIT)
def _accel_i(u0, u1, u2, p, q, r, d0, d1, d2, ixx, iyy, izz, inv_x, inv_y, inv_z):
    """:func:`_accel` with the inertia (ixx, iyy, izz) and its inverse given (the lanes' rows
    of a randomized plant, docs/model.md #32)."""
    return ((u0 + q * r * (iyy - izz) + d0) * inv_x,
            (u1 + p * r * (izz - ixx) + d1) * inv_y,
            (u2 + p * q * (ixx - iyy) + d2) * inv_z)


@njit(inline="always", **_JIT)
def _leso(y, z1, z2, z3, bu, l1, l2, l3):
    """eq. (13)-(15): LESO derivative, L = (3 w_o, 3 w_o^2, w_o^3), y = angle (docs/model.md
    #8, #9); bu = b u."""
    ey = y - z1
    return z2 + l1 * ey, z3 + bu + l2 * ey, l3 * ey


@njit(inline="always", **_JIT)
def _eso(y, z1, z2, z3, bu, l1, l2, l3, alpha1, alpha2, delta):
    """eq. (53)-(54), docs/model.md #17: ESO derivative, beta = (3 w_o, 3 w_o^2, w_o^3),
    b0 = b; bu = b u."""
    e = z1 - y
    return (z2 - l1 * e, z3 - l2 * _fal(e, alpha1, delta) + bu, -l3 * _fal(e, alpha2, delta))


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
def _running_max(m, v):
    """max(m, v) as the per-sample metrics take it (m kept when v is NaN)."""
    return v if v > m else m


@njit(inline="always", **_JIT)
def _rk4_sum(s, k):
    """The RK4 sum of the stage slopes so far plus a midpoint stage's (weight 2)."""
    return s + 2.0 * k


@njit(inline="always", **_JIT)
def _rk4_end(x, s, k4, w):
    """x + dt / 6 (k1 + 2 k2 + 2 k3 + k4), with s = k1 + 2 k2 + 2 k3 and w = dt / 6."""
    return x + w * (s + k4)


@njit(inline="always", **_JIT)
def _channel_status(angle, rate, z1, z2, z3, e, ed, amax, rmax, emax, edmax):
    """One channel's part of the status after a step (the state at its end t_(k+1)).

    DIVERGED, the numerical guard: |angle| beyond amax, |rate| beyond rmax, or an observer
    state beyond 1e200 or non-finite (NaN fails every test). LOST, the loss-of-control rule
    (docs/model.md #26): the tracking error e = r - angle beyond emax or its rate
    e_dot = r_dot - angle_dot beyond edmax, r and r_dot being the step end's left limits.
    Else RUNNING. (Helpers called in the hot loops take scalars only: an inlined helper with
    array arguments can cost numba an atomic reference-count pair per call.)
    """
    if not (abs(angle) <= amax and abs(rate) <= rmax and abs(z1) < 1e200 and abs(z2) < 1e200
            and abs(z3) < 1e200):
        return DIVERGED
    if not (abs(e) <= emax and abs(ed) <= edmax):
        return LOST
    return RUNNING


@njit(inline="always", **_JIT)
def _worse(s1, s2):
    """The status of a run from its channels' (RUNNING, DIVERGED or LOST): the numerical
    guard first, then the loss of control."""
    if s1 == DIVERGED or s2 == DIVERGED:
        return DIVERGED
    return LOST if s1 == LOST or s2 == LOST else RUNNING


@njit(inline="always", **_JIT)
def _consts(cfg):
    """The P tuple (offsets ``P_*``) of the scalar configuration."""
    i0, i1, i2 = cfg[C_I0], cfg[C_I0 + 1], cfg[C_I0 + 2]
    return _consts_of(cfg, i0, i1, i2, 1.0 / i0, 1.0 / i1, 1.0 / i2, 1.0, 1.0, 1.0)


@njit(inline="always", **_JIT)
def _consts_plant(cfg, plant, gi):
    """The P tuple of an episode whose plant is randomized (docs/model.md #32): the inertia,
    its inverse and the actuator gains of row ``gi`` of ``plant``."""
    return _consts_of(cfg, plant[gi, PL_I], plant[gi, PL_I + 1], plant[gi, PL_I + 2],
                      plant[gi, PL_INV_I], plant[gi, PL_INV_I + 1], plant[gi, PL_INV_I + 2],
                      plant[gi, PL_KG], plant[gi, PL_KG + 1], plant[gi, PL_KG + 2])


@njit(inline="always", **_JIT)
def _consts_of(cfg, i0, i1, i2, v0, v1, v2, k0, k1, k2):
    """The P tuple with the plant's inertia (i), its inverse (v) and actuator gains (k)."""
    b0, b1, b2 = cfg[C_B0], cfg[C_B0 + 1], cfg[C_B0 + 2]
    return (b0, b1, b2, 1.0 / b0, 1.0 / b1, 1.0 / b2, v0, v1, v2, i0, i1, i2,
            cfg[C_LIM0], cfg[C_LIM0 + 1], cfg[C_LIM0 + 2], cfg[C_GAMMA], cfg[C_P],
            cfg[C_ALPHA1], cfg[C_ALPHA2], cfg[C_DELTA], cfg[C_INV_TAU], cfg[C_INV_TAU + 1],
            cfg[C_INV_TAU + 2], k0, k1, k2)


@njit(inline="always", **_JIT)
def _flags(icfg):
    """The F tuple (offsets ``F_*``) of the integer configuration."""
    return (icfg[I_CTRL], icfg[I_MODE], icfg[I_SIG], icfg[I_FAST], icfg[I_OBS], icfg[I_LAG],
            icfg[I_DELAY], icfg[I_NOISE], icfg[I_RAND])


# --- one episode at a time ---------------------------------------------------------------------
# work rows of _advance_one: stage s's slope of the state's first NXP entries, then the
# integrands (3 NQ), then the slope of the applied torques (3, at WK_TAU) in row s (s < 4); then
# the stage state, the stage torques u, the disturbance f, the step's gust torques and, with the
# transport delay on, the torques the plant sees over the step (the queue's head, clamped); with
# the sensor noise on, the step's noise on the measured angles
WK_XS, WK_U, WK_F, WK_GV, WK_UA, WK_NS = 4, 5, 6, 7, 8, 9
NWK = 10
WK_TAU = NXP + 3 * NQ
NWKC = WK_TAU + 3  # columns of a work row


@njit(inline="always", **_JIT)
def _stage_h(s, dt):
    """RK4 stage s's offset in time and its state's step from x: 0, dt/2, dt/2, dt."""
    return 0.0 if s == 0 else (0.5 * dt if s < 3 else dt)


@njit(inline="always", **_JIT)
def _deriv(x, t, ref, kk, pt, gv, G, P, F, uh, wk, s, uo, fo):
    """Closed-loop derivative at time t (step kk, point pt) into row s of wk (the slope in
    columns 0 .. NXP - 1, the integrands after them, the applied torques' slope at WK_TAU);
    also u (the commanded torque, clamped) and f.

    With the transport delay on (``F[F_DELAY]`` = d > 0, docs/model.md #29) the torque that
    reaches the actuators is the command of d samples ago, ``wk[WK_UA]`` (the queue's head,
    clamped); else the command. With the actuator lag on (``F[F_LAG]``, docs/model.md #28) the
    plant sees the applied torque, the state x[X_TAU + c], which follows the torque that
    reaches the actuators: tau_dot = (u - tau) / motor_tau; else it sees that torque. The
    observer and f always see the command (and the X_TAU entries are neither read nor written
    with the lag off). With the sensor noise on (``F[F_NOISE]``, docs/model.md #30) the
    observer's measurement y is the angle plus the step's noise ``wk[WK_NS]``; else the angle.
    With the plant randomized (``F[F_RAND]``, docs/model.md #32) the actuators scale what the
    plant sees by their gains ``P[P_KG + c]``, and P holds the episode's inertia.

    ``gv``: the step's gust torques, point ``pt`` channel ``c`` at ``3 pt + c`` (_gust_at).
    G: gain tuple of :func:`_gains` (offsets ``NG c + G_*``); P: physical constants (offsets
    ``P_*``); F: integer flags (offsets ``F_*``).
    """
    ctrl, mode, sig_mode, fast, obs, lag, delay, noise, rand = F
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
    if delay > 0:  # docs/model.md #29
        ua0, ua1, ua2 = wk[WK_UA, 0], wk[WK_UA, 1], wk[WK_UA, 2]
    else:
        ua0, ua1, ua2 = uo[0], uo[1], uo[2]
    if lag:  # docs/model.md #28
        wk[s, WK_TAU] = (ua0 - x[X_TAU]) * P[P_INV_TAU]
        wk[s, WK_TAU + 1] = (ua1 - x[X_TAU + 1]) * P[P_INV_TAU + 1]
        wk[s, WK_TAU + 2] = (ua2 - x[X_TAU + 2]) * P[P_INV_TAU + 2]
        ua0, ua1, ua2 = x[X_TAU], x[X_TAU + 1], x[X_TAU + 2]
    if rand:  # docs/model.md #32: the actuators' gains
        ua0, ua1, ua2 = ua0 * P[P_KG], ua1 * P[P_KG + 1], ua2 * P[P_KG + 2]
    a0, a1, a2 = _accel(ua0, ua1, ua2, x[X_RATE], x[X_RATE + 1], x[X_RATE + 2], gv[gp],
                        gv[gp + 1], gv[gp + 2], P)
    for c in range(3):
        acc = a0 if c == 0 else (a1 if c == 1 else a2)
        wk[s, X_ANGLE + c] = x[X_RATE + c]
        wk[s, X_RATE + c] = acc
        b = P[P_B + c]
        f = acc - b * uo[c]  # true lumped disturbance, eq. (8) (the lag's share included)
        fo[c] = f
        z = X_Z + 3 * c
        g = NG * c
        z1 = x[z]
        z2 = x[z + 1]
        z3 = x[z + 2]
        y = x[X_ANGLE + c] + wk[WK_NS, c] if noise else x[X_ANGLE + c]  # docs/model.md #30
        if obs == OBS_LESO:
            wk[s, z], wk[s, z + 1], wk[s, z + 2] = _leso(y, z1, z2, z3, b * uo[c],
                                                         G[g + G_L1], G[g + G_L2], G[g + G_L3])
        else:
            wk[s, z], wk[s, z + 1], wk[s, z + 2] = _eso(y, z1, z2, z3, b * uo[c],
                                                        G[g + G_L1], G[g + G_L2], G[g + G_L3],
                                                        P[P_ALPHA1], P[P_ALPHA2], P[P_DELTA])
        o = NXP + NQ * c
        (wk[s, o + A_ITSE], wk[s, o + A_ISE], wk[s, o + A_IE], wk[s, o + A_IAE],
         wk[s, o + A_SF], wk[s, o + A_SFH], wk[s, o + A_SFF], wk[s, o + A_SFHFH],
         wk[s, o + A_SFFH]) = _integrands(t, ref[kk, pt, c, 0] - x[X_ANGLE + c], f, z3)


@njit(inline="always", **_JIT)
def _sample(acc, k, uo, e0, e1, e2):
    """Per-sample metrics at a grid point: max|e|, max|u|, total variation of u."""
    for c in range(3):
        o = NA * c
        e = e0 if c == 0 else (e1 if c == 1 else e2)
        acc[o + A_ME] = _running_max(acc[o + A_ME], abs(e))
        acc[o + A_MAXU] = _running_max(acc[o + A_MAXU], abs(uo[c]))
        if k > 0:
            acc[o + A_TVU] += abs(uo[c] - acc[A_UPREV + c])
        acc[A_UPREV + c] = uo[c]


@njit(inline="always", **_JIT)
def _record(rec, k, t, ref, kk, pt, x, fo, uo, F, ua, ns, P):
    """The trace at grid point k; the applied torque column is the lag's state, else the
    delayed torque ``ua``, else the command, times the actuator gains of a randomized plant;
    the measured angle is the angle plus the noise ``ns`` of step kk, else the angle."""
    lag, delay, noise, rand = F[F_LAG] == 1, F[F_DELAY], F[F_NOISE] == 1, F[F_RAND] == 1
    rec[k, R_T] = t
    for c in range(3):
        rec[k, R_REF + c] = ref[kk, pt, c, 0]
        rec[k, R_ANGLE + c] = x[X_ANGLE + c]
        rec[k, R_RATE + c] = x[X_RATE + c]
        rec[k, R_F + c] = fo[c]
        rec[k, R_U + c] = uo[c]
        v = x[X_TAU + c] if lag else (ua[c] if delay > 0 else uo[c])
        rec[k, R_TAU + c] = v * P[P_KG + c] if rand else v
        rec[k, R_Y + c] = x[X_ANGLE + c] + ns[c] if noise else x[X_ANGLE + c]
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
def _shift_queue(x, uh, d):
    """The transport delay's queue at a control sample (docs/model.md #29): every slot moves
    one towards the head (slot 0, the oldest, drops out) and the last sample's command ``uh``
    joins at slot d - 1, before the law overwrites it."""
    for j in range(d - 1):
        for c in range(3):
            x[X_Q + 3 * j + c] = x[X_Q + 3 * (j + 1) + c]
    for c in range(3):
        x[X_Q + 3 * (d - 1) + c] = uh[c]


@njit(inline="always", **_JIT)
def _control_step(x, uh, ua, ref, kk, pt, G, P, F, sample, delay):
    """The digital controller at the start of a step: at a control sample (``sample``) the
    delay's queue shifted (:func:`_shift_queue`) and the law sampled and held; with the delay
    on, what reaches the actuators over the step into ``ua``: the queue's head, clamped."""
    if sample:
        if delay > 0:
            _shift_queue(x, uh, delay)
        _held_law(x, ref, kk, pt, G, P, F, uh)
    if delay > 0:
        for c in range(3):
            ua[c] = _clamp(x[X_Q + c], P[P_LIM + c])


@njit(inline="always", **_JIT)
def _state_status(x, ref, kk, cfg):
    """Status after step kk from the state x at its end: :func:`_channel_status` of the three
    channels, combined by :func:`_worse`."""
    st = RUNNING
    for c in range(3):
        z = X_Z + 3 * c
        a = x[X_ANGLE + c]
        w = x[X_RATE + c]
        st = _worse(st, _channel_status(a, w, x[z], x[z + 1], x[z + 2], ref[kk, 2, c, 0] - a,
                                        ref[kk, 2, c, 1] - w, cfg[C_ANGLE_MAX], cfg[C_RATE_MAX],
                                        cfg[C_E_MAX + c], cfg[C_EDOT_MAX + c]))
    return st


@njit(inline="always", **_JIT)
def _one_update(x, acc, wk, stages, dt, lag):
    """The step's update of the state and of the integrals from the stages' rows of wk:
    RK4 (:func:`_rk4_sum`, :func:`_rk4_end`) or Euler; the applied torques only with the lag
    on."""
    w = dt / 6.0
    for i in range(NXP + 3 * NQ):
        a = i if i < NXP else NA * ((i - NXP) // NQ) + (i - NXP) % NQ  # x, or acc's integral
        v = x[i] if i < NXP else acc[a]
        if stages == 4:
            v = _rk4_end(v, _rk4_sum(_rk4_sum(wk[0, i], wk[1, i]), wk[2, i]), wk[3, i], w)
        else:
            v += dt * wk[0, i]
        if i < NXP:
            x[i] = v
        else:
            acc[a] = v
    if lag:
        for c in range(3):
            i = WK_TAU + c
            v = x[X_TAU + c]
            if stages == 4:
                v = _rk4_end(v, _rk4_sum(_rk4_sum(wk[0, i], wk[1, i]), wk[2, i]), wk[3, i], w)
            else:
                v += dt * wk[0, i]
            x[X_TAU + c] = v


@njit(**_JIT)
def _advance_one(bt, b, nsteps, rec, recording, wk):
    """Advance episode ``b`` of the batch ``bt`` by up to nsteps steps (its status and step
    index written back), then, at the horizon, evaluate the final grid point t_N (max|e|,
    max|u|, TV(u), the trace); ``recording``: the trace at every grid point into ``rec``.
    One stage loop, so that the loop body (and its compile time) holds one _deriv."""
    x, uh, acc, ref, cfg, icfg = bt.x[b], bt.uh[b], bt.acc[b], bt.ref, bt.cfg, bt.icfg
    n, hold, mode, gkind = icfg[I_N], icfg[I_HOLD], icfg[I_MODE], icfg[I_GUST]
    dt, gstep = cfg[C_DT], cfg[C_GUST_STEP]
    stages = 4 if icfg[I_INTEG] == INTEG_RK4 else 1
    lag = icfg[I_LAG] == 1
    delay, noise = icfg[I_DELAY], icfg[I_NOISE] == 1
    # scalar configuration as tuples: constants in registers inside the hot loop; a randomized
    # plant's inertia and actuator gains are the episode's scenario's (docs/model.md #32)
    P = _consts_plant(cfg, bt.plant, bt.gidx[b]) if icfg[I_RAND] == 1 else _consts(cfg)
    G, F = _gains(bt.gains[b], cfg[C_GAMMA]), _flags(icfg)
    xs, uo, fo, gv, ua, ns = wk[WK_XS], wk[WK_U], wk[WK_F], wk[WK_GV], wk[WK_UA], wk[WK_NS]
    k = bt.k[b]
    kend = min(n, k + nsteps)
    while k < kend or k == n:
        final = k == n  # t_N: the step n - 1's end point, stage 1 only
        kk, pt0 = (n - 1, 2) if final else (k, 0)
        _control_step(x, uh, ua, ref, kk, pt0, G, P, F, mode == MODE_SAMPLED and k % hold == 0,
                      delay)
        for pt in range(3):
            _gust_at(bt.gust, bt.gidx[b], gkind, gstep, dt, kk, pt, gv, 3 * pt)
        if noise:  # the step's measurement noise (docs/model.md #30)
            for c in range(3):
                ns[c] = bt.noise[bt.gidx[b], kk, c]
        for s in range(stages):
            h = _stage_h(s, dt)
            for i in range(NXP):
                xs[i] = x[i] + h * wk[s - 1, i] if s > 0 else x[i]
            if lag:
                for c in range(3):
                    i = X_TAU + c
                    xs[i] = x[i] + h * wk[s - 1, WK_TAU + c] if s > 0 else x[i]
            _deriv(xs, k * dt + h, ref, kk, pt0 if s == 0 else (1 if s < 3 else 2), gv, G, P,
                   F, uh, wk, s, uo, fo)
            if s == 0:
                _sample(acc, k, uo, ref[kk, pt0, 0, 0] - x[X_ANGLE],
                        ref[kk, pt0, 1, 0] - x[X_ANGLE + 1], ref[kk, pt0, 2, 0] - x[X_ANGLE + 2])
                if recording:
                    _record(rec, k, k * dt, ref, kk, pt0, x, fo, uo, F, ua, ns, P)
                if final:
                    break
        if final:
            acc[A_TDIV] = n * dt
            bt.status[b] = DONE
            break
        _one_update(x, acc, wk, stages, dt, lag)
        k += 1
        # numerical guard, then the loss-of-control rule: either ends the run at t_k
        st = _state_status(x, ref, k - 1, cfg)
        if st != RUNNING:
            acc[A_TDIV] = k * dt
            bt.status[b] = st
            break
    bt.k[b] = k


@njit(**_JIT)
def _work():
    return np.zeros((NWK, NWKC))


# --- episode lanes ---------------------------------------------------------------------------
# Up to LANES episodes that stand at the same step advance in lockstep on one thread: every
# quantity of the step is a row of the work array W, and each formula above is applied across
# the lanes in a loop over the lane index that holds no call, which LLVM vectorizes (AVX2:
# 4 episodes per instruction). Every lane performs exactly the operations of
# :func:`_advance_one`, in the same order: results are bit-identical to one episode at a time
# (tests/core/test_lanes.py), whatever the grouping.
#
# W is flat: row f of channel c's block, lane ln, at W[(LC c + f) LANES + ln]. With the row
# length a compile-time constant and every loop touching one channel's rows (or named rows of
# all three), any two rows a loop reads and writes lie a constant multiple of LANES apart, so
# LLVM proves the loop free of overlap and needs no run-time alias checks.
LANES = 64  # a multiple of 4 (see _lane_pad)
# below LANES_MIN lanes a group runs slower than one episode at a time: measured (one thread,
# batch = group, CPU time) 0.55x at 2 lanes, 0.64x at 3, 1.1-1.2x at 4, 1.9-2.0x at 8
LANES_MIN = 4
# a channel's state in a lane block: angle, rate, z1, z2, z3 (the first NXCP rows), then the
# applied torque (row XC_TAU, integrated only with the actuator lag on)
NXCP = 5
XC_TAU = NXCP
NXC = NXCP + 1
# how a stage's integrands enter the integrals (_lane_integrands)
FOLD_FIRST, FOLD_MID, FOLD_LAST, FOLD_EULER = 0, 1, 2, 3
L_X = 0  # the state (NXC rows)
L_XS = L_X + NXC  # the stage's state
L_KS = L_XS + NXC  # the stage's slope
L_KSUM = L_KS + NXC  # the RK4 sum of the slopes so far (k1 + 2 k2 + 2 k3)
L_QSUM = L_KSUM + NXC  # the RK4 sum of the integrands so far (NQ rows)
L_ACC = L_QSUM + NQ  # the channel's NA accumulators, then u_prev
L_UPREV = L_ACC + NA
L_G = L_UPREV + 1  # the channel's gain tuple (NG rows)
L_UH = L_G + NG  # held torque
L_U = L_UH + 1  # the stage's torque
L_GS = L_U + 1  # gust torque at the stage's point
# the transport delay (docs/model.md #29): the torque that reaches the actuators over the step
# (the queue's head, clamped), then the queue (slot j at row L_Q + j, as x[X_Q + 3 j + c])
L_UA = L_GS + 1
L_Q = L_UA + 1
# the sensor noise (docs/model.md #30): the step's noise, the stage's measured angle
L_NS = L_Q + DELAY_MAX
L_YM = L_NS + 1
# a randomized plant (docs/model.md #32): the lane's inertia, its inverse, actuator gain
L_PI = L_YM + 1
L_PIV = L_PI + 1
L_KG = L_PIV + 1
LC = L_KG + 1  # rows of a channel block
NW = 3 * LC


@njit(inline="always", **_JIT)
def _row(c, f):
    """W index of row ``f`` of channel ``c``'s block for lane 0 (lane ln: + ln)."""
    return (LC * c + f) * LANES


@njit(inline="always", **_JIT)
def _xi(c, i):
    """Index in a state row ``x[b]`` of row ``L_X + i`` of channel c's lane block."""
    if i == XC_TAU:
        return X_TAU + c
    return X_ANGLE + c if i == 0 else (X_RATE + c if i == 1 else X_Z + 3 * c + i - 2)


@njit(inline="always", **_JIT)
def _lane_load(bt, rows, nl, W, GI):
    """Episodes ``rows[:nl]`` into lanes 0 .. nl - 1 (gust rows into GI); the delay's queue
    only with it on, a randomized plant's rows only with it on. Row by row of W (each of its
    rows filled across the lanes at once: W's rows this touches exceed L1 when filled lane by
    lane), the gain tuples lane by lane."""
    delay, rand = bt.icfg[I_DELAY], bt.icfg[I_RAND] == 1
    for ln in range(nl):
        b = rows[ln]
        G = _gains(bt.gains[b], bt.cfg[C_GAMMA])
        GI[ln] = bt.gidx[b]
        for c in range(3):
            for j in range(NG):
                W[_row(c, L_G + j) + ln] = G[NG * c + j]
    for c in range(3):
        _lane_rows_load(bt, rows, nl, W, c, delay)
        if rand:
            pi, piv, kg = _row(c, L_PI), _row(c, L_PIV), _row(c, L_KG)
            for ln in range(nl):
                W[pi + ln] = bt.plant[GI[ln], PL_I + c]
                W[piv + ln] = bt.plant[GI[ln], PL_INV_I + c]
                W[kg + ln] = bt.plant[GI[ln], PL_KG + c]


@njit(inline="always", **_JIT)
def _lane_rows_load(bt, rows, nl, W, c, delay):
    """Channel c's state, accumulators, u_prev, held torque and the delay's d queue slots of
    episodes ``rows[:nl]`` into their lanes' rows of W (:func:`_lane_load`)."""
    x, acc, uh = bt.x, bt.acc, bt.uh
    for i in range(NXC):
        o, xi = _row(c, L_X + i), _xi(c, i)
        for ln in range(nl):
            W[o + ln] = x[rows[ln], xi]
    for j in range(NA):
        o = _row(c, L_ACC + j)
        for ln in range(nl):
            W[o + ln] = acc[rows[ln], NA * c + j]
    up, u = _row(c, L_UPREV), _row(c, L_UH)
    for ln in range(nl):
        W[up + ln] = acc[rows[ln], A_UPREV + c]
        W[u + ln] = uh[rows[ln], c]
    for j in range(delay):
        o = _row(c, L_Q + j)
        for ln in range(nl):
            W[o + ln] = x[rows[ln], X_Q + 3 * j + c]


@njit(inline="always", **_JIT)
def _lane_store_all(bt, W, rows, nl):
    """Lanes 0 .. nl - 1 back into episodes ``rows[:nl]`` (:func:`_lane_store` of each), row
    by row of W as :func:`_lane_load` fills them."""
    x, acc, uh, delay = bt.x, bt.acc, bt.uh, bt.icfg[I_DELAY]
    for c in range(3):
        for i in range(NXC):
            o, xi = _row(c, L_X + i), _xi(c, i)
            for ln in range(nl):
                x[rows[ln], xi] = W[o + ln]
        for j in range(NA):
            o = _row(c, L_ACC + j)
            for ln in range(nl):
                acc[rows[ln], NA * c + j] = W[o + ln]
        up, u = _row(c, L_UPREV), _row(c, L_UH)
        for ln in range(nl):
            acc[rows[ln], A_UPREV + c] = W[up + ln]
            uh[rows[ln], c] = W[u + ln]
        for j in range(delay):
            o = _row(c, L_Q + j)
            for ln in range(nl):
                x[rows[ln], X_Q + 3 * j + c] = W[o + ln]


@njit(inline="always", **_JIT)
def _lane_store(bt, W, ln, b):
    """Lane ln back into episode b's rows (state, accumulators, held torque, the delay's
    queue)."""
    delay = bt.icfg[I_DELAY]
    for c in range(3):
        for i in range(NXC):
            bt.x[b, _xi(c, i)] = W[_row(c, L_X + i) + ln]
        for j in range(NA):
            bt.acc[b, NA * c + j] = W[_row(c, L_ACC + j) + ln]
        bt.acc[b, A_UPREV + c] = W[_row(c, L_UPREV) + ln]
        bt.uh[b, c] = W[_row(c, L_UH) + ln]
        for j in range(delay):
            bt.x[b, X_Q + 3 * j + c] = W[_row(c, L_Q + j) + ln]


@njit(inline="always", **_JIT)
def _lane_copy(W, nl, dst, src, lag):
    """Rows src .. src + NXC - 1 of every channel block into rows dst .. (a stage's state);
    the applied torque's row only with the lag on."""
    for c in range(3):
        for i in range(NXCP):
            d = _row(c, dst + i)
            s = _row(c, src + i)
            for ln in range(nl):
                W[d + ln] = W[s + ln]
        if lag:
            _lane_copy_row(W, nl, _row(c, dst + XC_TAU), _row(c, src + XC_TAU))


@njit(inline="always", **_JIT)
def _lane_stage(W, nl, h, first, lag):
    """The next stage's state x + h k from the last stage's slope k (as :func:`_advance_one`),
    and the RK4 sum of the slopes: k after the first stage, plus 2 k after a midpoint stage
    (:func:`_rk4_sum`); the applied torque's rows only with the lag on."""
    for c in range(3):
        for i in range(NXCP):
            _lane_stage_row(W, nl, h, first, c, i)
        if lag:
            _lane_stage_row(W, nl, h, first, c, XC_TAU)


@njit(inline="always", **_JIT)
def _lane_stage_row(W, nl, h, first, c, i):
    """:func:`_lane_stage` of state row i of channel c."""
    x, xs = _row(c, L_X + i), _row(c, L_XS + i)
    ks, ksum = _row(c, L_KS + i), _row(c, L_KSUM + i)
    for ln in range(nl):
        k = W[ks + ln]
        W[xs + ln] = W[x + ln] + h * k
        W[ksum + ln] = k if first else _rk4_sum(W[ksum + ln], k)


@njit(inline="always", **_JIT)
def _lane_update(W, nl, rk4, dt, lag):
    """The step's update of the state from the last stage's slope and the sum of the others
    (:func:`_rk4_end`), or Euler's from the one stage; the applied torque only with the lag
    on."""
    for c in range(3):
        for i in range(NXCP):
            _lane_update_row(W, nl, rk4, dt, c, i)
        if lag:
            _lane_update_row(W, nl, rk4, dt, c, XC_TAU)


@njit(inline="always", **_JIT)
def _lane_update_row(W, nl, rk4, dt, c, i):
    """:func:`_lane_update` of state row i of channel c."""
    w = dt / 6.0
    x, ks, ksum = _row(c, L_X + i), _row(c, L_KS + i), _row(c, L_KSUM + i)
    if rk4:
        for ln in range(nl):
            W[x + ln] = _rk4_end(W[x + ln], W[ksum + ln], W[ks + ln], w)
    else:
        for ln in range(nl):
            W[x + ln] += dt * W[ks + ln]


@njit(inline="always", **_JIT)
def _lane_gust(W, nl, gust, GI, kk, pt, dt, gkind, gstep):
    """Each lane's gust torques at point pt of step kk (:func:`_gust_at`) into rows L_GS."""
    j, interp, tg, x0, x1 = _gust_index(gust.shape[1], gkind, gstep, dt, kk, pt)
    for c in range(3):
        o = _row(c, L_GS)
        if interp:
            for ln in range(nl):
                W[o + ln] = _gust_lerp(gust[GI[ln], j, c], gust[GI[ln], j + 1, c], tg, x0, x1)
        else:
            for ln in range(nl):
                W[o + ln] = gust[GI[ln], j, c]


@njit(**_JIT)
def _lane_law(W, nl, refp, P, F):
    """:func:`_law` for every lane, from the stage's state into rows L_U (unclamped); one loop
    per controller (and shape function) so that no loop branches on a flag. ``refp``: the
    reference at the stage's point, ``ref[kk, pt]``. A call (from :func:`_lane_deriv` and the
    sampled law): one compiled body."""
    ctrl, sig_mode, fast = F[F_CTRL], F[F_SIG], F[F_FAST] == 1
    for c in range(3):
        r, rd, rdd = refp[c, 0], refp[c, 1], refp[c, 2]
        inv_b = P[P_INV_B + c]
        z1, z2, z3, u = _row(c, L_XS + 2), _row(c, L_XS + 3), _row(c, L_XS + 4), _row(c, L_U)
        g1, g2, g3 = _row(c, L_G + G_G1), _row(c, L_G + G_G2), _row(c, L_G + G_G3)
        gb = _row(c, L_G + G_INV_BG)
        if ctrl == CTRL_NFTSMC and fast and sig_mode == SIG_TANH:
            for ln in range(nl):
                W[u + ln] = _nftsmc_fast(r - W[z1 + ln], rd - W[z2 + ln], W[z3 + ln], rdd,
                                         W[g1 + ln], W[g2 + ln], W[g3 + ln], W[gb + ln], inv_b,
                                         SIG_TANH)
        elif ctrl == CTRL_NFTSMC and fast:
            for ln in range(nl):
                W[u + ln] = _nftsmc_fast(r - W[z1 + ln], rd - W[z2 + ln], W[z3 + ln], rdd,
                                         W[g1 + ln], W[g2 + ln], W[g3 + ln], W[gb + ln], inv_b,
                                         SIG_SIGN)
        elif ctrl == CTRL_NFTSMC:
            for ln in range(nl):
                W[u + ln] = _nftsmc_pow(r - W[z1 + ln], rd - W[z2 + ln], W[z3 + ln], rdd,
                                        W[g1 + ln], W[g2 + ln], W[g3 + ln], W[gb + ln], inv_b,
                                        P[P_GAMMA], P[P_P], sig_mode)
        elif ctrl == CTRL_SMC:
            for ln in range(nl):
                W[u + ln] = _smc(W[z1 + ln], W[z2 + ln], W[z3 + ln], r, rd, rdd, W[g1 + ln],
                                 W[g2 + ln], inv_b)
        else:
            for ln in range(nl):
                W[u + ln] = _ladrc(W[z1 + ln], W[z2 + ln], W[z3 + ln], r, W[g1 + ln], inv_b)


@njit(inline="always", **_JIT)
def _lane_torque(W, nl, mode, P):
    """The stage's applied torques (as :func:`_deriv`): the law (rows L_U), plus the held
    torque in MODE_RESIDUAL, or the held torque alone; clamped (docs/model.md #7)."""
    for c in range(3):
        lim = P[P_LIM + c]
        u = _row(c, L_U)
        uh = _row(c, L_UH)
        if mode == MODE_CONTINUOUS:
            for ln in range(nl):
                W[u + ln] = _clamp(W[u + ln], lim)
        elif mode == MODE_RESIDUAL:
            for ln in range(nl):
                W[u + ln] = _clamp(W[u + ln] + W[uh + ln], lim)
        else:
            for ln in range(nl):
                W[u + ln] = _clamp(W[uh + ln], lim)


@njit(inline="always", **_JIT)
def _lane_plant(W, nl, P, lag, delay, rand):
    """The slopes of the angles and rates, eq. (2) (:func:`_accel`), under the torques that
    reach the actuators: the commanded ones (rows L_U), or with the delay on the delayed ones
    (rows L_UA, docs/model.md #29); with the lag on under the applied ones (the stage state's
    rows XC_TAU), whose slopes (u - tau) / motor_tau it then writes (docs/model.md #28); a
    randomized plant (``rand``, docs/model.md #32) with each lane's inertia and actuator gains.
    (Each helper is called with constant rows, so that every row offset in its loops is
    one.)"""
    if lag:
        if delay:
            _lane_lag_slope(W, nl, P, L_UA)
        else:
            _lane_lag_slope(W, nl, P, L_U)
        _lane_accel(W, nl, P, L_XS + XC_TAU, rand)
    elif delay:
        _lane_accel(W, nl, P, L_UA, rand)
    else:
        _lane_accel(W, nl, P, L_U, rand)
    for c in range(3):
        da = _row(c, L_KS)
        xr = _row(c, L_XS + 1)
        for ln in range(nl):
            W[da + ln] = W[xr + ln]


@njit(inline="always", **_JIT)
def _lane_lag_slope(W, nl, P, fu):
    """The applied torques' slopes (u - tau) / motor_tau (docs/model.md #28), u in rows fu."""
    for c in range(3):
        u, tau, dtau = _row(c, fu), _row(c, L_XS + XC_TAU), _row(c, L_KS + XC_TAU)
        inv = P[P_INV_TAU + c]
        for ln in range(nl):
            W[dtau + ln] = (W[u + ln] - W[tau + ln]) * inv


@njit(inline="always", **_JIT)
def _lane_accel(W, nl, P, fu, rand):
    """The angular accelerations of eq. (2) (:func:`_accel`) under the torques of rows ``fu``
    (a block row, the same in every channel) into the slopes' rows; ``rand``: each lane's
    torques times its actuator gains (rows L_KG), under its inertia (rows L_PI, L_PIV), as
    :func:`_deriv` does with a randomized plant (docs/model.md #32)."""
    u0, u1, u2 = _row(0, fu), _row(1, fu), _row(2, fu)
    r0, r1, r2 = _row(0, L_XS + 1), _row(1, L_XS + 1), _row(2, L_XS + 1)
    d0, d1, d2 = _row(0, L_GS), _row(1, L_GS), _row(2, L_GS)
    a0, a1, a2 = _row(0, L_KS + 1), _row(1, L_KS + 1), _row(2, L_KS + 1)
    if rand:
        k0, k1, k2 = _row(0, L_KG), _row(1, L_KG), _row(2, L_KG)
        i0, i1, i2 = _row(0, L_PI), _row(1, L_PI), _row(2, L_PI)
        v0, v1, v2 = _row(0, L_PIV), _row(1, L_PIV), _row(2, L_PIV)
        for ln in range(nl):
            W[a0 + ln], W[a1 + ln], W[a2 + ln] = _accel_i(
                W[u0 + ln] * W[k0 + ln], W[u1 + ln] * W[k1 + ln], W[u2 + ln] * W[k2 + ln],
                W[r0 + ln], W[r1 + ln], W[r2 + ln], W[d0 + ln], W[d1 + ln], W[d2 + ln],
                W[i0 + ln], W[i1 + ln], W[i2 + ln], W[v0 + ln], W[v1 + ln], W[v2 + ln])
        return
    for ln in range(nl):
        W[a0 + ln], W[a1 + ln], W[a2 + ln] = _accel(
            W[u0 + ln], W[u1 + ln], W[u2 + ln], W[r0 + ln], W[r1 + ln], W[r2 + ln],
            W[d0 + ln], W[d1 + ln], W[d2 + ln], P)


@njit(inline="always", **_JIT)
def _lane_measure(W, nl):
    """The stage's measured angles, the angles plus the step's noise, into rows L_YM
    (docs/model.md #30)."""
    for c in range(3):
        y, ns, ym = _row(c, L_XS), _row(c, L_NS), _row(c, L_YM)
        for ln in range(nl):
            W[ym + ln] = W[y + ln] + W[ns + ln]


@njit(inline="always", **_JIT)
def _lane_observer(W, nl, obs, P, fy):
    """The observer's slopes (:func:`_leso` or :func:`_eso`) of every lane, measuring the
    angles of rows ``fy`` (a block row: L_XS, the stage's angles, or L_YM, the measured
    ones; a constant at each call, so that every row offset in the loops is one)."""
    for c in range(3):
        b = P[P_B + c]
        y, z1, z2, z3 = _row(c, fy), _row(c, L_XS + 2), _row(c, L_XS + 3), _row(c, L_XS + 4)
        d1, d2, d3 = _row(c, L_KS + 2), _row(c, L_KS + 3), _row(c, L_KS + 4)
        u = _row(c, L_U)
        l1, l2, l3 = _row(c, L_G + G_L1), _row(c, L_G + G_L2), _row(c, L_G + G_L3)
        if obs == OBS_LESO:
            for ln in range(nl):
                W[d1 + ln], W[d2 + ln], W[d3 + ln] = _leso(
                    W[y + ln], W[z1 + ln], W[z2 + ln], W[z3 + ln], b * W[u + ln], W[l1 + ln],
                    W[l2 + ln], W[l3 + ln])
        else:
            for ln in range(nl):
                W[d1 + ln], W[d2 + ln], W[d3 + ln] = _eso(
                    W[y + ln], W[z1 + ln], W[z2 + ln], W[z3 + ln], b * W[u + ln], W[l1 + ln],
                    W[l2 + ln], W[l3 + ln], P[P_ALPHA1], P[P_ALPHA2], P[P_DELTA])


@njit(inline="always", **_JIT)
def _lane_integrands(W, nl, t, refp, P, fold, dt):
    """The stage's integrands (:func:`_integrands`) of every lane, folded into the integrals
    at once (as :func:`_advance_one`'s update): FOLD_FIRST, FOLD_MID into the RK4 sum rows
    L_QSUM (q, or the sum plus 2 q), FOLD_LAST and FOLD_EULER into the accumulators."""
    w = dt / 6.0 if fold == FOLD_LAST else dt
    for c in range(3):
        b = P[P_B + c]
        r = refp[c, 0]
        y, z3, a, u = _row(c, L_XS), _row(c, L_XS + 4), _row(c, L_KS + 1), _row(c, L_U)
        qsum, acc = _row(c, L_QSUM), _row(c, L_ACC)
        if fold == FOLD_FIRST or fold == FOLD_MID:
            for ln in range(nl):
                q = _integrands(t, r - W[y + ln], W[a + ln] - b * W[u + ln], W[z3 + ln])  # (8)
                for j in range(NQ):
                    o = j * LANES + ln
                    W[qsum + o] = q[j] if fold == FOLD_FIRST else _rk4_sum(W[qsum + o], q[j])
        else:
            for ln in range(nl):
                q = _integrands(t, r - W[y + ln], W[a + ln] - b * W[u + ln], W[z3 + ln])
                for j in range(NQ):
                    o = j * LANES + ln
                    W[acc + o] = (_rk4_end(W[acc + o], W[qsum + o], q[j], w)
                                  if fold == FOLD_LAST else W[acc + o] + w * q[j])


@njit(**_JIT)
def _lane_deriv(W, nl, t, refp, P, F, fold, dt):
    """:func:`_deriv` for every lane: from the stage's state rows into its slope and torque
    rows, its integrands folded into the integrals (``fold``, :func:`_lane_integrands`);
    gusts in rows L_GS, ``refp`` the reference at the stage's point. A call, not inlined: its
    four uses share one compiled body (and no argument is a literal, which numba would
    compile a version for)."""
    mode = F[F_MODE]
    if mode == MODE_CONTINUOUS or mode == MODE_RESIDUAL:
        _lane_law(W, nl, refp, P, F)
    _lane_torque(W, nl, mode, P)
    _lane_plant(W, nl, P, F[F_LAG] == 1, F[F_DELAY] > 0, F[F_RAND] == 1)
    if F[F_NOISE] == 1:
        _lane_measure(W, nl)
        _lane_observer(W, nl, F[F_OBS], P, L_YM)
    else:
        _lane_observer(W, nl, F[F_OBS], P, L_XS)
    _lane_integrands(W, nl, t, refp, P, fold, dt)


@njit(inline="always", **_JIT)
def _lane_sample(W, nl, kk, ref):
    """:func:`_sample` for every lane (errors from the state rows, torques from rows L_U)."""
    for c in range(3):
        r = ref[kk, 0, c, 0]
        x, u, up = _row(c, L_X), _row(c, L_U), _row(c, L_UPREV)
        me, mu, tv = _row(c, L_ACC + A_ME), _row(c, L_ACC + A_MAXU), _row(c, L_ACC + A_TVU)
        for ln in range(nl):
            W[me + ln] = _running_max(W[me + ln], abs(r - W[x + ln]))
            W[mu + ln] = _running_max(W[mu + ln], abs(W[u + ln]))
        if kk > 0:
            for ln in range(nl):
                W[tv + ln] += abs(W[u + ln] - W[up + ln])
        for ln in range(nl):
            W[up + ln] = W[u + ln]


@njit(inline="always", **_JIT)
def _lane_step(W, GI, nl, kk, bt, P, F):
    """Step kk of every lane (as :func:`_advance_one`'s loop body, up to the status)."""
    icfg, dt, gstep, gust, ref = bt.icfg, bt.cfg[C_DT], bt.cfg[C_GUST_STEP], bt.gust, bt.ref
    gkind = icfg[I_GUST]
    stages = 4 if icfg[I_INTEG] == INTEG_RK4 else 1
    lag = F[F_LAG] == 1
    delay = F[F_DELAY]
    _lane_copy(W, nl, L_XS, L_X, lag)
    if F[F_MODE] == MODE_SAMPLED and kk % icfg[I_HOLD] == 0:  # sample and hold
        if delay > 0:
            _lane_shift_queue(W, nl, delay)
        _lane_law(W, nl, ref[kk, 0], P, F)
        for c in range(3):
            _lane_copy_row(W, nl, _row(c, L_UH), _row(c, L_U))
    if delay > 0:  # what reaches the actuators over this step: the queue's head
        for c in range(3):
            ua, q0, lim = _row(c, L_UA), _row(c, L_Q), P[P_LIM + c]
            for ln in range(nl):
                W[ua + ln] = _clamp(W[q0 + ln], lim)
    if F[F_NOISE] == 1:  # the step's measurement noise (docs/model.md #30)
        for c in range(3):
            ns = _row(c, L_NS)
            for ln in range(nl):
                W[ns + ln] = bt.noise[GI[ln], kk, c]
    for s in range(stages):
        pt = 0 if s == 0 else (1 if s < 3 else 2)
        h = _stage_h(s, dt)
        if s > 0:
            _lane_stage(W, nl, h, s == 1, lag)
        if s != 2:  # stages 2 and 3 share the midpoint
            _lane_gust(W, nl, gust, GI, kk, pt, dt, gkind, gstep)
        fold = FOLD_EULER if stages == 1 else (
            FOLD_FIRST if s == 0 else (FOLD_MID if s < 3 else FOLD_LAST))
        _lane_deriv(W, nl, kk * dt + h, ref[kk, pt], P, F, fold, dt)
        if s == 0:
            _lane_sample(W, nl, kk, ref)
    _lane_update(W, nl, stages == 4, dt, lag)


@njit(inline="always", **_JIT)
def _lane_shift_queue(W, nl, d):
    """:func:`_shift_queue` for every lane: the queue's rows one towards the head, the held
    torques (rows L_UH) into row L_Q + d - 1."""
    for c in range(3):
        for j in range(d - 1):
            _lane_copy_row(W, nl, _row(c, L_Q + j), _row(c, L_Q + j + 1))
        _lane_copy_row(W, nl, _row(c, L_Q + d - 1), _row(c, L_UH))


@njit(inline="always", **_JIT)
def _lane_copy_row(W, nl, dst, src):
    for ln in range(nl):
        W[dst + ln] = W[src + ln]


@njit(inline="always", **_JIT)
def _lane_status(W, S, nl, ref, kk, cfg):
    """Every lane's status after step kk (:func:`_channel_status`, :func:`_worse`) into S;
    returns how many runs ended."""
    amax, rmax = cfg[C_ANGLE_MAX], cfg[C_RATE_MAX]
    for ln in range(nl):
        S[ln] = RUNNING
    for c in range(3):
        r, rd = ref[kk, 2, c, 0], ref[kk, 2, c, 1]
        emax, edmax = cfg[C_E_MAX + c], cfg[C_EDOT_MAX + c]
        a, w, z1, z2 = _row(c, L_X), _row(c, L_X + 1), _row(c, L_X + 2), _row(c, L_X + 3)
        z3 = _row(c, L_X + 4)
        for ln in range(nl):
            S[ln] = _worse(S[ln], _channel_status(
                W[a + ln], W[w + ln], W[z1 + ln], W[z2 + ln], W[z3 + ln], r - W[a + ln],
                rd - W[w + ln], amax, rmax, emax, edmax))
    ended = 0
    for ln in range(nl):
        ended += S[ln] != RUNNING
    return ended


@njit(inline="always", **_JIT)
def _lane_retire(bt, W, GI, S, rows, nl, kk):
    """Write every lane whose run ended back (status, step, t_div) and move the last lane into
    its place; returns the number of lanes left."""
    ln = 0
    while ln < nl:
        if S[ln] == RUNNING:
            ln += 1
            continue
        b = rows[ln]
        _lane_store(bt, W, ln, b)
        bt.acc[b, A_TDIV] = kk * bt.cfg[C_DT]
        bt.status[b] = S[ln]
        bt.k[b] = kk
        nl -= 1
        if ln < nl:
            for i in range(NW):
                W[i * LANES + ln] = W[i * LANES + nl]
            GI[ln], S[ln], rows[ln] = GI[nl], S[nl], rows[nl]
    return nl


@njit(inline="always", **_JIT)
def _lane_pad(W, GI, nl):
    """Lanes nl .. up to the next multiple of 4 become copies of lane 0 (their numbers are
    never stored), so that the lane loops run whole vectors and no scalar remainder; returns
    that count."""
    npad = (nl + 3) // 4 * 4
    for ln in range(nl, npad):
        for i in range(NW):
            W[i * LANES + ln] = W[i * LANES]
        GI[ln] = GI[0]
    return npad


@njit(inline="always", **_JIT)
def _advance_lanes(bt, nsteps, rows, nl, W, GI, S):
    """Advance episodes ``rows[:nl]`` (RUNNING, all at the same step) by up to nsteps steps in
    lockstep; a lane whose run ends leaves the group at once (its row written back, the last
    lane moved into its place), the rest go on while there are LANES_MIN of them. Returns the
    number of lanes handed back RUNNING (their rows in ``rows[:nl]``, at the group's step)."""
    P = _consts(bt.cfg)
    F = _flags(bt.icfg)
    kk = bt.k[rows[0]]
    kend = min(bt.icfg[I_N], kk + nsteps)
    _lane_load(bt, rows, nl, W, GI)
    npad = _lane_pad(W, GI, nl)
    while kk < kend and nl >= LANES_MIN:
        _lane_step(W, GI, npad, kk, bt, P, F)
        kk += 1
        if _lane_status(W, S, nl, bt.ref, kk - 1, bt.cfg) > 0:
            nl = _lane_retire(bt, W, GI, S, rows, nl, kk)
            npad = _lane_pad(W, GI, nl)
    _lane_store_all(bt, W, rows, nl)
    for ln in range(nl):
        bt.k[rows[ln]] = kk
    return nl


# --- entry points ----------------------------------------------------------------------------
@njit(inline="always", **_JIT)
def _group(status, k, b, b1, rows):
    """RUNNING episodes from b on (b RUNNING) at b's step, skipping finished ones, into rows:
    up to LANES of them, fewer when that evens out the groups of the rows left (66 rows and
    64 lanes: 33 and 33, not 64 and 2 one at a time). Returns (their number, the index after
    the last one looked at)."""
    ngroups = (b1 - b + LANES - 1) // LANES
    cap = (b1 - b + ngroups - 1) // ngroups
    nl = 1
    rows[0] = b
    e = b + 1
    while e < b1 and nl < cap and (status[e] != RUNNING or k[e] == k[b]):
        if status[e] == RUNNING:
            rows[nl] = e
            nl += 1
        e += 1
    return nl, e


@njit(**_JIT)
def advance_range(arrays, nsteps, b0, b1, rec):
    """Episodes b0 .. b1 - 1 of the batch ``arrays`` (a :data:`Batch` as a plain tuple) by up
    to nsteps steps each; the compiled entry point of :func:`advance`, :func:`advance_serial`
    and :func:`run_traced`.

    Consecutive RUNNING episodes at the same step go in groups of LANES_MIN .. LANES lanes
    (:func:`_advance_lanes`); fewer, and whatever a group hands back (its last LANES_MIN - 1
    lanes, and every finished run's final grid point t_N), go one at a time through
    :func:`_advance_one` (a lane handed back at the target step before t_N has nothing left:
    no call, which the env's short advances of many lanes would pay per lane). The results
    do not depend on the grouping. ``rec``: a (N + 1, NREC) buffer to record episode b0's
    trace into (b1 = b0 + 1), or (0, NREC) for none.
    """
    bt = Batch(*arrays)
    status, k, icfg = bt.status, bt.k, bt.icfg
    recording = rec.shape[0] > 0
    work = _work()
    rows = np.empty(LANES, dtype=np.int64)
    GI = np.empty(LANES, dtype=np.int64)
    S = np.empty(LANES, dtype=np.int64)
    W = np.empty(NW * LANES)
    b = b0
    while b < b1:
        if status[b] != RUNNING:
            b += 1
            continue
        nl, e = _group(status, k, b, b1, rows)
        target = min(icfg[I_N], k[b] + nsteps)
        if nl >= LANES_MIN:
            nl = _advance_lanes(bt, target - k[b], rows, nl, W, GI, S)
        for ln in range(nl):  # to the target step, and the final grid point if it is t_N
            r = rows[ln]
            if k[r] < target or k[r] == icfg[I_N]:  # else nothing left to do (a lane at it)
                _advance_one(bt, r, target - k[r], rec, recording, work)
        b = e


@njit(**_JIT)
def sequential_range(arrays, nsteps):
    """Every episode of the batch ``arrays`` (a :data:`Batch` as a plain tuple) by up to
    nsteps steps, one after another through :func:`_advance_one`: the compiled entry point of
    :func:`advance_sequential` and of the single env's step."""
    bt = Batch(*arrays)
    rec = np.zeros((0, NREC))
    recording = rec.shape[0] > 0  # False, but not a literal (numba would compile a version)
    work = _work()
    for b in range(bt.x.shape[0]):
        if bt.status[b] == RUNNING:
            _advance_one(bt, b, nsteps, rec, recording, work)


_NO_REC = np.zeros((0, NREC))
def advance_serial(bt: Batch, nsteps: int) -> None:
    """Same as :func:`quad_att_env.crew.advance` on the calling thread (one chunk: all
    episodes)."""
    advance_range(tuple(bt), nsteps, 0, bt.x.shape[0], _NO_REC)


def advance_sequential(bt: Batch, nsteps: int) -> None:
    """:func:`advance_serial` without lanes: one episode after another (the single env's path,
    and the baseline the tests and ``quadatt bench`` hold the lanes against)."""
    sequential_range(tuple(bt), nsteps)


def run_traced(bt: Batch, rec) -> None:
    """Run episode 0 of ``bt`` to the end, recording the trace at every grid point into rec."""
    advance_range(tuple(bt), int(bt.icfg[I_N]), 0, 1, rec)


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


# --- compiling: what a batch run needs, once, before any worker starts -------------------------
# A batch run (Task.evaluate, Task.simulate, the leaderboard's cells) reaches only
# :func:`advance_range`; numba compiles it with its non-inlined callees (_work, _lane_law,
# _lane_deriv, _advance_one), each cached on its own. The single env's path
# (:func:`sequential_range`) is compiled only when an env steps.
def _empty_batch() -> Batch:
    """One finished episode in the layouts of the module docstring, with the dtypes, ranks and
    contiguity every caller passes (nothing runs on it: its status is DONE)."""
    return Batch(np.zeros((1, NX)), np.zeros((1, 3)), np.zeros((1, NACC)),
                 np.zeros(1, dtype=np.int64), np.full(1, DONE, dtype=np.int64),
                 np.zeros((1, 3, 4)), np.zeros(1, dtype=np.int64), np.zeros((1, 3, 3, 3)),
                 np.zeros((1, 1, 3)), np.zeros((1, 1, 3)), np.zeros((1, NPL)), np.zeros(NCFG),
                 np.zeros(NICFG, dtype=np.int64))


def batch_path_cached() -> bool | None:
    """Whether numba's cache holds :func:`advance_range` for the batch signature (then loading
    it takes about a second); None if numba's cache cannot be read (its internals changed)."""
    try:
        return len(advance_range._cache._cache_file._load_index()) > 0
    except Exception:
        return None


def cache_dir() -> str | None:
    """The directory of this module's numba cache files (None if unknown)."""
    try:
        return str(advance_range._cache._cache_path)
    except Exception:
        return None


def compile_batch_path(before_typing=None) -> None:
    """Compile (or load from numba's cache) :func:`advance_range` and all it calls, by calling
    it on a finished episode.

    ``before_typing``: called once when numba has inlined advance_range's helpers (its longest
    Python phase) and is about to type it, which compiles or loads its callees: e.g. waiting
    for a process running :func:`compile_one_episode`, so that _advance_one is loaded from the
    cache rather than compiled twice."""
    from numba.core import event

    class _Hook(event.Listener):
        done = False

        def on_start(self, ev):
            d = ev.data
            if (not self.done and d.get("qualname") == "advance_range"
                    and d.get("module") == __name__
                    and str(d.get("name", "")).startswith("nopython_type_inference")):
                self.done = True
                before_typing()

        def on_end(self, ev):
            pass

    bt = _empty_batch()
    listening = (event.install_listener("numba:run_pass", _Hook())
                 if before_typing is not None else contextlib.nullcontext())
    with listening:
        advance_serial(bt, 0)


def compile_one_episode() -> None:
    """Compile (or load) :func:`_advance_one` for the signature :func:`advance_range` calls it
    with, into numba's cache: run in a second process while the first compiles the rest of
    :func:`advance_range`, which then loads it instead of compiling it (2 cores, one compile
    each)."""
    from numba import typeof

    batch = typeof(_empty_batch())
    _advance_one.compile((batch, types.int64, types.int64, typeof(_NO_REC), types.boolean,
                          typeof(_work.py_func())))


def compile_lane_helpers() -> None:
    """Compile (or load) :func:`_lane_deriv` and the :func:`_lane_law` it calls, for the
    signatures of :func:`advance_range`'s lanes: the other half of :func:`advance_range`'s
    callees, for a third process (see :func:`compile_one_episode`)."""
    from numba import typeof

    bt = _empty_batch()
    P, F = typeof(_consts.py_func(np.ones(NCFG))), typeof(_flags.py_func(bt.icfg))
    W, refp = typeof(np.empty(NW * LANES)), typeof(bt.ref[0, 0])
    _lane_deriv.compile((W, types.int64, types.float64, refp, P, F, types.int64, types.float64))
    _lane_law.compile((W, types.int64, refp, P, F))


#: What a helper process may compile while :func:`compile_batch_path` inlines (one per core).
COMPILE_HELPERS = (compile_one_episode, compile_lane_helpers)
