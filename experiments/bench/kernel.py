"""The ``kernel`` rows of ``quadatt bench``: the compiled kernel against its baselines.

Task: the default closed loop (``SimConfig()``: paper-step, NFTSMC-LESO with the
gamma = 1.5 / p = 0.5 sqrt fast path and tanh, LESO, RK4 at dt = 1 ms, continuous control law,
zoh gust of amplitude 1, 10 s horizon) with the paper's gains (Table 2), or, for the batches
of 64, 64 gain vectors spread log-normally around them (one gust seed each).

Rows (:func:`kernel_cases`, timed by :func:`experiments.bench.timer.measure`; ``ratio`` is the
speed-up of the kernel over the baseline): one episode; batches of 20 on one thread and on all
numba threads (target >= 1.7 on 2 cores, with the process CPU / wall time and what a trivial
nogil loop gains on the same threads at that moment); a batch of 64 on one thread in lanes
against the same 64 one at a time (with the check that both give the same numbers to the last
bit) and against the scalar C -O3 loop with libm's tanh running the same 64 (target >= 2);
a batch of 1000; the plain-Python reference ``pyref.simulate``; ``solve_ivp`` (RK45, rtol
1e-6) on the same continuous-time loop (its ITSE checked to a few significant figures); the
C loop on one episode (target kernel / C <= 1.5), checked against the kernel to 1e-10 with
libm's tanh and to the last bit with the kernel's.

Run ``python -m experiments.bench.kernel`` (``--quick`` for a short run).
"""
from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

from quad_att_env import kernel, pyref
from quad_att_env.params import paper_gains
from quad_att_env.sim import SimConfig, Simulator

from .baselines import C_FLAGS, OWN_TANH, c_vs_kernel, compile_c_loop, ivp_closed_loop, rel_diff
from .timer import Case, Derived, Skip, Static, Timed

PARALLEL_TARGET = 1.7  # batch-20 throughput on all cores / on 1 core
LANES_TARGET = 1.3  # batch-64 throughput in lanes / one at a time, one thread
LANES_C_TARGET = 2.0  # batch-64 throughput in lanes / the scalar C loop (libm tanh)
PYREF_TARGET = 100.0
IVP_TARGET = 30.0
C_TARGET = 1.5  # kernel time / C time at most
C_CHECK_RTOL = 1e-10
IVP_CHECK_RTOL = 1e-3  # "a few significant figures"


@numba.njit(nogil=True, cache=True)
def _spin(nwork, b):  # pragma: no cover - calibration only
    s = 0.0
    for i in range(nwork):
        s += math.tanh(i * 1e-9 + b)
    return s


