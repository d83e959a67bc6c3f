"""Standard test functions for every registered optimizer: median and IQR of the final best.

Functions (``d``-dimensional, minimum 0), searched in the unit cube through
``x = 10 u - 5`` (the box ``[-5, 5]^d``) with the optimum shifted to
``x_opt = default_rng(2026).uniform(-4, 4, d)`` (inside the box, away from its centre and faces):

* ``sphere``      ``sum z_i^2``,                                   ``z = x - x_opt``
* ``ellipsoid``   ``sum 10^(6 (i - 1)/(d - 1)) z_i^2``             (condition number 1e6)
* ``rosenbrock``  ``sum 100 (z_{i+1} - z_i^2)^2 + (1 - z_i)^2``,    ``z = x - x_opt + 1``
* ``rastrigin``   ``10 d + sum z_i^2 - 10 cos(2 pi z_i)``

``python -m experiments.bench.suite --budget 2000 --seeds 10 --dim 10 [names...]`` prints a markdown
table (one row per optimizer, one column per function: median [IQR] of the best cost after the
budget, over seeds ``0..S-1``). ``--jsonl FILE`` appends one JSON line per run (so slow
optimizers can run in separate chunks), ``--table FILE...`` prints the table from such files.
"""

from __future__ import annotations

import datetime
import json
import time
from typing import Callable

import numpy as np

from experiments.cliargs import sweep_parser
from optimizers import available, make, minimize

__all__ = ["FUNCTIONS", "x_opt", "run_one", "table", "main"]


def x_opt(d: int) -> np.ndarray:
    """The shifted optimum in box coordinates."""
    return np.random.default_rng(2026).uniform(-4.0, 4.0, d)


def _box(U: np.ndarray) -> np.ndarray:
    return 10.0 * np.asarray(U) - 5.0


def sphere(U):
    z = _box(U) - x_opt(np.shape(U)[1])
    return np.sum(z**2, axis=1)


def ellipsoid(U):
    d = np.shape(U)[1]
    z = _box(U) - x_opt(d)
    w = 10.0 ** (6.0 * np.arange(d) / max(d - 1, 1))
    return np.sum(w * z**2, axis=1)


def rosenbrock(U):
    z = _box(U) - x_opt(np.shape(U)[1]) + 1.0
    return np.sum(100.0 * (z[:, 1:] - z[:, :-1] ** 2) ** 2 + (1.0 - z[:, :-1]) ** 2, axis=1)


def rastrigin(U):
    d = np.shape(U)[1]
    z = _box(U) - x_opt(d)
    return 10.0 * d + np.sum(z**2 - 10.0 * np.cos(2.0 * np.pi * z), axis=1)


FUNCTIONS: dict[str, Callable] = {"sphere": sphere, "ellipsoid": ellipsoid,
                                  "rosenbrock": rosenbrock, "rastrigin": rastrigin}


def run_one(name: str, fname: str, dim: int, budget: int, seed: int) -> dict:
    t = time.perf_counter()
    res = minimize(FUNCTIONS[fname], make(name, dim=dim, budget=budget, seed=seed))
    return {"name": name, "function": fname, "dim": dim, "budget": budget, "seed": seed,
            "cost": float(res.cost), "n_evals": res.n_evals,
            "seconds": time.perf_counter() - t}


def _fmt(x: float) -> str:
    return f"{x:.2g}" if x != 0 else "0"


def table(rows: list[dict]) -> str:
    """Markdown table: median [q25, q75] (n seeds) per optimizer and function."""
    names = list(dict.fromkeys(r["name"] for r in rows))
    fnames = [f for f in FUNCTIONS if any(r["function"] == f for r in rows)]
    out = ["| optimizer | " + " | ".join(fnames) + " | seeds | s/run |",
           "|---|" + "---:|" * (len(fnames) + 2)]
    for n in names:
        cells, seeds, secs = [], set(), []
        for f in fnames:
            c = np.array([r["cost"] for r in rows if r["name"] == n and r["function"] == f])
            secs += [r["seconds"] for r in rows if r["name"] == n and r["function"] == f]
            seeds.add(len(c))
            if c.size:
                q1, med, q3 = np.percentile(c, [25, 50, 75])
                cells.append(f"{_fmt(med)} [{_fmt(q1)}, {_fmt(q3)}]")
            else:
                cells.append("-")
        out.append(f"| `{n}` | " + " | ".join(cells) +
                   f" | {'/'.join(str(s) for s in sorted(seeds))} | {np.mean(secs):.2g} |")
    return "\n".join(out)


def main(argv=None) -> None:
    ap = sweep_parser("python -m experiments.bench.suite", __doc__, dim=10, budget=2000)
    ap.add_argument("--functions", default=",".join(FUNCTIONS))
    ap.add_argument("--exclude", default="", help="comma-separated names to skip")
    ap.add_argument("--jsonl", help="append one JSON line per run to this file")
    ap.add_argument("--table", nargs="+", metavar="FILE", help="print the table of JSONL files")
    a = ap.parse_args(argv)
    if a.table:
        rows = [json.loads(line) for fn in a.table for line in open(fn) if line.strip()]
        print(table(rows))
        return
    names = a.names or [n for n in available() if n not in a.exclude.split(",")]
    fnames = a.functions.split(",")
    t0 = time.perf_counter()
    rows = []
    for n in names:
        for f in fnames:
            for s in range(a.seeds):
                r = run_one(n, f, a.dim, a.budget, s)
                rows.append(r)
                if a.jsonl:
                    with open(a.jsonl, "a") as fh:
                        fh.write(json.dumps(r) + "\n")
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    print(f"dim={a.dim}, budget={a.budget}, seeds 0..{a.seeds - 1}, {stamp}, "
          f"wall {time.perf_counter() - t0:.0f} s")
    print(table(rows))


if __name__ == "__main__":
    main()
