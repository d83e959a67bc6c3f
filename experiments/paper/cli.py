"""`quadatt paper`: rerun the paper's Cases 1-3, decide its claims, write DIR/REPORT.md.

Parse -> the config (:func:`.cases.get_config`) -> open and claim the store -> the kernel
warmed up (:mod:`experiments.runtime.warmup`) -> an executor -> :func:`.run.run_paper` (the
runtime's coordinator; or :func:`.run.collect_paper` with ``--report-only``) ->
:meth:`.run.PaperRun.report` -> print. Every bad input is refused with exit code 2 first.
"""
from __future__ import annotations

import os
import sys
import time

from experiments import cliargs

PROG = "quadatt paper"


def add_parser(sub):
    p = sub.add_parser("paper", help="rerun Ding & Li (2020) Cases 1-3 and judge their claims")
    p.add_argument("--quick", action="store_true",
                   help="smoke test (2 runs, budget 60, 2 s Case 1, 3 seeds): not the paper's "
                        "settings")
    p.add_argument("--runs", type=cliargs.positive_int,
                   help="Case 1 runs per optimizer (default 10; quick 2)")
    cliargs.add_executor_args(p, cell_timeout=True)
    p.add_argument("--store", default=None, help="SQLite store (default DIR/paper.db)")
    p.add_argument("--out", required=True, type=cliargs.writable_dir,
                   help="directory for REPORT.md, CSVs and figures")
    p.add_argument("--report-only", action="store_true", help="rebuild the report, run nothing")
    p.add_argument("--seed", type=cliargs.nonnegative_int, default=0, help="Case 1 plan seed")
    p.set_defaults(func=run_paper_cli)
    return p


def _executor(args):
    from experiments.runtime.executor import Executor

    from .run import JOB_MODULES

    kw = {"memory_mb": args.cell_memory, "preload": args.preload}
    if args.dask or args.dask_local:
        return Executor.dask(args.dask, args.dask_local, modules=JOB_MODULES,
                             security=args.dask_security, insecure=args.dask_insecure, **kw)
    # quick: a pool's start-up (numba loading in every spawned worker) costs more than the
    # quick plan itself
    return Executor(args.workers or (1 if args.quick and not args.cell_memory else 2), **kw)


def _command(args) -> str:
    return " ".join(["quadatt paper"] + (["--quick"] if args.quick else [])
                    + ([f"--runs {args.runs}"] if args.runs else [])
                    + ([f"--store {args.store}"] if args.store else []) + [f"--out {args.out}"])


def run_paper_cli(args, out=None) -> int:
    out = sys.stdout if out is None else out  # resolved per call (pytest swaps stdout)
    from experiments.runtime.executor import JobFailed, import_modules
    from experiments.runtime.progress import Progress
    from experiments.runtime.store import Store, StoreError

    from . import cases
    from .run import collect_paper

    t_start = time.perf_counter()
    cfg = cases.get_config(args.quick, args.runs)
    voice = Progress(lambda line: print(line, file=out, flush=True), PROG, bar=False)
    try:
        if not args.report_only:
            cliargs.check_dask(args)             # before anything loads or is contacted
        import_modules(args.preload)
        store = Store(args.store or os.path.join(args.out, "paper.db"),
                      readonly=args.report_only)
    except (ValueError, StoreError) as exc:
        voice.close()
        return cliargs.fail(PROG, str(exc))
    try:
        voice.say(cfg.label)
        if args.report_only:
            res = collect_paper(cfg, store, args.seed)
        else:
            res = _run(cfg, store, args, voice)
        files = res.report(store, args.out, _command(args))
    except (ValueError, StoreError) as exc:
        return cliargs.fail(PROG, str(exc))
    except JobFailed as exc:              # a Case 2/3 block whose workers kept dying
        print(f"{PROG}: {exc}; the blocks and cells stored so far are kept", file=sys.stderr)
        return 1
    finally:
        voice.close()
        store.close()
    took = time.perf_counter() - t_start
    if res.estimate_s is not None:
        voice.say(f"Case 1: {res.cells_run} cells run, estimated {res.estimate_s / 60:.1f} "
                  f"min; measured {res.wall_s / 60:.1f} min for Cases 2-3 ({res.blocks_run} "
                  f"blocks) and Case 1 together")
    voice.say(f"report in {args.out}/ ({', '.join(files)}); {took:.0f} s")
    return 0


def _run(cfg, store, args, voice):
    """Claim the store, warm the kernel up, run the pending work on an executor."""
    from experiments.runtime.warmup import KernelLoad

    from .run import run_paper

    say = voice.say
    executor = None
    with store.claim(say):        # one coordinator per store: refused at once
        try:
            KernelLoad(voice).start().wait()      # before any worker starts
            executor = _executor(args)
            say(f"running on {executor.describe()}")
            voice.running("running the paper's cases")
            return run_paper(cfg, store, executor, args.seed, log=say,
                             progress=_cell_lines(say), cell_timeout=args.cell_timeout)
        finally:
            if executor is not None:
                executor.close()


def _cell_lines(say):
    """A line per stored Case 1 cell (the blocks and references are counted by stage)."""
    def progress(n, total, item, result):
        if isinstance(result, dict) and "cell_id" in result:
            say(f"  [{n}/{total}] {item.optimizer} run {item.run} {item.task.name}: "
                f"{result['status']} ({result['wall_s']:.1f} s)")
    return progress
