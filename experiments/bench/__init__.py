"""`quadatt bench`: every speed figure of the project, as ratios against baselines measured in
the same command (machines here are shared and noisy: medians and ratios, never one time).

Sections: ``kernel`` (single episode, batches of 20 and 1000, the plain-Python reference,
scipy's solve_ivp, an equivalent C -O3 loop), ``env`` (single env vs CartPole-v1, vector env vs
the batch kernel), ``optimizers`` (ask + tell overhead per evaluation vs one simulated episode).
"""
from __future__ import annotations

import json
import sys

from .table import print_rows

SECTIONS = ("kernel", "env", "optimizers")
# optimizers held to the 100 us/eval overhead target (the batch-1 and library-backed ones
# are reported, not targeted)
TARGETED = ("afoa", "afoa-scaled", "foa", "foa-direct", "iga", "random", "sobol", "de")


def optimizer_rows(episode_seconds: float | None, repeats: int) -> list[dict]:
    from .overhead import overhead_rows

    names = ["afoa", "afoa-scaled", "foa", "foa-direct", "iga", "random", "sobol", "de", "cmaes",
             "cmaes-ipop", "one-plus-one-es"]
    rows = []
    for r in overhead_rows(dim=12, budget=2000, names=names, repeats=repeats):
        us = float(r["us_per_eval"])
        row = {"name": f"optimizer overhead {r['name']} (ask+tell, d=12, budget 2000)",
               "value": us, "unit": "us/eval",
               "target": 100.0 if r["name"] in TARGETED else None}
        if episode_seconds:
            row["baseline"] = f"1 episode = {episode_seconds * 1e6:.4g} us"
            row["ratio"] = us * 1e-6 / episode_seconds  # share of one episode's cost
        if row["target"]:
            row["ok"] = us <= 100.0
        rows.append(row)
    return rows


def run_bench(sections=SECTIONS, repeats: int = 5, quick: bool = False) -> list[dict]:
    rows: list[dict] = []
    episode = None
    if "kernel" in sections:
        from .kernel import kernel_rows

        for r in kernel_rows(repeats=repeats, quick=quick, verbose=False):
            rows.append({"section": "kernel", **r})
            if episode is None and r["name"].startswith("kernel: 1 episode"):
                episode = float(r["value"]) * 1e-3  # ms/episode -> s
    if "env" in sections:
        from .env import env_rows

        rows += [{"section": "env", **r} for r in env_rows(repeats=repeats)]
    if "optimizers" in sections:
        rows += [{"section": "optimizers", **r}
                 for r in optimizer_rows(episode, repeats=max(3, repeats // 2))]
    return rows


def add_parser(sub):
    p = sub.add_parser("bench", help="benchmarks, as ratios against same-run baselines")
    p.add_argument("--only", default=",".join(SECTIONS),
                   help=f"comma-separated sections out of {list(SECTIONS)}")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--quick", action="store_true", help="fewer/shorter baselines")
    p.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    sections = tuple(s.strip() for s in args.only.split(",") if s.strip())
    bad = [s for s in sections if s not in SECTIONS]
    if bad or args.repeats < 1:
        print(f"quadatt bench: error: sections must be among {list(SECTIONS)} and repeats >= 1, "
              f"got {args.only!r}, {args.repeats}", file=sys.stderr)
        return 2
    rows = run_bench(sections, repeats=args.repeats, quick=args.quick)
    print_rows(rows)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1, default=str)
    return 0
