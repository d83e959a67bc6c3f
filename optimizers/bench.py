"""Optimizer overhead per evaluation (ask + tell; the objective excluded).

Costs are precomputed random numbers, so only the optimizer's own work is timed.
``python -m optimizers.bench [--dim D] [--budget N] [--repeats R] [names...]`` prints a table.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from .registry import available, make

__all__ = ["overhead_rows", "main"]


def overhead_rows(dim: int = 12, budget: int = 2000, names=None, repeats: int = 3) -> list[dict]:
    """Rows ``{"name", "us_per_eval", "us_per_eval_min", "batch", "asks", "dim", "budget",
    "repeats"}``; ``us_per_eval`` is the median over ``repeats`` of the total ask + tell time
    divided by the budget (construction excluded, first-ask lazy set-up included)."""
    rows = []
    for name in (available() if names is None else names):
        times, asks, batch = [], 0, 0
        for r in range(repeats):
            costs = np.random.default_rng(1000 + r).random(budget)
            opt = make(name, dim=dim, budget=budget, seed=r)
            total, i, asks = 0.0, 0, 0
            try:
                while not opt.stop():
                    t0 = time.perf_counter()
                    U = opt.ask()
                    t1 = time.perf_counter()
                    c = costs[i: i + U.shape[0]]
                    t2 = time.perf_counter()
                    opt.tell(U, c)
                    total += (t1 - t0) + (time.perf_counter() - t2)
                    i += U.shape[0]
                    asks += 1
                    batch = max(batch, U.shape[0])
            finally:
                opt.close()
            times.append(total / budget * 1e6)
        rows.append({"name": name, "us_per_eval": float(np.median(times)),
                     "us_per_eval_min": float(np.min(times)), "batch": batch, "asks": asks,
                     "dim": dim, "budget": budget, "repeats": repeats})
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m optimizers.bench")
    ap.add_argument("names", nargs="*")
    ap.add_argument("--dim", type=int, default=12)
    ap.add_argument("--budget", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    print(f"optimizer overhead, dim={a.dim}, budget={a.budget}, median of {a.repeats}")
    print(f"{'name':16s} {'us/eval':>9s} {'min':>9s} {'batch':>5s} {'asks':>5s}")
    for row in overhead_rows(a.dim, a.budget, a.names or None, a.repeats):
        print(f"{row['name']:16s} {row['us_per_eval']:9.1f} {row['us_per_eval_min']:9.1f} "
              f"{row['batch']:5d} {row['asks']:5d}", flush=True)


if __name__ == "__main__":
    main()
