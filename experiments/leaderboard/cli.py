"""`quadatt leaderboard` and `quadatt evaluate-agent`: parse, call the library, print.

``leaderboard``: build the plan (:func:`.plan.build_plan`) -> open the store -> an executor
(:class:`.engine.Executor`) -> :func:`.pipeline.run` (or :func:`.pipeline.collect` with
``--report-only``) -> :meth:`.pipeline.Results.report` -> a summary line. ``evaluate-agent``:
:func:`.agents.evaluate_agent`. Every bad input is refused with exit code 2 before any cell runs.
"""
from __future__ import annotations

import argparse
import sys
import threading
import time

from experiments import cliargs as A

PROG = "quadatt leaderboard"


def add_parser(sub):
    from .agents import MODES
    from .plan import PLANS
    from .tasks import TASKS

    p = sub.add_parser("leaderboard", help="run (or resume) a leaderboard plan and report it")
    p.add_argument("--plan", default="default", choices=list(PLANS))
    p.add_argument("--tasks", action=A.Names, help="leaderboard tasks (space or comma separated)")
    p.add_argument("--optimizers", action=A.Names,
                   help="names from optimizers.available() (space or comma separated)")
    p.add_argument("--runs", type=A.positive_int, help="paired runs per (task, optimizer)")
    p.add_argument("--budget", type=A.positive_int, help="evaluations per run")
    A.add_executor_args(p, cell_timeout=True)
    p.add_argument("--store", default="leaderboard.db", help="SQLite store (created if missing)")
    p.add_argument("--out", default="leaderboard", type=A.writable_dir,
                   help="directory for CSVs, markdown, figures")
    p.add_argument("--report-only", action="store_true",
                   help="rebuild the report from the store (read only), run nothing")
    op = p.add_mutually_exclusive_group()
    op.add_argument("--check-store", action="store_true",
                    help="SQLite's integrity_check and the store's own checks (every done run "
                         "complete, every cell id matching its spec); exit 1 if anything is "
                         "wrong")
    op.add_argument("--merge", metavar="OTHER.db", type=A.existing_file,
                    help="copy the runs, references, policies and paper blocks of another "
                         "store into --store (one transaction); cells held by both with "
                         "other results are refused (exit 1)")
    op.add_argument("--backup", metavar="COPY.db",
                    help="write a consistent copy of --store (while a coordinator runs too)")
    p.add_argument("--dry-run", action="store_true",
                   help="print the plan, its estimate and its cells; run and write nothing")
    p.add_argument("--retry-failed", action="store_true", help="rerun cells stored as failed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--seed", type=A.nonnegative_int, default=0,
                   help="plan seed (scenarios, optimizer seeds)")
    p.add_argument("--export", nargs=2, metavar=("FORMAT", "DIR"),
                   help="also write the stored runs for other tools: 'ioh DIR' (IOHprofiler "
                        "format, read by IOHanalyzer)")
    p.set_defaults(func=run_leaderboard_cli)

    a = sub.add_parser("evaluate-agent", help="score an external policy on the held-out bank")
    a.add_argument("--agent", required=True, help="sb3:PPO|sb3:SAC|sb3:TD3|module:callable")
    a.add_argument("--load", type=A.existing_file,
                   help="an SB3 model .zip to load instead of training")
    a.add_argument("--save", help="write the trained SB3 model to this .zip")
    a.add_argument("--mode", default="gains", choices=MODES,
                   help="the env's action_mode (residual: a correction on the tuned base "
                        "gains, tested against them episode by episode)")
    a.add_argument("--timesteps", type=A.positive_int, default=20000, help="env steps of training")
    a.add_argument("--task", default="paper-step", choices=list(TASKS), help="a leaderboard task")
    a.add_argument("--plan", default="default", choices=list(PLANS),
                   help="plan whose task spec (horizon) is used")
    a.add_argument("--plan-seed", type=A.nonnegative_int, default=0,
                   help="the leaderboard's --seed")
    a.add_argument("--store", default="leaderboard.db", help="SQLite store")
    a.add_argument("--seed", type=A.nonnegative_int, default=0, help="the agent's seed")
    a.set_defaults(func=run_agent_cli)
    return p


