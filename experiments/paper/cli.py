"""`quadatt paper`: rerun the paper's Cases 1-3, decide its claims, write DIR/REPORT.md.

Case 1 cells go through the leaderboard pipeline (``plan.make_cells`` -> ``engine.execute``
-> ``store.put_run``, one transaction per finished cell); Cases 2 and 3 are blocks of episodes
stored in the same SQLite file (:mod:`.cases`). A rerun skips what the store holds;
``--report-only`` rebuilds the report from it without simulating a run.
"""
from __future__ import annotations

import os
import sys
import time

PROG = "quadatt paper"


def add_parser(sub):
    from experiments.leaderboard.cli import add_executor_args

    p = sub.add_parser("paper", help="rerun Ding & Li (2020) Cases 1-3 and judge their claims")
    p.add_argument("--quick", action="store_true",
                   help="smoke test (2 runs, budget 60, 2 s Case 1, 3 seeds): not the paper's "
                        "settings")
    p.add_argument("--runs", type=int, help="Case 1 runs per optimizer (default 10; quick 2)")
    add_executor_args(p)
    p.add_argument("--store", default=None, help="SQLite store (default DIR/paper.db)")
    p.add_argument("--out", required=True, help="directory for REPORT.md, CSVs and figures")
    p.add_argument("--report-only", action="store_true", help="rebuild the report, run nothing")
    p.add_argument("--seed", type=int, default=0, help="Case 1 plan seed")
    p.set_defaults(func=run_paper_cli)
    return p


def _fail(msg) -> int:
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    return 2


def _eval_job(job):
    """One Case 2/3 block (worker side; returns, never writes)."""
    from . import cases as C

    case, setting, n, amps = job
    t0 = time.perf_counter()
    payload = C.run_case3(setting, n) if case == "case3" else C.run_case2(setting, n, amps)
    return job, payload, time.perf_counter() - t0


def eval_jobs(cfg, store) -> list:
    """The Case 2/3 blocks the store does not hold yet: (case, setting, n_seeds, amplitudes)."""
    from . import cases as C

    jobs = []
    for s in C.settings(cfg):
        if s.metric_only:
            continue
        for case, base, amps in (("case3", cfg.seeds3, None),
                                 ("case2", cfg.seeds2, cfg.amplitudes)):
            n = s.n_seeds(base)
            key, _ = C.eval_key(case, s, n, amps)
            if C.get_eval(store, key) is None:
                jobs.append((case, s, n, amps))
    return jobs


def run_evals(jobs, store, workers: int, out=None) -> None:
    out = sys.stdout if out is None else out  # resolved per call (pytest swaps stdout)
    from . import cases as C

    def put(job, payload, wall):
        case, s, n, amps = job
        key, spec = C.eval_key(case, s, n, amps)
        C.put_eval(store, key, case, s, spec, payload, wall)

    if workers <= 1 or len(jobs) < 2:
        for j in jobs:
            put(*_eval_job(j))
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from experiments.leaderboard.engine import single_thread

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                             initializer=single_thread) as pool:
        futs = [pool.submit(_eval_job, j) for j in jobs]
        for f in as_completed(futs):
            put(*f.result())


def ensure_refs(store, specs, cells_by, seed: int) -> dict:
    """Table 2 gains' cost per Case 1 variant: held-out bank and each run's training scenario
    (stored in the leaderboard's ``refs`` table, computed once)."""
    from experiments.leaderboard.report import heldout_hash
    from experiments.leaderboard.tasks import Objective, heldout_scenarios, train_scenarios

    out = {}
    for key, spec in specs.items():
        held = heldout_scenarios(spec, seed)
        runs = sorted({c.run for c in cells_by[key]})
        ref = {"heldout": None, "train": {}}
        for name, sc in [("paper", held)] + [(f"paper-train-{r}", train_scenarios(spec, seed, r))
                                            for r in runs]:
            hh = heldout_hash(sc)
            v = store.ref(spec.hash, hh, name)
            if v is None:
                obj = Objective(spec, sc)
                g = obj.paper_gains()
                v = float(obj(g[None])[0])
                store.put_ref(spec.hash, hh, name, [float(x) for x in g], v)
            if name == "paper":
                ref["heldout"] = v
            else:
                ref["train"][int(name.rsplit("-", 1)[1])] = v
        out[key] = ref
    return out


