"""Speed benchmark of the compiled simulation kernel against three baselines.

Task: the default closed loop (``SimConfig()``: paper-step, NFTSMC-LESO with the
gamma = 1.5 / p = 0.5 sqrt fast path and tanh, LESO, RK4 at dt = 1 ms, continuous control law,
zoh gust of amplitude 1, 10 s horizon) with the paper's gains (Table 2).

Rows of :func:`kernel_rows` (all times measured in the same call, the kernel and its baselines
interleaved repetition by repetition so machine noise hits both; medians; ``ratio`` is the
speed-up of the kernel over ``baseline``, i.e. ``baseline / value``, from those medians):

* a batch of 64 on the calling thread in lanes (``kernel.advance_serial``) against the same 64
  one episode at a time (``kernel.advance_sequential``), alternated, with the check that both
  give the same numbers to the last bit (target >= 1.3x);
* the kernel per 10 s episode: one episode (serial path), batches of 20 and 1000 over all
  numba threads (per-episode time = batch time / B) and the batch of 20 on one thread, for
  the parallel-throughput ratio (target >= 1.7 on 2 cores), with two diagnostics: the
  process CPU time / wall time of the parallel batch and the speed-up a trivially parallel
  numba loop gets at the same moment (what the machine's shared cores actually give);
* the plain-Python reference :func:`quad_att_env.pyref.simulate` (a 1 s horizon, scaled x10;
  target kernel >= 100x);
* ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-6, atol 1e-9) on the same continuous-time closed
  loop built from pyref's per-equation functions, the ITSE integrand as extra states (target
  >= 30x; its ITSE is checked against the kernel's to a few significant figures);
* an equivalent C loop (``loop.c`` beside this module, compiled here with gcc -O3
  -march=native) of the same scheme; checked against the kernel to 1e-10 relative (it is
  bit-identical when compiled with ``-ffp-contract=off``), then timed (target kernel / C <=
  1.5). Skipped if gcc is missing.

Run ``python -m experiments.bench.kernel`` (``--quick`` for a short run).
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from quad_att_env import kernel as K
from quad_att_env import pyref
from quad_att_env.params import paper_gains
from quad_att_env.sim import SimConfig, Simulator

from .table import print_rows

C_SOURCE = Path(__file__).resolve().parent / "loop.c"
# -ffp-contract=off: no fused multiply-add, like numba (fastmath=False), so that the C loop
# rounds exactly as the kernel does; -fno-math-errno: sqrt as one instruction, as numba's
# (errno is never set by numba either; results are unchanged). -O3 -march=native as asked.
C_FLAGS = ("-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno", "-shared", "-fPIC")

PARALLEL_TARGET = 1.7  # batch-20 throughput on all cores / on 1 core
LANES_TARGET = 1.3  # batch-64 throughput in lanes / one at a time, one thread
PYREF_TARGET = 100.0
IVP_TARGET = 30.0
C_TARGET = 1.5  # kernel time / C time at most
C_CHECK_RTOL = 1e-10
IVP_CHECK_RTOL = 1e-3  # "a few significant figures"

_ITSE = [K.NA * c + K.A_ITSE for c in range(3)]
_ME = [K.NA * c + K.A_ME for c in range(3)]
_MAXU = [K.NA * c + K.A_MAXU for c in range(3)]


# --------------------------------------------------------------------------------------------
# C loop
# --------------------------------------------------------------------------------------------
class CLoop:
    """The compiled C port of the kernel for the default scheme, called through ctypes."""

    def __init__(self, lib: ctypes.CDLL, flags: tuple[str, ...]):
        self.lib = lib
        self.flags = flags
        d = ctypes.POINTER(ctypes.c_double)
        lng = ctypes.c_long
        fn = lib.quad_loop
        fn.restype = lng
        fn.argtypes = [lng, lng, lng, ctypes.c_double, d, d, d, d, d, ctypes.c_double,
                       ctypes.c_double, ctypes.c_double, d, d, ctypes.POINTER(lng)]
        self._fn = fn

    @staticmethod
    def supports(config: SimConfig) -> bool:
        """True if ``config`` is the one scheme the C port implements."""
        return (config.controller == "nftsmc-leso" and config.observer == "leso"
                and config.integrator == "rk4" and config.control == "continuous"
                and config.sig == "tanh" and config.gamma == 1.5 and config.p == 0.5
                and bool(np.all(np.isinf(config.torque_limits()))))

    def episode(self, sim: Simulator, gains, seed: int):
        """A zero-argument function running one whole episode from rest; returns
        ``(status, k, x, acc)`` (x, acc being arrays it reuses)."""
        if not self.supports(sim.config):
            raise ValueError("the C loop implements only NFTSMC-LESO, LESO, RK4, continuous "
                             "law, tanh, gamma 1.5 / p 0.5, no torque limit")
        g = sim.layout.validate(gains)
        if g.shape[0] != 1:
            raise ValueError("one gain vector")
        cfg = sim.cfg
        keep = dict(
            ref=np.ascontiguousarray(sim.ref, dtype=np.float64),
            gust=np.ascontiguousarray(sim.gust_table(seed), dtype=np.float64),
            gains=np.ascontiguousarray(sim.layout.to_kernel(g)[0], dtype=np.float64),
            b=np.ascontiguousarray(cfg[K.C_B0:K.C_B0 + 3]),
            inertia=np.ascontiguousarray(cfg[K.C_I0:K.C_I0 + 3]),
            x=np.zeros(K.NX), acc=np.zeros(K.NACC))
        kout = ctypes.c_long(0)
        dp = ctypes.POINTER(ctypes.c_double)
        p = {k: v.ctypes.data_as(dp) for k, v in keep.items()}
        n = sim.config.n_steps
        args = (n, 0, n, float(cfg[K.C_DT]), p["ref"], p["gust"], p["gains"], p["b"],
                p["inertia"], float(cfg[K.C_GAMMA]), float(cfg[K.C_ANGLE_MAX]),
                float(cfg[K.C_RATE_MAX]), p["x"], p["acc"], ctypes.byref(kout))
        fn, x, acc = self._fn, keep["x"], keep["acc"]

        def run():
            x.fill(0.0)
            acc.fill(0.0)
            status = fn(*args)
            _ = keep  # the arrays behind the pointers live as long as this closure
            return int(status), int(kout.value), x, acc

        return run


def compile_c_loop(flags: tuple[str, ...] = C_FLAGS) -> CLoop | None:
    """Compile ``loop.c`` into a temporary directory and load it; None if gcc is missing."""
    gcc = shutil.which("gcc")
    if gcc is None or not C_SOURCE.is_file():
        return None
    with tempfile.TemporaryDirectory(prefix="quad_att_c_") as tmp:
        so = os.path.join(tmp, "loop.so")
        cmd = [gcc, *flags, "-o", so, str(C_SOURCE), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0 and "-march=native" in flags:  # e.g. an unknown CPU
            flags = tuple(f for f in flags if f != "-march=native")
            cmd = [gcc, *flags, "-o", so, str(C_SOURCE), "-lm"]
            res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"compiling {C_SOURCE} failed:\n{' '.join(cmd)}\n{res.stderr}")
        lib = ctypes.CDLL(so)  # stays mapped after the directory is removed
    return CLoop(lib, flags)


def _rel(a, b) -> float:
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    den = np.maximum(np.abs(b), np.finfo(float).tiny)
    return float(np.max(np.abs(a - b) / den))


def c_vs_kernel(cloop: CLoop, sim: Simulator, gains, seed: int) -> dict[str, float]:
    """Max relative differences of per-channel ITSE, max|e|, max|u| (and of every accumulator)
    between the C loop and the kernel on one episode."""
    st = sim.run_batch(np.atleast_2d(gains), [seed], parallel=False)
    status, k, x, acc = cloop.episode(sim, gains, seed)()
    a = st.acc[0]
    return {"status_equal": float(status == int(st.status[0]) and k == int(st.k[0])),
            "itse": _rel(acc[_ITSE], a[_ITSE]), "me": _rel(acc[_ME], a[_ME]),
            "max_abs_u": _rel(acc[_MAXU], a[_MAXU]),
            "all": _rel(acc, a), "x": _rel(x, st.x[0]),
            "itse_c": acc[_ITSE].copy(), "itse_kernel": a[_ITSE].copy()}


# --------------------------------------------------------------------------------------------
# solve_ivp baseline
# --------------------------------------------------------------------------------------------
def ivp_closed_loop(config: SimConfig, gains, seed: int, rtol: float = 1e-6,
                    atol: float = 1e-9) -> dict:
    """The same closed loop as a continuous-time ODE for ``scipy.integrate.solve_ivp`` (RK45).

    RHS from pyref's per-equation functions (``nftsmc``, ``leso``, ``plant``); the gust torque
    is piecewise constant, looked up as ``gust_table(seed)[k, 0]`` with ``k = floor(t / dt)`` (the
    zoh value on the step), the reference likewise from the kernel's table (exact for the
    constant steps of paper-step); three extra states integrate t e^2 (the ITSE).
    Returns ITSE (3,), the number of RHS evaluations and the solver status.
    """
    from scipy.integrate import solve_ivp

    if not (config.controller == "nftsmc-leso" and config.observer == "leso"
            and np.all(np.isinf(config.torque_limits()))):
        raise ValueError("the solve_ivp baseline is written for NFTSMC-LESO without a limit")
    sim = Simulator(config)
    ref = sim.ref.tolist()
    gust = sim.gust_table(seed).tolist()
    n, dt = config.n_steps, config.dt
    b = [float(v) for v in config.params.b]
    scale = np.broadcast_to(np.asarray(config.inertia_scale, dtype=float), (3,))
    inertia = [float(v) for v in config.params.inertia * scale]
    g = [float(v) for v in np.asarray(gains, dtype=float).ravel()]
    gch = [g[4 * c: 4 * c + 4] for c in range(3)]
    gamma, p, mode = config.gamma, config.p, config.sig

    def rhs(t, y):
        yl = y.tolist()
        k = min(max(int(math.floor(t / dt)), 0), n - 1)
        rk = ref[k][0]
        angles = yl[0:3]
        rates = yl[3:6]
        z = (yl[6:9], yl[9:12], yl[12:15])
        torque = [pyref.nftsmc(z[c], rk[c][0], rk[c][1], rk[c][2], gch[c], b[c], gamma, p,
                               mode) for c in range(3)]
        out = rates + pyref.plant(angles, rates, torque, gust[k][0], inertia)
        for c in range(3):
            out += pyref.leso(z[c], angles[c], torque[c], b[c], gch[c][0])
        for c in range(3):
            e = rk[c][0] - angles[c]
            out.append(t * e * e)
        return out

    sol = solve_ivp(rhs, (0.0, config.horizon), np.zeros(18), method="RK45", rtol=rtol,
                    atol=atol)
    return {"itse": sol.y[15:18, -1].copy(), "nfev": int(sol.nfev), "status": int(sol.status)}


# --------------------------------------------------------------------------------------------
# timing
# --------------------------------------------------------------------------------------------
def _clock(fn, inner: int = 1) -> float:
    t0 = time.perf_counter()
    for _ in range(inner):
        fn()
    return (time.perf_counter() - t0) / inner


@numba.njit(parallel=True, nogil=True, cache=True)
def _spin_parallel(nwork, nblocks):  # pragma: no cover - calibration only
    out = np.zeros(nblocks)
    for b in numba.prange(nblocks):
        s = 0.0
        for i in range(nwork):
            s += math.tanh(i * 1e-9 + b)
        out[b] = s
    return out


def parallel_capacity(nthreads: int, seconds: float = 0.2) -> float:
    """Speed-up a trivially parallel numba loop gets on ``nthreads`` threads over 1 thread
    right now: the machine's available parallelism (other load on the cores lowers it)."""
    if nthreads <= 1:
        return 1.0
    old = numba.get_num_threads()
    _spin_parallel(10, nthreads)
    try:
        nwork = 1000
        numba.set_num_threads(1)
        while _clock(lambda: _spin_parallel(nwork, 1)) < seconds / 4:  # noqa: B023
            nwork *= 2
        ratios = []
        for _ in range(3):
            numba.set_num_threads(1)
            t1 = _clock(lambda: _spin_parallel(nwork, nthreads))
            numba.set_num_threads(nthreads)
            tn = _clock(lambda: _spin_parallel(nwork, nthreads))
            ratios.append(t1 / tn)
    finally:
        numba.set_num_threads(old)
    return statistics.median(ratios)