# ------------------------------------------------------------------------------------------------
def run_leaderboard_cli(args, out=None) -> int:
    """Validate everything, run the pending cells (each stored as it ends), write the report."""
    out = sys.stdout if out is None else out  # resolved per call (pytest swaps stdout)
    from experiments.runtime.store import StoreError

    from .engine import import_modules
    from .plan import build_plan, check_args

    beat = _Heartbeat(lambda line: print(line, file=out, flush=True))
    say = beat.say

    if args.export and args.export[0] not in EXPORT_FORMATS:
        return A.fail(PROG, f"--export format {args.export[0]!r} is not known; allowed: "
                            f"{list(EXPORT_FORMATS)}")
    try:
        if args.export:
            A.writable_dir(args.export[1])
    except argparse.ArgumentTypeError as exc:
        return A.fail(PROG, f"--export {args.export[0]} DIR: {exc}")
    kernel = None
    try:
        if args.check_store or args.merge or args.backup:
            return _store_op(args, say)
        import_modules(args.preload)                 # plug-ins name optimizers of the plan
        if not args.report_only:
            check_args(args.plan, args.tasks, args.optimizers, args.runs, args.budget,
                       args.workers)
            say(f"{PROG}: plan {args.plan!r}: loading the kernel and the optimizers")
            kernel = _KernelLoad(say, beat).start()   # compiles beside the plan's set-up
        plan = build_plan(args.plan, tasks=args.tasks, optimizers=args.optimizers,
                          runs=args.runs, budget=args.budget, seed=args.seed,
                          workers=args.dask_local or args.workers or 2)
        if kernel is not None:
            kernel.wait()                            # before any worker starts
        beat.stage = "measuring the time model"
        if args.dry_run:
            return _dry_run(plan, say)
        res, files = _run(plan, args, say, beat)
    except (ValueError, StoreError) as exc:   # StoreError: also a full disk mid-run
        if kernel is not None:
            kernel.abandon()
        return A.fail(PROG, str(exc))
    finally:
        beat.stop()
    _summary(res, args.out, files, say)
    return 0


def _run(plan, args, say, beat):
    """Open (and, to run cells, claim) the store, run or collect, write the report."""
    from experiments.runtime.store import Store

    from .engine import Executor
    from .pipeline import collect, run

    store = Store(args.store, readonly=args.report_only)
    executor = bar = None
    try:
        if args.report_only:
            res = collect(plan, store)
        else:
            with store.claim(say):               # refused at once if another one writes
                kw = {"memory_mb": args.cell_memory, "preload": args.preload}
                executor = (Executor.dask(args.dask, args.dask_local, **kw)
                            if args.dask or args.dask_local else
                            Executor(args.workers or 2, **kw))
                _say_plan(plan, say)
                say(f"running on {executor.describe()}")
                beat.stage = "running the cells (--quiet: no progress bar)"   # quiet: no bar
                if not args.quiet:
                    beat.stop()                  # the bar's own ticker takes over
                bar = _Bar(quiet=args.quiet)
                res = run(plan, store, executor, progress=bar, retry_failed=args.retry_failed,
                          log=say, cell_timeout=args.cell_timeout)
        files = res.report(args.out)
        if args.export:
            _export(res, args.export, say)
        return res, files
    finally:
        if bar is not None:
            bar.close()
        if executor is not None:
            executor.close()
        store.close()


def _store_op(args, say) -> int:
    """--check-store, --backup COPY, --merge OTHER (exit 1: problems found, cells refused)."""
    import os

    from experiments.runtime.store import Store

    from .pipeline import check_store

    if args.check_store:
        problems, n = check_store(args.store)
        for p in problems:
            say(f"  {p}")
        say(f"store {args.store}: {n} runs, " + (f"{len(problems)} problem(s)" if problems
                                                 else "integrity ok, every run consistent"))
        return 1 if problems else 0
    if args.backup:
        with Store(args.store, readonly=True) as st:
            st.backup(args.backup)
        say(f"store {args.store} copied to {args.backup}")
        return 0
    if os.path.exists(args.store) and os.path.samefile(args.merge, args.store):
        raise ValueError(f"--merge {args.merge!r} is the --store itself")
    with Store(args.merge, readonly=True) as other, Store(args.store) as st, st.claim(say):
        got = st.merge_from(other)
    say(f"merged {args.merge} into {args.store}: {got['runs']} runs, {got['refs']} references, "
        f"{got['policies']} policies, {got['blocks']} paper blocks")
    for c in got["conflicts"]:
        say(f"  refused: {c}")
    if got["conflicts"]:
        say(f"{len(got['conflicts'])} conflicting entries were refused (kept as in "
            f"{args.store}): results should depend only on the cell, so look for a changed "
            f"dependency or a damaged store")
    return 1 if got["conflicts"] else 0


EXPORT_FORMATS = ("ioh",)


def _export(res, export, say) -> None:
    from .export import export_ioh

    fmt, out_dir = export
    done = export_ioh(res.rows, out_dir, res.policies)
    say(f"exported {done['runs']} runs and {done['policies']} policies in the {fmt} format to "
        f"{out_dir}/" + (f"; skipped {len(done['skipped'])}: " + "; ".join(done["skipped"])
                         if done["skipped"] else ""))


