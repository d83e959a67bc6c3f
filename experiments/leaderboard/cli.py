"""`quadatt leaderboard` and `quadatt evaluate-agent`: the coordinator of the pipeline.

plan (cells) -> drop the cells the store holds -> engine (serial, pool or Dask; results come
back) -> store (one transaction per finished cell) -> report (CSV, markdown, figures, rebuilt
from the store). Every bad input is refused with exit code 2 before any cell runs.
"""
from __future__ import annotations

import os
import sys
import time

PROG = "quadatt leaderboard"


def add_parser(sub):
    from .plan import PLANS

    p = sub.add_parser("leaderboard", help="run (or resume) a leaderboard plan and report it")
    p.add_argument("--plan", default="default", help=f"one of {list(PLANS)}")
    p.add_argument("--tasks", nargs="+", help="leaderboard tasks (space or comma separated)")
    p.add_argument("--optimizers", nargs="+", help="names from optimizers.available()")
    p.add_argument("--runs", type=int, help="paired runs per (task, optimizer), >= 1")
    p.add_argument("--budget", type=int, help="evaluations per run, >= 1")
    add_executor_args(p)
    p.add_argument("--store", default="leaderboard.db", help="SQLite store (created if missing)")
    p.add_argument("--out", default="leaderboard", help="directory for CSVs, markdown, figures")
    p.add_argument("--report-only", action="store_true", help="rebuild the report, run nothing")
    p.add_argument("--retry-failed", action="store_true", help="rerun cells stored as failed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--seed", type=int, default=0, help="plan seed (scenarios, optimizer seeds)")
    p.set_defaults(func=run_leaderboard_cli)

    a = sub.add_parser("evaluate-agent", help="score an external policy on the held-out bank")
    a.add_argument("--agent", required=True, help="sb3:PPO|sb3:SAC|sb3:TD3|module:callable")
    a.add_argument("--load", help="an SB3 model .zip to load instead of training")
    a.add_argument("--save", help="write the trained SB3 model to this .zip")
    a.add_argument("--mode", default="gains", help="gains or torque (the env's action_mode)")
    a.add_argument("--timesteps", type=int, default=20000, help="env steps of training, >= 1")
    a.add_argument("--task", default="paper-step", help="a leaderboard task")
    a.add_argument("--plan", default="default", help="plan whose task spec (horizon) is used")
    a.add_argument("--plan-seed", type=int, default=0, help="the leaderboard's --seed")
    a.add_argument("--store", default="leaderboard.db", help="SQLite store")
    a.add_argument("--seed", type=int, default=0, help="the agent's seed")
    a.set_defaults(func=run_agent_cli)
    return p


def _split(values):
    if not values:
        return None
    return [v for item in values for v in item.split(",") if v]


def _fail(prog, msg) -> int:
    print(f"{prog}: error: {msg}", file=sys.stderr)
    return 2


def add_executor_args(p) -> None:
    """--workers | --dask | --dask-local, shared by the leaderboard and paper commands."""
    ex = p.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=int, default=None,
                    help="local processes (default 2; 1 = serial in this process)")
    ex.add_argument("--dask", metavar="ADDRESS", help="dask.distributed scheduler address")
    ex.add_argument("--dask-local", type=int, metavar="N", help="a local Dask cluster of N workers")


# ------------------------------------------------------------------------------------------------
def connect_dask(address=None, local=None, timeout: float = 3.0):
    """A dask.distributed Client (no cluster code of ours); ValueError if unreachable."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        what = f"--dask {address!r}" if address else f"--dask-local {local!r}"
        raise ValueError(f"{what} needs dask.distributed, which is not installed: pip install "
                         "'quad-att-env[dist]'") from None
    if local is not None:
        cluster = LocalCluster(n_workers=local, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        return Client(cluster)
    try:
        client = Client(address, timeout=f"{timeout}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ValueError(f"Dask scheduler {address!r} is unreachable within {timeout:g} s "
                         f"({type(exc).__name__}: {exc}); give a reachable "
                         f"tcp://host:port") from None
    try:
        check_cluster(client)
    except ValueError as exc:
        client.close()
        raise ValueError(f"Dask cluster {address!r}: {exc}") from None
    return client


def check_cluster(client) -> None:
    """The scheduler (which unpickles the task graph) and every worker must import this
    leaderboard and the same quad_att_env version; else ValueError."""
    import quad_att_env

    def probe():  # nested: cloudpickle ships it by value
        try:
            import experiments.leaderboard.engine  # noqa: F401
            import quad_att_env as q
            return q.__version__
        except Exception as exc:  # reported, not raised: the check names the failing node
            return f"error: {type(exc).__name__}: {exc}"

    try:
        seen = {"scheduler": client.run_on_scheduler(probe), **client.run(probe)}
    except Exception as exc:
        raise ValueError(f"cannot probe the cluster ({type(exc).__name__}: {exc})") from None
    bad = {k: v for k, v in seen.items() if v != quad_att_env.__version__}
    if bad:
        raise ValueError(f"nodes {bad} do not run quad_att_env {quad_att_env.__version__} with "
                         f"experiments.leaderboard importable; start the scheduler and workers "
                         f"from this checkout (or install it there)")


def cell_row(cell, result: dict, prov: dict) -> dict:
    """The store row of a finished cell: identity + provenance + result."""
    from .report import heldout_hash

    return {**prov, **result,
            "cell_id": cell.id, "task": cell.task.name, "task_hash": cell.task.hash,
            "task_spec": cell.task.to_json(), "optimizer": cell.optimizer,
            "params": cell.params, "run": cell.run, "budget": cell.budget,
            "plan_seed": cell.plan_seed, "optimizer_seed": cell.optimizer_seed,
            "train_seeds": list(cell.train.gusts),
            "train_inertia": None if cell.train.inertia is None
            else [list(v) for v in cell.train.inertia],
            "heldout_hash": heldout_hash(cell.heldout), "version": cell.version}


def ensure_refs(store, plan) -> dict:
    """The paper gains' held-out cost per task (computed once per bank, then read back)."""
    from .report import heldout_hash
    from .tasks import Objective

    refs = {}
    for spec in plan.tasks:
        held = plan.heldout(spec)
        hh = heldout_hash(held)
        v = store.ref(spec.hash, hh)
        if v is None:
            obj = Objective(spec, held)
            g = obj.paper_gains()
            v = float(obj(g[None])[0])
            store.put_ref(spec.hash, hh, "paper", [float(x) for x in g], v)
        refs[spec.name] = v
    return refs


