"""Optimizer overhead per evaluation (ask + tell; the objective excluded).

Costs are precomputed random numbers, so only the optimizer's own work is timed.
``python -m experiments.bench.overhead [--dim D] [--budget N] [--repeats R] [names...]``
prints a table.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from optimizers import available, make

__all__ = ["overhead_rows", "main"]


def overhead_rows(dim: int = 12, budget: int = 2000, names=None, repeats: int = 3,
                  clock: str = "wall") -> list[dict]:
    """Rows ``{"name", "us_per_eval", "us_per_eval_min", "batch", "asks", "dim", "budget",
    "repeats", "clock"}``; ``us_per_eval`` is the median over ``repeats`` of the total ask + tell
    time divided by the budget (construction excluded, first-ask lazy set-up included).

    ``clock="wall"`` times with ``time.perf_counter``; ``clock="cpu"`` with
    ``time.process_time`` (CPU time of the whole process, worker threads included), which is
    far less inflated than wall time on a machine shared with other jobs.
    """
    if clock not in ("wall", "cpu"):
        raise ValueError(f"clock must be 'wall' or 'cpu', got {clock!r}")
    now = time.perf_counter if clock == "wall" else time.process_time
    rows = []
    for name in (available() if names is None else names):
        times, asks, batch = [], 0, 0
        for r in range(repeats):
            costs = np.random.default_rng(1000 + r).random(budget)
            opt = make(name, dim=dim, budget=budget, seed=r)
            total, i, asks = 0.0, 0, 0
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
            times.append(total / budget * 1e6)
        rows.append({"name": name, "us_per_eval": float(np.median(times)),
                     "us_per_eval_min": float(np.min(times)), "batch": batch, "asks": asks,
                     "dim": dim, "budget": budget, "repeats": repeats, "clock": clock})
    return rows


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
