"""`quadatt tune`: tune a controller's gains on a task with one optimizer.

The optimizer searches the unit cube; the task's :class:`~quad_att_env.space.Space`
(``task.space``) maps it onto the documented gain bounds (log-scaled where they span two
decades or more). Each asked batch is scored in one call of the compiled batch kernel
(``Task.evaluate``).
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np

from . import cliargs

PROG = "quadatt tune"


def tune(task_name: str = "paper-step", optimizer: str = "cmaes", budget: int = 500,
         seed: int = 0, controller: str = "nftsmc-leso", gust_seeds=(0,), progress=True,
         **task_overrides) -> dict:
    """Run one tuning; returns best gains, best cost, the paper gains' cost and the history."""
    import optimizers
    import quad_att_env

    task = quad_att_env.make_task(task_name, controller=controller, seeds=tuple(gust_seeds),
                                  **task_overrides)
    opt = optimizers.make(optimizer, dim=task.space.dim, budget=budget, seed=seed)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=budget, desc=f"{optimizer} on {task_name}", unit="eval", leave=False,
                   file=sys.stderr)
    state = {"n": 0}

    def objective(U):
        return task.evaluate(task.space.from_unit(U))

    def callback(info):
        if bar is not None:
            bar.update(info.n_evals - state["n"])
            state["n"] = info.n_evals
            bar.set_postfix(best=f"{info.best_cost:.4g}")

    t0 = time.perf_counter()
    try:
        res = optimizers.minimize(objective, opt, callback=callback)  # closes the optimizer
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    c_best = res.cost
    gains = task.space.from_unit(np.asarray(res.u))
    paper = float(task.evaluate(task.paper_gains())[0])
    return {
        "task": task_name, "controller": controller, "optimizer": optimizer, "budget": budget,
        "seed": seed, "gust_seeds": list(task.seeds), "best_cost": float(c_best),
        "best_gains": dict(zip(task.space.names, map(float, gains), strict=True)),
        "paper_gains_cost": paper, "evaluations": int(res.n_evals), "wall_s": wall,
        "history": [float(v) for v in res.history],
    }


def add_parser(sub):
    import optimizers
    from quad_att_env import CONTROLLERS, available_tasks

    p = sub.add_parser("tune", help="tune a controller's gains with one optimizer")
    p.add_argument("--task", default="paper-step", choices=available_tasks())
    p.add_argument("--controller", default="nftsmc-leso", choices=CONTROLLERS)
    p.add_argument("--optimizer", default="cmaes", type=cliargs.name_in(optimizers.available,
                                                                   "optimizer"),
                   help="a name from `optimizers.available()`")
    p.add_argument("--budget", type=cliargs.positive_int, default=500, help="evaluations")
    p.add_argument("--seed", type=cliargs.nonnegative_int, default=0, help="optimizer seed")
    p.add_argument("--gust-seeds", type=cliargs.seed_list, default="0",
                   help="comma-separated gust seeds to average over")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    try:
        out = tune(args.task, args.optimizer, args.budget, args.seed, args.controller,
                   args.gust_seeds, progress=not args.quiet)
    except ValueError as exc:
        return cliargs.fail(PROG, str(exc))
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{out['optimizer']} on {out['task']} ({out['controller']}), budget {out['budget']}, "
          f"seed {out['seed']}: best cost {out['best_cost']:.6g} "
          f"(paper gains: {out['paper_gains_cost']:.6g}; ratio "
          f"{out['best_cost'] / out['paper_gains_cost']:.3g}) in {out['wall_s']:.1f} s")
    for name, v in out["best_gains"].items():
        print(f"  {name:12s} {v:12.5g}")
    return 0
