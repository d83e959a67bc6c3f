"""Names of the env's constants and of every offset into its packed arrays.

The compiled step helpers (:mod:`quad_att_env.env.compiled`) read small float arrays laid out
here; numba folds these module constants, so the names cost nothing at run time.
"""
from __future__ import annotations

from ..params import CHANNELS

ACTION_MODES = ("gains", "torque", "residual")
OBS_QUANTITIES = ("e", "e_dot", "f_hat", "r")
OBS_NAMES = tuple(f"{q}_{ch}" for ch in CHANNELS for q in OBS_QUANTITIES) + ("t_norm",)
OBS_DIM = len(OBS_NAMES)
# residual mode appends the base law's torque per channel over the limit (u_law / limit)
RESIDUAL_OBS_NAMES = OBS_NAMES + tuple(f"u_base_{ch}" for ch in CHANNELS)
RESIDUAL_OBS_DIM = len(RESIDUAL_OBS_NAMES)
RESIDUAL_SCALE = 0.25  # default: an action of +-1 adds +-25 % of the limits to the base law
RESIDUAL_SCALE_MAX = 2.0  # residual_scale in (0, 2]: at 2 the residual spans the whole range
F_HAT_MAX = 1e6  # rad/s^2, observation bound of the LESO disturbance estimate x3_hat
SEED_HIGH = 2 ** 31 - 1  # gust seeds are drawn from [0, SEED_HIGH)

# observation offsets: channel c's quantity q at OBS_PER_CH * c + q, then t / T
OBS_E, OBS_EDOT, OBS_FHAT, OBS_R = range(4)
OBS_PER_CH = len(OBS_QUANTITIES)
OBS_T = 3 * OBS_PER_CH
OBS_UBASE = OBS_T + 1  # residual mode: channel c's u_law / limit at OBS_UBASE + c
# rows of ``amap``: gain lower and upper bounds, log flags (gains mode), the torque an action
# of 1 holds (torque mode: the limits; residual mode: residual_scale x the limits)
AM_LOWER, AM_UPPER, AM_LOG, AM_TORQUE = range(4)
NAMAP = 4
# ``par``: 1/N, divergence penalty of the 'rank' rule, horizon T, channel weights (3), then
# 1.0 for the 'bounded' failure rule (0.0: 'rank') and its tail weight sum_c w_c E_c^2 / 2
# (the observation carries the base law's torque when icfg's mode is the kernel's MODE_RESIDUAL)
PAR_INV_N, PAR_PENALTY, PAR_HORIZON, PAR_W = range(4)
PAR_BOUNDED = PAR_W + 3
PAR_TAIL_W = PAR_BOUNDED + 1
NPAR = PAR_TAIL_W + 1
# ``out`` (B, NOUT): the step's reward, running weighted ITSE, ITSE (3), running max|e| (3)
O_REWARD, O_COST, O_ITSE, O_ME = 0, 1, 2, 5
NOUT = O_ME + 3
# ``r0`` (N + 1, 3, 3): (r, r_dot, r_ddot) at every grid instant
R0_R, R0_RD, R0_RDD = 0, 1, 2
NR0 = 3

assert OBS_T + 1 == OBS_DIM == OBS_UBASE and OBS_UBASE + 3 == RESIDUAL_OBS_DIM
assert OBS_NAMES[OBS_PER_CH * 1 + OBS_FHAT] == "f_hat_pitch"