class KernelBench:
    """What the kernel rows time, built once: the simulator, gain sets, baselines."""

    def __init__(self, quick: bool = False):
        self.quick = quick
        self.config = SimConfig()
        self.sim = Simulator(self.config)
        self.n = self.config.n_steps
        self.gains = paper_gains("nftsmc-leso")
        self.g1 = self.gains[None, :]
        self.nthreads = numba.get_num_threads()
        lo = np.asarray(self.sim.layout.lower, float)
        hi = np.asarray(self.sim.layout.upper, float)
        rng = np.random.default_rng(1)
        self.g64 = np.clip(self.gains * np.exp(0.3 * rng.standard_normal((64, 12))), lo, hi)
        self.fresh = None
        self._cloop = {}
        self._pools = {}

    # --- the kernel --------------------------------------------------------------------------
    def episode(self) -> Timed:
        return Timed(lambda: self.sim.run_batch(self.g1, [0], parallel=False))

    def call_only(self, per: float = 1.0) -> Timed:
        """The compiled call alone, on a state prepared outside the clock."""
        def fresh():
            self.fresh = self.sim.reset_batch(self.g1, [0])
        return Timed(lambda: self.sim.run(self.fresh, self.n, parallel=False), per=per,
                     before=fresh)

    def batch(self, b: int, threads: int | None = None, nseeds: int | None = None) -> Timed:
        g = np.repeat(self.g1, b, axis=0)
        seeds = [i % (nseeds or b) for i in range(b)]

        def run():
            if threads is None:
                return self.sim.run_batch(g, seeds)
            old = numba.get_num_threads()
            numba.set_num_threads(threads)
            try:
                return self.sim.run_batch(g, seeds)
            finally:
                numba.set_num_threads(old)
        return Timed(run, per=b)

    def b64(self, fn) -> Timed:
        """The batch of 64 through kernel function ``fn`` on the calling thread."""
        sim = self.sim

        def run():
            st = sim.reset_batch(self.g64, list(range(64)))
            fn(st.batch(sim.ref, sim.cfg, sim.icfg), self.n)
            return st
        return Timed(run, per=64)

    def lanes_check(self) -> Static:
        a, b = self.b64(kernel.advance_serial).fn(), self.b64(kernel.advance_sequential).fn()
        assert np.all(b.k == self.n), "the batch of 64 must run to the end"  # fair per episode
        return Static(max(float(np.max(np.abs(getattr(a, f) - getattr(b, f))))
                          for f in ("x", "uh", "acc", "k", "status")))

    # --- baselines ---------------------------------------------------------------------------
    def spin(self, threads: int) -> Timed:
        """A trivially parallel nogil loop on ``threads`` Python threads (as the kernel runs
        its chunks): what the cores give right now."""
        nwork = 4_000_000
        if threads not in self._pools:
            self._pools[threads] = ThreadPoolExecutor(max(threads, 1))
        pool = self._pools[threads]
        blocks = range(self.nthreads)
        return Timed(lambda: list(pool.map(lambda b: _spin(nwork, b), blocks)),
                     per=self.nthreads)

    def pyref(self) -> Timed:
        h = 1.0  # a 1 s horizon, counted as a tenth of an episode
        cfg = self.config.with_(horizon=h)
        return Timed(lambda: pyref.simulate(cfg, self.gains, 0), per=h / self.config.horizon)

    def ivp_horizon(self) -> float:
        return 1.0 if self.quick else self.config.horizon

    def ivp(self) -> Timed:
        h = self.ivp_horizon()
        cfg = self.config.with_(horizon=h)
        return Timed(lambda: ivp_closed_loop(cfg, self.gains, 0), per=h / self.config.horizon)

    def ivp_check(self) -> Static:
        h = self.ivp_horizon()
        cfg = self.config.with_(horizon=h)
        out = ivp_closed_loop(cfg, self.gains, 0)
        itse = Simulator(cfg).run_batch(self.g1, [0], parallel=False).itse[0]
        return Static(rel_diff(out["itse"], itse))

    def cloop(self, own_tanh: bool = False):
        if own_tanh not in self._cloop:
            c = compile_c_loop(C_FLAGS + OWN_TANH if own_tanh else C_FLAGS)
            if c is None:
                raise Skip("gcc not found")
            self._cloop[own_tanh] = c
        return self._cloop[own_tanh]

    def c_episode(self) -> Timed:
        return Timed(self.cloop().episode(self.sim, self.gains, 0))

    def c_per_step(self) -> Timed:
        return Timed(self.cloop().episode(self.sim, self.gains, 0), per=self.n)

    def c_b64(self) -> Timed:
        return Timed(self.cloop().episodes(self.sim, self.g64, range(64)), per=64)

    def c_check(self, own_tanh: bool) -> Static:
        d = c_vs_kernel(self.cloop(own_tanh), self.sim, self.gains, 0)
        if not d["status_equal"]:
            return Static(math.inf)
        return Static(d["bits"] if own_tanh else max(d["itse"], d["me"], d["max_abs_u"]))


