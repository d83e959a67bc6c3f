"""The kernel's own tanh (``kernel._tanh``) against mpmath: at most 3 ulp (measured 2.4), exact
specials, and the same function in both kernel paths.

Points: a seeded sweep of [0, 20] and of 1e-300 .. 40 (log-spaced), both signs; the places where
the argument reduction switches (y / ln 2 = m + 1/2, i.e. x = (m + 1/2) ln 2 / 2, m = 0 .. 57,
where k steps and r jumps from +ln2/2 to -ln2/2) with neighbours a few ulp away; around
0.5493 = ln(3) / 2, where libm's expm1-based tanh switches between its forms; tiny and
subnormal arguments; the range where tanh rounds to 1; +-0, +-inf, NaN.
"""
from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from numba import njit

from quad_att_env import kernel as K

ULP_BOUND = 3.0
mpmath.mp.prec = 160


# the kernel's compile options (K._tanh is inlined into its caller, compiled with the caller's
# options), without its on-disk cache
@njit(**{k: v for k, v in K._JIT.items() if k != "cache"})
def _tanh_array(v, out):
    for i in range(v.size):
        out[i] = K._tanh(v[i])


def _tanh(x: np.ndarray) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=float)
    out = np.empty_like(x)
    _tanh_array(x, out)
    return out


def _ulp_errors(x: np.ndarray) -> np.ndarray:
    """|kernel tanh - tanh| in units of the last place of the exact value."""
    got = _tanh(x)
    err = np.empty_like(x)
    for i, (xi, gi) in enumerate(zip(x.tolist(), got.tolist())):
        exact = mpmath.tanh(mpmath.mpf(xi))
        if exact == 0:
            err[i] = 0.0 if gi == 0 else math.inf
            continue
        _, e = mpmath.frexp(exact)  # exact = m 2^e, 1/2 <= |m| < 1
        ulp = mpmath.ldexp(1, max(int(e) - 53, -1074))
        err[i] = float(abs(mpmath.mpf(gi) - exact) / ulp)
    return err


def _neighbours(v: np.ndarray, n: int = 4) -> np.ndarray:
    out = [v]
    lo = hi = v
    for _ in range(n):
        lo, hi = np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)
        out += [lo, hi]
    return np.concatenate(out)


def _points() -> np.ndarray:
    rng = np.random.default_rng(2026)
    sweep = np.concatenate([rng.uniform(0.0, 20.0, 6000), 10.0 ** rng.uniform(-300, 1.6, 3000),
                            rng.uniform(0.0, 1.2, 6000)])
    m = np.arange(58)
    switches = _neighbours((m + 0.5) * math.log(2.0) / 2.0)
    libm_switch = _neighbours(np.array([math.log(3.0) / 2.0]), 50)
    near_one = np.linspace(17.0, 20.0, 600)
    tiny = np.array([5e-324, 1e-320, 2.2250738585072014e-308, 1e-200, 1e-20, 1e-10, 1e-8])
    pos = np.concatenate([sweep, switches, libm_switch, near_one, tiny])
    return np.concatenate([pos, -pos])


def test_within_three_ulp_of_mpmath():
    x = _points()
    err = _ulp_errors(x)
    worst = int(np.argmax(err))
    assert err.max() <= ULP_BOUND, (x[worst], err[worst])
    assert err.max() > 1.0  # the measure sees the errors (not a correctly rounded tanh)
    assert np.mean(err <= 1.0) > 0.9


def test_odd_and_exact_where_it_must_be():
    x = _points()
    np.testing.assert_array_equal(_tanh(-x), -_tanh(x))
    zero = _tanh(np.array([0.0, -0.0]))
    assert zero.tolist() == [0.0, 0.0] and math.copysign(1.0, zero[1]) == -1.0
    assert _tanh(np.array([math.inf, -math.inf])).tolist() == [1.0, -1.0]
    assert math.isnan(_tanh(np.array([math.nan]))[0])
    big = np.array([19.5, 20.0, 25.0, 1e3, 1e300, np.finfo(float).max])
    np.testing.assert_array_equal(_tanh(big), 1.0)
    np.testing.assert_array_equal(_tanh(-big), -1.0)
    tiny = np.array([5e-324, 1e-310, 1e-300, 1e-17])  # tanh(x) = x to the last bit
    np.testing.assert_array_equal(_tanh(tiny), tiny)


@pytest.mark.parametrize("x", [0.3, 0.55, 1.7, 6.0])
def test_close_to_libm(x):
    # not a second reference (libm's tanh has its own last-bit errors), a sanity check
    assert _tanh(np.array([x]))[0] == pytest.approx(math.tanh(x), rel=5e-16)