def _say_plan(plan, say) -> None:
    """The time model's lines (it is measured here, once per process), then the plan's."""
    plan.time_model(log=say)
    for line in plan.describe():
        say(line)


def _dry_run(plan, say) -> int:
    _say_plan(plan, say)
    say("cells per task x optimizer (estimated seconds of one run on one core):")
    for task, opt, n, s in plan.counts():
        say(f"  {task:20s} {opt:20s} {n:4d} cells  ~{s:.1f} s per run")
    say("dry run: nothing was run or written")
    return 0


def _summary(res, out_dir, files, say) -> None:
    say(f"{res.done} done, {res.failed} failed, {res.missing} missing of "
        f"{len(res.plan.cells)} cells; report in {out_dir}/ (leaderboard.md, runs.csv, "
        f"summary.csv, {len(files['figures'])} figures)")
    if res.estimate_s is not None:
        say(f"{res.ran} cells run in {res.wall_s / 60:.1f} min (estimated "
            f"{res.estimate_s / 60:.1f} min)")


class _Heartbeat:
    """``say`` that never leaves the user in silence: when nothing was said for
    :data:`EVERY_S`, a line says what is going on (``stage``: a text or a callable giving one)
    and for how long, until :meth:`stop`."""

    EVERY_S = 10.0

    def __init__(self, print_line):
        self.print_line, self.stage = print_line, "setting up the plan's optimizers"
        self.t0 = self.last = time.perf_counter()
        self.lock = threading.Lock()
        self.stopped = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def say(self, line) -> None:
        with self.lock:
            self.print_line(line)
            self.last = time.perf_counter()

    def _run(self) -> None:
        while not self.stopped.wait(0.5):
            now = time.perf_counter()
            if now - self.last >= self.EVERY_S:
                stage = self.stage() if callable(self.stage) else self.stage
                with self.lock:
                    if not self.stopped.is_set():
                        self.print_line(f"{PROG}: {now - self.t0:.0f} s: {stage}")
                    self.last = now

    def stop(self) -> None:
        self.stopped.set()


class _KernelLoad:
    """The kernel loaded (or, with no valid numba cache, compiled) before any worker starts,
    so that workers load it from the cache and never compile the same code.

    A compile runs on three processes: this one compiles :func:`kernel.advance_range` in a
    thread while :data:`kernel.COMPILE_HELPERS` compile its two big callees in helper
    processes (it loads them from the cache when it comes to them). The unit-cube map of
    ``optimizers.box`` is compiled here too (both signatures the workers call it with).
    Meanwhile the :class:`_Heartbeat` says how far it is; the compile's wall time is
    kept beside numba's cache files, so the next compile on this machine (a new version, a
    new numba) announces how long it takes."""

    RECORD = "quadatt-compile.json"

    def __init__(self, say, beat):
        self.say, self.beat, self.stage, self.helpers = say, beat, "inlining", []
        self.error = None
        self.done = threading.Event()

    def start(self) -> "_KernelLoad":
        from quad_att_env import kernel as K

        self.t0 = time.perf_counter()
        self.compiling = K.batch_path_cached() is not True
        if self.compiling:
            last = self._last()
            self.say("compiling the kernel: once per install (numba caches it for every later "
                     "run and worker); " + (f"about {last:.0f} s (the last compile here)"
                                            if last else "the first compile on this machine")
                     + f"; a line every {_Heartbeat.EVERY_S:.0f} s until it is done")
            import multiprocessing as mp

            ctx = mp.get_context("spawn")
            self.helpers = [ctx.Process(target=f, daemon=True) for f in K.COMPILE_HELPERS]
            for p in self.helpers:
                p.start()
            self.beat.stage = self._progress
        threading.Thread(target=self._compile, daemon=True).start()
        return self

    def _compile(self) -> None:
        from quad_att_env import kernel as K

        try:
            K.compile_batch_path(self._join_helpers if self.helpers else None)
            self.stage = "the unit-cube map"
            _compile_box()
        except BaseException as exc:  # re-raised by wait()
            self.error = exc
        finally:
            self.done.set()

    def _join_helpers(self) -> None:
        self.stage = "waiting for the helper processes"
        for p in self.helpers:
            p.join()
        self.stage = "typing and linking"

    def _progress(self) -> str:
        if self.done.is_set():
            return "setting up the plan's optimizers"
        left = sum(p.is_alive() for p in self.helpers)
        return (f"compiling the kernel ({self.stage}; {len(self.helpers) - left} of "
                f"{len(self.helpers)} helper processes done)")

    def wait(self) -> None:
        self.done.wait()
        if self.error is not None:
            raise self.error
        if self.compiling:
            wall = time.perf_counter() - self.t0
            self._record(wall)
            self.say(f"kernel compiled in {wall:.1f} s; later runs load it from the numba "
                     f"cache")

    def abandon(self) -> None:
        for p in self.helpers:
            if p.is_alive():
                p.terminate()

    def _path(self):
        import os

        from quad_att_env import kernel as K

        d = K.cache_dir()
        return None if d is None else os.path.join(d, self.RECORD)

    def _last(self) -> float | None:
        import json

        try:
            with open(self._path()) as fh:
                return float(json.load(fh)["seconds"])
        except (OSError, TypeError, ValueError, KeyError):
            return None

    def _record(self, seconds: float) -> None:
        import json

        from quad_att_env import __version__

        try:
            with open(self._path(), "w") as fh:
                json.dump({"seconds": round(seconds, 1), "version": __version__,
                           "helpers": len(self.helpers)}, fh)
        except (OSError, TypeError):
            pass  # no record: the next compile says it is the first