def _row(name, value, unit, baseline=None, target=None, *, lower_is_ok=False, ratio=None):
    if ratio is None and baseline is not None and value:
        ratio = baseline / value
    ok = None
    if target is not None:
        ok = bool(value <= target) if lower_is_ok else (ratio is not None and ratio >= target)
    return {"name": name, "value": value, "unit": unit, "baseline": baseline, "ratio": ratio,
            "target": target, "ok": ok}


def kernel_rows(repeats: int = 7, quick: bool = False, verbose: bool = True) -> list[dict]:
    """Measure the kernel and its baselines on the default task; one dict per row.

    ``quick``: at most 3 repetitions, no batch of 1000, solve_ivp on a 1 s horizon (x10).
    ``verbose``: print the accuracy checks (ITSE of each implementation) as they are made.
    """
    say = print if verbose else (lambda *a, **k: None)
    reps = max(1, min(repeats, 3) if quick else repeats)
    config = SimConfig()
    sim = Simulator(config)
    n = config.n_steps
    T = config.horizon
    gains = paper_gains("nftsmc-leso")
    g1 = gains[None, :]
    seed = 0
    nthreads = numba.get_num_threads()
    seeds20 = list(range(20))
    g20 = np.repeat(g1, 20, axis=0)
    # 1000 episodes over the 20-seed bank (a tuning run's pattern: many gain vectors, one
    # gust bank), so the per-seed gust tables come from the Simulator's cache as for B = 20
    seeds1000 = [i % 20 for i in range(1000)]
    g1000 = np.repeat(g1, 1000, axis=0)
    do_1000 = not quick

    # --- kernel callables (warm up: JIT compile / cache load, gust tables) ---------------
    def k_single():
        return sim.run_batch(g1, [seed], parallel=False)

    st_fresh = [sim.reset_batch(g1, [seed])]

    def k_call_only():  # the compiled call alone, on a state prepared outside the clock
        sim.run(st_fresh[0], n, parallel=False)

    def k_b20():
        return sim.run_batch(g20, seeds20)

    def k_b20_1thread():
        numba.set_num_threads(1)
        try:
            return sim.run_batch(g20, seeds20)
        finally:
            numba.set_num_threads(nthreads)

    def k_b1000():
        return sim.run_batch(g1000, seeds1000)

    # batch of 64 on one thread: lanes (advance_serial) against the same 64 one at a time
    # (advance_sequential); the gains spread log-normally around the paper's, one seed each
    lo, hi = np.asarray(sim.layout.lower, float), np.asarray(sim.layout.upper, float)
    g64 = np.clip(gains * np.exp(0.3 * np.random.default_rng(1).standard_normal((64, gains.size))),
                  lo, hi)
    seeds64 = list(range(64))

    def b64(fn):
        st = sim.reset_batch(g64, seeds64)
        fn(st.x, st.uh, st.acc, st.k, st.status, st.gains, n, sim.ref, st.gust, st.gidx,
           sim.cfg, sim.icfg)
        return st

    t0 = time.perf_counter()
    st_lanes, st_seq = b64(K.advance_serial), b64(K.advance_sequential)
    lanes_diff = max(float(np.max(np.abs(getattr(st_lanes, f) - getattr(st_seq, f))))
                     for f in ("x", "acc", "k", "status"))
    st_kernel = k_single()
    k_b20()
    k_b20_1thread()
    say(f"# warm-up (JIT compile or cache load) {time.perf_counter() - t0:.2f} s; "
        f"numba threads {nthreads}, cpus {os.cpu_count()}, load average "
        f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")

    # --- pyref (1 s horizon) --------------------------------------------------------------
    py_h = 1.0
    py_cfg = config.with_(horizon=py_h)
    py_scale = T / py_h

    def pyref_run():
        return pyref.simulate(py_cfg, gains, seed)

    # --- solve_ivp --------------------------------------------------------------------------
    ivp_h = 1.0 if quick else T
    ivp_cfg = config.with_(horizon=ivp_h)
    ivp_scale = T / ivp_h
    ivp_out = [None]

    def ivp_run():
        ivp_out[0] = ivp_closed_loop(ivp_cfg, gains, seed)

    # --- C loop --------------------------------------------------------------------------------
    rows_check = []
    cloop = compile_c_loop()
    c_run = None
    if cloop is None:
        say("# C loop: gcc not found, C rows skipped")
    else:
        chk = c_vs_kernel(cloop, sim, gains, seed)
        say("# C loop (" + " ".join(cloop.flags) + f"): ITSE C {chk['itse_c']} vs kernel "
            f"{chk['itse_kernel']}; max rel diff ITSE {chk['itse']:.1e}, ME {chk['me']:.1e}, "
            f"max|u| {chk['max_abs_u']:.1e}, all accumulators {chk['all']:.1e}, "
            f"state {chk['x']:.1e}")
        rows_check.append(_row("check: C loop per-channel ITSE vs kernel (max rel. diff)",
                               max(chk["itse"], chk["me"], chk["max_abs_u"])
                               if chk["status_equal"] else math.inf,
                               "rel", target=C_CHECK_RTOL, lower_is_ok=True))
        c_run = cloop.episode(sim, gains, seed)
        c_run()

    # --- interleaved repetitions -----------------------------------------------------------
    names = ["single", "call", "c", "b20", "b20_cpu", "b20_1", "pyref", "ivp", "spin", "b64_seq",
             "b64_lanes"] + (
        ["b1000", "b1000_cpu"] if do_1000 else [])
    times: dict[str, list[float]] = {k: [] for k in names}
    inner = 5  # kernel / C pairs per repetition (A, B, A, B, ...)
    for r in range(reps):
        for _ in range(inner):
            times["single"].append(_clock(k_single))
            if c_run is not None:
                times["c"].append(_clock(c_run))
            st_fresh[0] = sim.reset_batch(g1, [seed])
            times["call"].append(_clock(k_call_only))
        c0 = time.process_time()
        w20 = _clock(k_b20)
        times["b20_cpu"].append((time.process_time() - c0) / w20)
        times["b20"].append(w20 / 20)
        times["b20_1"].append(_clock(k_b20_1thread) / 20)
        for _ in range(2):  # A, B, A, B on the calling thread
            times["b64_seq"].append(_clock(lambda: b64(K.advance_sequential)) / 64)
            times["b64_lanes"].append(_clock(lambda: b64(K.advance_serial)) / 64)
        times["spin"].append(parallel_capacity(nthreads, 0.3))  # right after, same load
        times["pyref"].append(_clock(pyref_run) * py_scale)
        times["ivp"].append(_clock(ivp_run) * ivp_scale)
        if do_1000:
            c0 = time.process_time()
            w1000 = _clock(k_b1000)
            times["b1000_cpu"].append((time.process_time() - c0) / w1000)
            times["b1000"].append(w1000 / 1000)
        say(f"# repetition {r + 1}/{reps}: kernel 1 episode {times['single'][-1] * 1e3:.2f} ms"
            + (f", C {times['c'][-1] * 1e3:.2f} ms" if c_run is not None else ""))
    med = {k: statistics.median(v) for k, v in times.items() if v}
    say(f"# load average after the runs {' '.join(f'{v:.2f}' for v in os.getloadavg())}")

    # --- accuracy check of the solve_ivp baseline ----------------------------------------------
    ivp = ivp_out[0]
    itse_k = (st_kernel.itse[0] if ivp_h == T
              else Simulator(ivp_cfg).run_batch(g1, [seed], parallel=False).itse[0])
    ivp_rel = _rel(ivp["itse"], itse_k)
    say(f"# solve_ivp RK45 ({ivp_h:g} s, {ivp['nfev']} RHS calls, status {ivp['status']}): "
        f"ITSE {np.array2string(ivp['itse'], precision=7)} vs kernel "
        f"{np.array2string(itse_k, precision=7)}, max rel diff {ivp_rel:.1e}")

    # --- rows --------------------------------------------------------------------------------
    ms = 1e3
    single = med["single"]
    rows = [
        _row("kernel: 1 episode, serial run_batch", single * ms, "ms/episode"),
        _row("kernel: 1 episode, compiled call only (no reset_batch)", med["call"] * ms,
             "ms/episode"),
        _row("kernel: batch 20, 1 thread", med["b20_1"] * ms, "ms/episode"),
        _row(f"kernel: batch 20, {nthreads} threads (ratio = vs 1 thread)", med["b20"] * ms,
             "ms/episode", med["b20_1"] * ms, PARALLEL_TARGET if nthreads > 1 else None),
        _row(f"  batch 20, {nthreads} threads: process CPU time / wall time", med["b20_cpu"],
             "cores"),
        _row(f"  calibration: trivial numba prange loop, {nthreads} threads vs 1 (machine now)",
             med["spin"], "x"),
        _row("  batch 20 parallel ratio / calibration ratio (use of the available cores)",
             (med["b20_1"] / med["b20"]) / med["spin"], "-"),
        _row("kernel: batch 64, calling thread, one episode at a time", med["b64_seq"] * ms,
             "ms/episode"),
        _row(f"kernel: batch 64, calling thread, in lanes of up to {K.LANES} (ratio = vs one "
             "at a time)", med["b64_lanes"] * ms, "ms/episode", med["b64_seq"] * ms,
             LANES_TARGET),
        _row("check: lanes vs one at a time, batch 64 (max abs. diff, state and accumulators)",
             lanes_diff, "abs", target=0.0, lower_is_ok=True),
    ]
    if do_1000:
        rows.append(_row(f"kernel: batch 1000 (20 seeds), {nthreads} threads "
                         "(ratio = vs 1 episode)", med["b1000"] * ms, "ms/episode", single * ms))
        rows.append(_row(f"  batch 1000, {nthreads} threads: process CPU time / wall time",
                         med["b1000_cpu"], "cores"))
    rows.append(_row(f"kernel vs pyref.simulate ({py_h:g} s horizon x{py_scale:g})",
                     single * ms, "ms/episode", med["pyref"] * ms, PYREF_TARGET))
    rows.append(_row(f"kernel vs solve_ivp RK45 rtol 1e-6 atol 1e-9 ({ivp_h:g} s"
                     + (f" x{ivp_scale:g})" if ivp_scale != 1 else ")"),
                     single * ms, "ms/episode", med["ivp"] * ms, IVP_TARGET))
    rows.append(_row(f"check: solve_ivp ITSE vs kernel ({ivp_h:g} s, max rel. diff)", ivp_rel,
                     "rel", target=IVP_CHECK_RTOL, lower_is_ok=True))
    if c_run is not None:
        flags = " ".join(f for f in cloop.flags if f not in ("-shared", "-fPIC"))
        rows.append(_row(f"kernel vs C loop gcc {flags} "
                         f"(target kernel/C <= {C_TARGET:g}: ratio >= {1 / C_TARGET:.3f})",
                         single * ms, "ms/episode", med["c"] * ms, 1.0 / C_TARGET))
        rows.append(_row("kernel (compiled call only) vs C loop, per RK4 step",
                         med["call"] / n * 1e9, "ns/step", med["c"] / n * 1e9))
        rows.extend(rows_check)
    else:
        rows.append(_row("kernel vs C loop: SKIPPED (gcc not found)", math.nan, "ms/episode"))
    return rows


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    print_rows(kernel_rows(repeats=a.repeats, quick=a.quick))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
