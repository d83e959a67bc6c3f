"""`quadatt bench`: every speed figure of the project, as ratios against baselines measured in
the same command (machines here are shared and noisy: medians and ratios, never one time).

Sections (:data:`SECTIONS`, each a function ``(quick) -> list of cases``): ``kernel`` (single
episode, batches, lanes against one at a time and against the scalar C loop, the plain-Python
reference, scipy's solve_ivp, the C -O3 loop), ``env`` (single env vs CartPole-v1, vector env
vs the batch kernel, vector env memory and make time), ``optimizers`` (ask + tell overhead per
evaluation vs one simulated episode), ``rl`` (SB3 PPO rollout collection through the native
vector env adapter vs ``DummyVecEnv``, :mod:`.sb3`), ``plan`` (``quadatt leaderboard --plan
quick`` in fresh processes, cold on an empty numba cache and warm: wall time, first output,
longest silence, :mod:`.plan`). All timed cases of one command run in one interleaved timer
(:func:`experiments.bench.timer.measure`).

Adding a row is adding a :class:`~experiments.bench.timer.Case` to a section's list; adding a
section is one entry in :data:`SECTIONS`.
"""
from __future__ import annotations

import json
import sys

from .table import print_rows


def _kernel(quick: bool) -> list:
    from .kernel import kernel_cases

    return kernel_cases(quick)


def _env(quick: bool) -> list:
    from .env import env_cases

    return env_cases()


def _optimizers(quick: bool) -> list:
    from .kernel import KernelBench
    from .overhead import optimizer_cases

    return optimizer_cases(KernelBench(quick).episode())


def _rl(quick: bool) -> list:
    from .sb3 import sb3_cases

    return sb3_cases(quick)


def _plan(quick: bool) -> list:
    from .plan import plan_cases

    return plan_cases(quick)


SECTIONS = {"kernel": _kernel, "env": _env, "optimizers": _optimizers, "rl": _rl,
            "plan": _plan}


def run_bench(sections=tuple(SECTIONS), repeats: int = 5, quick: bool = False,
              say=print) -> list[dict]:
    """The rows of ``sections`` (``quick``: at most 3 repetitions, fewer, shorter cases)."""
    from .timer import measure

    cases, owner = [], []
    for s in sections:
        got = SECTIONS[s](quick)
        cases += got
        owner += [s] * len(got)
    section = {c.key: s for c, s in zip(cases, owner)}
    rows = measure(cases, repeats=min(repeats, 3) if quick else repeats, quick=quick, say=say)
    keys = [c.key for c in cases if c.quick or not quick]
    return [{"section": section[k], **r} for k, r in zip(keys, rows)]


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
    rows = run_bench(sections, repeats=args.repeats, quick=args.quick,
                     say=lambda m: print(m, file=sys.stderr))  # progress; the table on stdout
    print_rows(rows)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1, default=str)
    return 0