def header(plan, prov: dict) -> list[str]:
    return plan.describe() + [
        f"quad-att-env {prov['version']}, git {prov['git_commit'] or 'n/a'}"
        + (" (dirty)" if prov["git_dirty"] else ""),
        f"numpy {prov['numpy']}, numba {prov['numba']}, scipy {prov['scipy']}, gymnasium "
        f"{prov['gymnasium']}, stable-baselines3 {prov['sb3']}, Python {prov['python']}, "
        f"{prov['platform']}",
        "held out: " + "; ".join(
            f"{s.name}: {s.heldout_gusts} gust seeds"
            + (f" x {s.heldout_inertia} inertia errors" if s.heldout_inertia else "")
            for s in plan.tasks),
        "robust: one Task.evaluate call per inertia variant and asked batch; other tasks: one "
        "call per asked batch",
    ]


def run_plan(args, out=None) -> int:
    """Validate everything, run the pending cells, store them, write the report."""
    out = sys.stdout if out is None else out  # resolved per call (pytest swaps stdout)
    from .plan import build_plan, pending
    from .report import write_report
    from .store import Store, StoreError, provenance

    workers = args.workers
    for k, v in (("--workers", workers), ("--dask-local", args.dask_local),
                 ("--runs", args.runs), ("--budget", args.budget)):
        if v is not None and v < 1:
            return _fail(PROG, f"{k} must be an integer >= 1, got {v}")
    workers = workers or 2
    try:
        plan = build_plan(args.plan, tasks=_split(args.tasks), optimizers=_split(args.optimizers),
                          runs=args.runs, budget=args.budget, seed=args.seed,
                          workers=args.dask_local or workers)
    except ValueError as exc:
        return _fail(PROG, str(exc))
    try:
        os.makedirs(args.out, exist_ok=True)
        if not os.access(args.out, os.W_OK):
            raise OSError("not writable")
    except OSError as exc:
        return _fail(PROG, f"--out {args.out!r} cannot be written ({exc})")
    try:
        store = Store(args.store)
    except StoreError as exc:
        return _fail(PROG, str(exc))
    client = None
    try:
        if not args.report_only and (args.dask or args.dask_local):
            try:
                client = connect_dask(args.dask, args.dask_local)
            except ValueError as exc:
                return _fail(PROG, str(exc))
        prov = provenance()
        for line in plan.describe():
            print(line, file=out)
        refs = ensure_refs(store, plan)
        if not args.report_only:
            skip = store.done_ids() | (set() if args.retry_failed else store.failed_ids())
            todo = pending(plan.cells, skip)
            print(f"{len(plan.cells) - len(todo)} cells already stored, {len(todo)} to run",
                  file=out)
            _execute(todo, store, prov, workers, client, quiet=args.quiet)
        rows = store.runs({c.id for c in plan.cells})
        stored = sorted({(r["version"], r["git_commit"] or "n/a", "dirty" if r["git_dirty"]
                          else "clean") for r in rows})
        lines = header(plan, prov) + [
            "runs recorded with: " + ("; ".join(" ".join(x) for x in stored) or "none")]
        res = write_report(rows, refs, args.out, lines, _policies(store, plan),
                           {s.name: plan.seed for s in plan.tasks})
        n_done = sum(r["status"] == "done" for r in rows)
        n_failed = sum(r["status"] == "failed" for r in rows)
        print(f"{n_done} done, {n_failed} failed, {len(plan.cells) - n_done - n_failed} missing "
              f"of {len(plan.cells)} cells; report in {args.out}/ (leaderboard.md, runs.csv, "
              f"summary.csv, {len(res['figures'])} figures)", file=out)
    finally:
        close_dask(client, bool(args.dask_local))
        store.close()
    return 0