def kernel_cases(quick: bool = False) -> list:
    """The kernel rows (see the module docstring), in table order."""
    kb = KernelBench(quick)
    nt = kb.nthreads
    return [
        Case("episode", "kernel: 1 episode, serial run_batch", "ms/episode",
             lambda: (kb.episode(), None), inner=5),
        Case("call", "kernel: 1 episode, compiled call only (no reset_batch)", "ms/episode",
             lambda: (kb.call_only(), None), inner=5),
        Derived("b20_1", "kernel: batch 20, 1 thread", "ms/episode",
                lambda m: m["b20"].baseline(), needs=("b20",)),
        Case("b20", f"kernel: batch 20, {nt} threads (ratio = vs 1 thread)", "ms/episode",
             lambda: (kb.batch(20), kb.batch(20, threads=1)),
             target=PARALLEL_TARGET if nt > 1 else None),
        Derived("b20_cpu", f"  batch 20, {nt} threads: process CPU time / wall time", "cores",
                lambda m: m["b20"].cores(), needs=("b20",)),
        Case("spin", f"  calibration: trivial nogil loop, {nt} threads vs 1 (machine now)",
             "ms/block", lambda: (kb.spin(nt), kb.spin(1))),
        Derived("b20_use", "  batch 20 parallel ratio / calibration ratio (use of the "
                "available cores)", "-", lambda m: m["b20"].ratio() / m["spin"].ratio(),
                needs=("b20", "spin")),
        Derived("b64_seq", "kernel: batch 64, calling thread, one episode at a time",
                "ms/episode", lambda m: m["lanes"].baseline(), needs=("lanes",)),
        Case("lanes", f"kernel: batch 64, calling thread, in lanes of up to {kernel.LANES} "
             "(ratio = vs one at a time)", "ms/episode",
             lambda: (kb.b64(kernel.advance_serial), kb.b64(kernel.advance_sequential)),
             target=LANES_TARGET),
        Case("lanes_check", "check: lanes vs one at a time, batch 64 (max abs. diff, state and "
             "accumulators)", "abs", kb.lanes_check, kind="static", limit=0.0),
        Case("lanes_c", "kernel: batch 64 in lanes, 1 thread, vs the scalar C -O3 loop "
             "(libm tanh) on the same 64", "ms/episode",
             lambda: (kb.b64(kernel.advance_serial), kb.c_b64()), target=LANES_C_TARGET),
        Case("b1000", f"kernel: batch 1000 (20 seeds), {nt} threads (ratio = vs 1 episode)",
             "ms/episode", lambda: (kb.batch(1000, nseeds=20), kb.episode()), quick=False),
        Derived("b1000_cpu", f"  batch 1000, {nt} threads: process CPU time / wall time",
                "cores", lambda m: m["b1000"].cores(), needs=("b1000",), quick=False),
        Case("pyref", "kernel vs pyref.simulate (1 s horizon x10)", "ms/episode",
             lambda: (kb.episode(), kb.pyref()), target=PYREF_TARGET),
        Case("ivp", f"kernel vs solve_ivp RK45 rtol 1e-6 atol 1e-9 ({kb.ivp_horizon():g} s"
             + (" x10)" if quick else ")"), "ms/episode", lambda: (kb.episode(), kb.ivp()),
             target=IVP_TARGET),
        Case("ivp_check", f"check: solve_ivp ITSE vs kernel ({kb.ivp_horizon():g} s, max rel. "
             "diff)", "rel", kb.ivp_check, kind="static", limit=IVP_CHECK_RTOL),
        Case("c", "kernel vs C loop gcc " + " ".join(C_FLAGS[:4]) + f" (libm tanh; target "
             f"kernel/C <= {C_TARGET:g}: ratio >= {1 / C_TARGET:.3f})", "ms/episode",
             lambda: (kb.episode(), kb.c_episode()), target=1.0 / C_TARGET, inner=5),
        Case("c_step", "kernel (compiled call only) vs C loop, per RK4 step", "ns/step",
             lambda: (kb.call_only(per=kb.n), kb.c_per_step()), inner=5),
        Case("c_check", "check: C loop (libm tanh) per-channel ITSE, ME, max|u| vs kernel "
             "(max rel. diff)", "rel", lambda: kb.c_check(False), kind="static",
             limit=C_CHECK_RTOL),
        Case("c_bits", "check: C loop with the kernel's tanh vs kernel (max abs. diff, state "
             "and accumulators)", "abs", lambda: kb.c_check(True), kind="static", limit=0.0),
    ]


def main(argv=None) -> int:
    import argparse

    from .table import print_rows
    from .timer import measure

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    print_rows(measure(kernel_cases(a.quick), repeats=a.repeats, quick=a.quick))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
