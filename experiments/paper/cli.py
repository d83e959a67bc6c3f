"""`quadatt paper`: rerun the paper's Cases 1-3, decide its claims, write DIR/REPORT.md.

Parse -> the config (:func:`.cases.get_config`) -> open the store -> an executor ->
:func:`.run.run_paper` (or :func:`.run.collect_paper` with ``--report-only``) ->
:meth:`.run.PaperRun.report` -> print. Every bad input is refused with exit code 2 first.
"""
from __future__ import annotations

import os
import sys
import time

from experiments import cliargs as A

PROG = "quadatt paper"


def add_parser(sub):
    p = sub.add_parser("paper", help="rerun Ding & Li (2020) Cases 1-3 and judge their claims")
    p.add_argument("--quick", action="store_true",
                   help="smoke test (2 runs, budget 60, 2 s Case 1, 3 seeds): not the paper's "
                        "settings")
    p.add_argument("--runs", type=A.positive_int,
                   help="Case 1 runs per optimizer (default 10; quick 2)")
    A.add_executor_args(p)
    p.add_argument("--store", default=None, help="SQLite store (default DIR/paper.db)")
    p.add_argument("--out", required=True, type=A.writable_dir,
                   help="directory for REPORT.md, CSVs and figures")
    p.add_argument("--report-only", action="store_true", help="rebuild the report, run nothing")
    p.add_argument("--seed", type=A.nonnegative_int, default=0, help="Case 1 plan seed")
    p.set_defaults(func=run_paper_cli)
    return p


def _executor(args):
    from experiments.leaderboard.engine import Executor

    kw = {"memory_mb": args.cell_memory, "preload": args.preload}
    if args.dask or args.dask_local:
        return Executor.dask(args.dask, args.dask_local, **kw)
    # quick: a pool's start-up (numba loading in every spawned worker) costs more than the
    # quick plan itself
    return Executor(args.workers or (1 if args.quick and not args.cell_memory else 2), **kw)


def _command(args) -> str:
    return " ".join(["quadatt paper"] + (["--quick"] if args.quick else [])
                    + ([f"--runs {args.runs}"] if args.runs else [])
                    + ([f"--store {args.store}"] if args.store else []) + [f"--out {args.out}"])


def run_paper_cli(args, out=None) -> int:
    out = sys.stdout if out is None else out  # resolved per call (pytest swaps stdout)
    from experiments.runtime.store import Store, StoreError

    from . import cases as C
    from .run import collect_paper, run_paper

    t_start = time.perf_counter()
    cfg = C.get_config(args.quick, args.runs)

    def say(line):
        print(line, file=out, flush=True)

    from experiments.leaderboard.engine import JobFailed

    executor = None
    try:
        store = Store(args.store or os.path.join(args.out, "paper.db"),
                      readonly=args.report_only)
    except StoreError as exc:
        return A.fail(PROG, str(exc))
    try:
        say(cfg.label)
        if args.report_only:
            res = collect_paper(cfg, store, args.seed)
        else:
            with store.claim(say):        # one coordinator per store
                executor = _executor(args)
                say(f"running on {executor.describe()}")
                res = run_paper(cfg, store, executor, args.seed, log=say)
        files = res.report(store, args.out, _command(args))
    except (ValueError, StoreError) as exc:
        return A.fail(PROG, str(exc))
    except JobFailed as exc:              # a Case 2/3 block whose workers kept dying
        print(f"{PROG}: {exc}; the blocks and cells stored so far are kept", file=sys.stderr)
        return 1
    finally:
        if executor is not None:
            executor.close()
        store.close()
    took = time.perf_counter() - t_start
    if res.estimate_s is not None:
        say(f"Case 1: {res.cells_run} cells run, estimated {res.estimate_s / 60:.1f} min; "
            f"measured {res.wall_s / 60:.1f} min for Cases 2-3 ({res.blocks_run} blocks) and "
            f"Case 1 together")
    say(f"report in {args.out}/ ({', '.join(files)}); {took:.0f} s")
    return 0
