"""Structural-bias probe: where does an optimizer put its best point on pure noise?

On an objective whose costs are i.i.d. ``U(0, 1)`` (from a Generator seeded apart from the
optimizer), the best evaluated point carries no information, so an unbiased search puts it
uniformly in the cube: mean normalised position 0.5 and a small Kolmogorov-Smirnov distance of
the pooled coordinates from ``U(0, 1)`` (Kononova et al. 2015, "Structural bias in
population-based algorithms").

``python -m experiments.bench.bias [--budget N] [--seeds S] [--dim D] [names...]`` prints a table
for every registered optimizer (or the names given).
"""

from __future__ import annotations

import time
from typing import Iterable

import numpy as np
from scipy import stats

from experiments.cliargs import sweep_parser
from optimizers import available, make, minimize

__all__ = ["structural_bias", "main"]


def structural_bias(name: str, dim: int = 12, budget: int = 1000,
                    seeds: Iterable[int] = range(10), **params) -> dict:
    """Run ``name`` on pure noise for each seed; pool the best points' coordinates.

    Returns ``{"name", "dim", "budget", "n_seeds", "mean", "ks", "ks_pvalue", "corner"}``:
    ``mean`` is the mean normalised coordinate of the best points (unbiased ~0.5), ``ks`` the
    KS statistic of the pooled coordinates vs ``U(0, 1)`` with its p-value (coordinates of one
    point are pooled as if independent), ``corner`` the share of coordinates within 0.05 of a
    face (uniform: 0.1).
    """
    best = []
    seeds = list(seeds)
    for s in seeds:
        noise = np.random.default_rng([int(s), 0x5EED])     # separate from the optimizer's
        opt = make(name, dim=dim, budget=budget, seed=int(s), **params)
        res = minimize(lambda X, noise=noise: noise.random(X.shape[0]), opt)
        best.append(res.u)
    pooled = np.concatenate(best)
    ks = stats.kstest(pooled, "uniform")
    return {"name": name, "dim": dim, "budget": budget, "n_seeds": len(seeds),
            "mean": float(pooled.mean()), "ks": float(ks.statistic),
            "ks_pvalue": float(ks.pvalue),
            "corner": float(np.mean((pooled < 0.05) | (pooled > 0.95)))}


def main(argv=None) -> None:
    a = sweep_parser("python -m experiments.bench.bias", __doc__, dim=12,
                     budget=1000).parse_args(argv)
    names = a.names or available()
    print(f"structural bias on pure noise: dim={a.dim}, budget={a.budget}, seeds=0..{a.seeds - 1}")
    print(f"{'name':16s} {'mean':>6s} {'KS':>6s} {'KS p':>9s} {'corner':>6s} {'time s':>7s}")
    for n in names:
        t = time.perf_counter()
        r = structural_bias(n, dim=a.dim, budget=a.budget, seeds=range(a.seeds))
        print(f"{n:16s} {r['mean']:6.3f} {r['ks']:6.3f} {r['ks_pvalue']:9.2g} "
              f"{r['corner']:6.3f} {time.perf_counter() - t:7.1f}", flush=True)


if __name__ == "__main__":
    main()