def _compile_box() -> None:
    """``optimizers.box``'s unit-cube map, for the writable and the read-only points the
    workers pass it (an optimizer's asked array may be read-only)."""
    import numpy as np

    from optimizers.box import units_to_values

    lo, hi, log = np.ones(2), np.full(2, 2.0), np.zeros(2, dtype=bool)
    u = np.full((1, 2), 0.5)
    units_to_values(u, lo, hi, log)
    u.setflags(write=False)
    units_to_values(u, lo, hi, log)


class _Bar:
    """The tqdm progress bar of a run (created at the first finished cell; until then a line
    every :data:`TICK_S`, and after it a redraw as often, so a run is never silent)."""

    TICK_S = 10.0

    def __init__(self, quiet: bool):
        self.quiet, self.bar = quiet, None
        self.done = self.failed = self.episodes = 0
        self.t0 = time.perf_counter()
        self.stop = threading.Event()
        if not quiet:
            threading.Thread(target=self._tick, daemon=True).start()

    def _tick(self) -> None:
        while not self.stop.wait(self.TICK_S):
            if self.bar is None:
                print(f"leaderboard: {time.perf_counter() - self.t0:.0f} s, waiting for the "
                      f"first cell to finish", file=sys.stderr, flush=True)
            else:
                self.bar.refresh()

    def __call__(self, n, total, cell, result) -> None:
        if self.quiet:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="cell", file=sys.stderr, desc="leaderboard")
        if result["status"] == "done":
            self.done += 1
            self.episodes += result["episodes_train"] + result["episodes_heldout"]
        else:
            self.failed += 1
        self.bar.update(1)
        self.bar.set_postfix(done=self.done, failed=self.failed, left=total - n,
                             eps_per_s=f"{self.episodes / (time.perf_counter() - self.t0):.0f}")

    def close(self) -> None:
        self.stop.set()
        if self.bar is not None:
            self.bar.close()


# ------------------------------------------------------------------------------------------------
def run_agent_cli(args) -> int:
    """Train (or load) an agent, score it on the held-out bank, store it in ``policies``."""
    from experiments.runtime.store import StoreError

    from .agents import evaluate_agent

    prog = "quadatt evaluate-agent"
    try:
        row = evaluate_agent(args.store, args.agent, task=args.task, mode=args.mode,
                             timesteps=args.timesteps, seed=args.seed, plan=args.plan,
                             plan_seed=args.plan_seed, load=args.load, save=args.save)
    except (ValueError, StoreError) as exc:
        return A.fail(prog, str(exc))
    if row.status != "done":
        print(f"{prog}: {args.agent} failed: {row.error}", file=sys.stderr)
        return 1
    print(f"{args.agent} ({args.mode}) on {row.task}: held-out cost "
          f"{row.heldout_cost:.6g} over {row.heldout_episodes} episodes (episode median "
          f"{row.heldout_median:.6g} [{row.heldout_q25:.6g}, {row.heldout_q75:.6g}], "
          f"lost control {row.lost_share:.0%}); trained {row.train_steps} env steps, "
          f"{row.train_episodes} episodes; stored in {args.store} (policy "
          f"{row.policy_id})")
    if args.mode == "residual":
        p = row.wilcoxon_p
        print(f"base gains on the same episodes: held-out cost {row.base_heldout_cost:.6g} "
              f"(episode median {row.base_heldout_median:.6g}, lost control "
              f"{row.base_lost_share:.0%}); paired Wilcoxon p = "
              + ("n/a (every episode ties)" if p is None else f"{p:.3g}")
              + f"; the policy wins {row.wins}/{row.heldout_episodes} episodes")
    return 0