def run_paper(args, out=None) -> int:
    out = sys.stdout if out is None else out  # resolved per call (pytest swaps stdout)
    from experiments.leaderboard import engine
    from experiments.leaderboard.cli import cell_row, close_dask, connect_dask
    from experiments.leaderboard.plan import estimate_wall, pending
    from experiments.leaderboard.store import Store, StoreError, provenance

    from . import cases as C
    from . import report as R

    t_start = time.perf_counter()
    for k, v in (("--workers", args.workers), ("--dask-local", args.dask_local),
                 ("--runs", args.runs)):
        if v is not None and v < 1:
            return _fail(f"{k} must be an integer >= 1, got {v}")
    if args.seed < 0:
        return _fail(f"--seed must be an integer >= 0, got {args.seed}")
    workers = args.workers or (1 if args.quick else 2)  # quick: a pool's start-up (numba
    # compiling in every spawned worker) costs more than the quick plan itself
    try:
        cfg = C.get_config(args.quick, args.runs)
        os.makedirs(args.out, exist_ok=True)
        if not os.access(args.out, os.W_OK):
            raise OSError("not writable")
    except ValueError as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f"--out {args.out!r} cannot be written ({exc})")
    store_path = args.store or os.path.join(args.out, "paper.db")
    try:
        store = Store(store_path)
        C.ensure_table(store)
    except StoreError as exc:
        return _fail(str(exc))
    client = None
    try:
        cells_by = C.case1_cells(cfg, args.seed)
        specs = C.case1_specs(cfg)
        all_cells = [c for cs in cells_by.values() for c in cs]
        print(cfg.label, file=out)
        if not args.report_only:
            if args.dask or args.dask_local:
                try:
                    client = connect_dask(args.dask, args.dask_local)
                except ValueError as exc:
                    return _fail(str(exc))
            jobs = eval_jobs(cfg, store)
            print(f"Cases 2-3: {len(jobs)} blocks to simulate", file=out)
            run_evals(jobs, store, 1 if client is not None else workers, out)
            prov = provenance()
            todo = pending(all_cells, store.done_ids() | store.failed_ids())
            print(f"Case 1: {len(all_cells)} cells, {len(all_cells) - len(todo)} stored, "
                  f"{len(todo)} to run (estimated {estimate_wall(todo, workers) / 60:.1f} min "
                  f"on {workers} workers)", file=out)
            by_id = {c.id: c for c in todo}
            n = 0
            for res in engine.execute(todo, workers=workers, client=client):
                store.put_run(cell_row(by_id[res["cell_id"]], res, prov))
                n += 1
                print(f"  [{n}/{len(todo)}] {by_id[res['cell_id']].optimizer} run "
                      f"{by_id[res['cell_id']].run} {by_id[res['cell_id']].task.name}: "
                      f"{res['status']} ({res['wall_s']:.1f} s)", file=out, flush=True)
        refs = ensure_refs(store, specs, cells_by, args.seed)
        argv = ["quadatt paper"] + (["--quick"] if args.quick else []) + \
            ([f"--runs {args.runs}"] if args.runs else []) + \
            ([f"--store {args.store}"] if args.store else []) + [f"--out {args.out}"]
        files = R.write_report(store, cfg, cells_by, specs, refs, args.out, " ".join(argv),
                               provenance())
        print(f"report in {args.out}/ ({', '.join(files)}); {time.perf_counter() - t_start:.0f} s",
              file=out)
    finally:
        close_dask(client, bool(args.dask_local))
        store.close()
    return 0


def run_paper_cli(args) -> int:
    return run_paper(args)
