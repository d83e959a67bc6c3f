"""Optimizer overhead per evaluation (ask + tell; the objective excluded).

Costs are precomputed random numbers, so only the optimizer's own work is timed.
``python -m experiments.bench.overhead [--dim D] [--budget N] [--repeats R] [names...]``
prints a table; :func:`optimizer_cases` are the ``optimizers`` rows of ``quadatt bench``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from optimizers import available, make

from .timer import Case, Timed

__all__ = ["ask_tell_seconds", "overhead_rows", "optimizer_cases", "main"]

# optimizers held to the 100 us/eval overhead target (the batch-1 and library-backed ones
# are reported, not targeted)
TARGETED = ("afoa", "afoa-scaled", "foa", "foa-direct", "iga", "random", "sobol", "de")
BENCH_NAMES = ("afoa", "afoa-scaled", "foa", "foa-direct", "iga", "random", "sobol", "de",
               "cmaes", "cmaes-ipop", "one-plus-one-es")
OVERHEAD_LIMIT_US = 100.0


def ask_tell_seconds(name: str, dim: int, budget: int, seed: int = 0,
                     clock: str = "wall") -> tuple[float, int, int]:
    """One run of ``name`` to its budget on precomputed costs: (seconds spent in ask and tell,
    number of asks, largest batch). Construction excluded, first-ask lazy set-up included."""
    now = time.perf_counter if clock == "wall" else time.process_time
    costs = np.random.default_rng(1000 + seed).random(budget)
    opt = make(name, dim=dim, budget=budget, seed=seed)
    total, i, asks, batch = 0.0, 0, 0, 0
    try:
        while not opt.stop():
            t0 = now()
            U = opt.ask()
            t1 = now()
            c = costs[i: i + U.shape[0]]
            t2 = now()
            opt.tell(U, c)
            total += (t1 - t0) + (now() - t2)
            i += U.shape[0]
            asks += 1
            batch = max(batch, U.shape[0])
    finally:
        opt.close()
    return total, asks, batch


def overhead_rows(dim: int = 12, budget: int = 2000, names=None, repeats: int = 3,
                  clock: str = "wall") -> list[dict]:
    """Rows ``{"name", "us_per_eval", "us_per_eval_min", "batch", "asks", "dim", "budget",
    "repeats", "clock"}``; ``us_per_eval`` is the median over ``repeats`` runs (seeds 0, 1, ...)
    of :func:`ask_tell_seconds` divided by the budget.

    ``clock="wall"`` times with ``time.perf_counter``; ``clock="cpu"`` with
    ``time.process_time`` (CPU time of the whole process, worker threads included), which is
    far less inflated than wall time on a machine shared with other jobs.
    """
    if clock not in ("wall", "cpu"):
        raise ValueError(f"clock must be 'wall' or 'cpu', got {clock!r}")
    rows = []
    for name in (available() if names is None else names):
        times, asks, batch = [], 0, 0
        for r in range(repeats):
            total, asks, b = ask_tell_seconds(name, dim, budget, r, clock)
            batch = max(batch, b)
            times.append(total / budget * 1e6)
        rows.append({"name": name, "us_per_eval": float(np.median(times)),
                     "us_per_eval_min": float(np.min(times)), "batch": batch, "asks": asks,
                     "dim": dim, "budget": budget, "repeats": repeats, "clock": clock})
    return rows


def optimizer_cases(episode: Timed | None, names=BENCH_NAMES, dim: int = 12,
                    budget: int = 2000) -> list[Case]:
    """One row per optimizer: ask + tell microseconds per evaluation; baseline (if given)
    ``episode``, one simulated episode, so that the ratio is the overhead's share of an
    evaluation's cost. The targeted ones are held to 100 us/eval."""
    def setup(name):
        run = Timed(lambda: ask_tell_seconds(name, dim, budget)[0], per=budget, self_timed=True)
        return run, episode
    return [Case(f"overhead_{n}", f"optimizer overhead {n} (ask+tell, d={dim}, budget {budget})",
                 "us/eval", lambda n=n: setup(n), kind="cost",
                 limit=OVERHEAD_LIMIT_US if n in TARGETED else None) for n in names]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m experiments.bench.overhead")
    ap.add_argument("names", nargs="*")
    ap.add_argument("--dim", type=int, default=12)
    ap.add_argument("--budget", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cpu", action="store_true", help="CPU time instead of wall time")
    a = ap.parse_args(argv)
    clock = "cpu" if a.cpu else "wall"
    print(f"optimizer overhead ({clock} time), dim={a.dim}, budget={a.budget}, "
          f"median of {a.repeats}")
    print(f"{'name':16s} {'us/eval':>9s} {'min':>9s} {'batch':>5s} {'asks':>5s}")
    for row in overhead_rows(a.dim, a.budget, a.names or None, a.repeats, clock):
        print(f"{row['name']:16s} {row['us_per_eval']:9.1f} {row['us_per_eval_min']:9.1f} "
              f"{row['batch']:5d} {row['asks']:5d}", flush=True)


if __name__ == "__main__":
    main()