def close_dask(client, local: bool) -> None:
    """Close a client from :func:`connect_dask` (and the LocalCluster it started)."""
    if client is None:
        return
    cluster = client.cluster if local else None
    client.close()
    if cluster is not None:
        cluster.close()


def _policies(store, plan):
    hashes = {s.hash for s in plan.tasks}
    return [p for p in store.policies() if p["task_hash"] in hashes]


def _execute(todo, store, prov, workers, client, quiet) -> None:
    from tqdm import tqdm

    from . import engine

    by_id = {c.id: c for c in todo}
    bar = tqdm(total=len(todo), unit="cell", file=sys.stderr, disable=quiet or not todo,
               desc="leaderboard")
    done = failed = episodes = 0
    t0 = time.perf_counter()
    try:
        for res in engine.execute(todo, workers=workers, client=client):
            store.put_run(cell_row(by_id[res["cell_id"]], res, prov))
            if res["status"] == "done":
                done += 1
                episodes += res["episodes_train"] + res["episodes_heldout"]
            else:
                failed += 1
            bar.update(1)
            bar.set_postfix(done=done, failed=failed, left=len(todo) - done - failed,
                            eps_per_s=f"{episodes / (time.perf_counter() - t0):.0f}")
    finally:
        bar.close()


def run_leaderboard_cli(args) -> int:
    return run_plan(args)


# ------------------------------------------------------------------------------------------------
def run_agent_cli(args) -> int:
    """Train (or load) an agent, score it on the held-out bank, store it in ``policies``."""
    from datetime import datetime, timezone

    from . import agents
    from .plan import PLANS
    from .report import heldout_hash
    from .store import Store, StoreError, provenance
    from .tasks import digest, get_spec, heldout_scenarios

    prog = "quadatt evaluate-agent"
    try:
        spec = get_spec(args.task)
        if args.plan not in PLANS:
            raise ValueError(f"unknown plan {args.plan!r}; allowed: {list(PLANS)}")
        if args.mode not in ("gains", "torque"):
            raise ValueError(f"--mode must be 'gains' or 'torque', got {args.mode!r}")
        if args.timesteps < 1:
            raise ValueError(f"--timesteps must be an integer >= 1, got {args.timesteps}")
        if args.load and not os.path.isfile(args.load):
            raise ValueError(f"--load {args.load!r} is not a file")
        kind, obj = agents.resolve_agent(args.agent)
        if (args.load or args.save) and kind != "sb3":
            raise ValueError(f"--load/--save need an sb3:ALGO agent, got {args.agent!r}")
        store = Store(args.store)
    except (ValueError, StoreError) as exc:
        return _fail(prog, str(exc))
    try:
        if PLANS[args.plan].horizon is not None:
            spec = spec.with_horizon(PLANS[args.plan].horizon)
        held = heldout_scenarios(spec, args.plan_seed)
        prov = provenance()
        started = datetime.now(timezone.utc).isoformat(timespec="milliseconds")
        t0 = time.perf_counter()
        row = {"agent": args.agent, "mode": args.mode, "task": spec.name, "task_hash": spec.hash,
               "heldout_hash": heldout_hash(held), "plan_seed": args.plan_seed,
               "seed": args.seed, "loaded_from": args.load,
               "timesteps": 0 if (args.load or kind != "sb3") else args.timesteps,
               "version": prov["version"], "git_commit": prov["git_commit"],
               "git_dirty": prov["git_dirty"], "sb3": prov["sb3"], "started": started}
        row["policy_id"] = digest({k: row[k] for k in ("agent", "mode", "task_hash",
                                                      "heldout_hash", "seed", "loaded_from",
                                                      "timesteps", "version")})
        try:
            agent, n_ep, n_steps = agents.train_or_load(kind, obj, spec, args.mode,
                                                        args.timesteps, args.seed,
                                                        args.plan_seed, args.load)
            if args.save:
                agent.save(args.save)
            cost, n_held = agents.heldout_cost(agent, spec, args.plan_seed, args.mode)
            row.update(train_episodes=n_ep, train_steps=n_steps, heldout_cost=cost,
                       heldout_episodes=n_held, status="done", error=None)
        except Exception as exc:  # stored as failed, like a leaderboard run
            row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
        row["ended"] = datetime.now(timezone.utc).isoformat(timespec="milliseconds")
        row["wall_s"] = time.perf_counter() - t0
        store.put_policy(row)
    finally:
        store.close()
    if row["status"] != "done":
        print(f"{prog}: {args.agent} failed: {row['error']}", file=sys.stderr)
        return 1
    print(f"{args.agent} ({args.mode}) on {spec.name}: held-out cost {row['heldout_cost']:.6g} "
          f"over {row['heldout_episodes']} episodes; trained {row['train_steps']} env steps, "
          f"{row['train_episodes']} episodes; stored in {args.store} (policy {row['policy_id']})")
    return 0
