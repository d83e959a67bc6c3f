"""`quadatt headroom`: what knowing the scenario is worth to the law, per task, and where the
tuned gains sit in the box.

For each task of :data:`TASKS`:

1. **one tuned set**: CMA-ES (``optimizers.make("cmaes", dim=12, budget=TUNE_BUDGET,
   seed=0)``) on the training bank :data:`TRAIN` (gust seeds 0..15: the mean cost over them, as
   ``quadatt tune``);
2. **the non-causal oracle**, on every held-out seed of :data:`HELD_OUT` (1000..1019, never in
   any training bank): CMA-ES on that one seed alone, :data:`ORACLE_RESTARTS` runs of
   :data:`ORACLE_BUDGET` evaluations, the first started at the tuned set, the others at a
   uniform start from their own seed; the oracle's cost on the seed is the best of what they
   evaluated (so never above the tuned set's). It knows the whole gust, noise and plant of the
   episode in advance: no causal controller can have it. The seeds' optimizers run in lockstep,
   each asked batch of every seed in one call of the batch kernel;
3. **the gains at the bounds**: how many of the tuned set's 12 gains lie within 1 % of a bound
   of the box (in the optimizer's coordinates: 1 % of a gain's range, of its log-range where
   the box is log-scaled, docs/model.md #24).

Costs are the task's (ITSE summed over the three channels, docs/model.md #23, under the bounded
failure rule #26); "lost" counts the held-out episodes of a gain set that lost control.
Relative improvements are per seed, (tuned - oracle) / tuned, and the table gives their median
and range. The run writes ``headroom.csv`` (one row per task and held-out seed),
``tuned.json`` (each tuned set, its bounds and its training cost) and ``README.md`` (the
tables and the command) into ``--out``.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import cliargs

PROG = "quadatt headroom"
TRAIN = tuple(range(16))
HELD_OUT = tuple(range(1000, 1020))
TUNE_BUDGET = 2000
ORACLE_BUDGET = 800
ORACLE_RESTARTS = 2
BOUND_TOL = 0.01  # a gain within 1 % of its range of a bound is "at the bound"


@dataclass(frozen=True)
class HeadroomTask:
    """A task of the headroom table: ``make_task(base, **overrides)``."""

    name: str
    base: str
    overrides: dict
    about: str
    headroom: bool = True  # False: only the bounds question is asked of it


TASKS = (
    HeadroomTask("paper-step-limited", "paper-step", {"torque_limit": "paper"},
                 "Case 1 with the assumed torque limits (docs/model.md #7)"),
    HeadroomTask("robust", "paper-step", {"torque_limit": "paper", "randomize": (0.2, 0.0)},
                 "paper-step-limited on a plant drawn per episode, +-20 % inertia per axis "
                 "(docs/model.md #32; the leaderboard's `robust` draws its inertia errors from "
                 "a stream of its own)"),
    HeadroomTask("realistic", "realistic", {},
                 "every option at once (docs/model.md #33)"),
    HeadroomTask("paper-step", "paper-step", {}, "Case 1 as printed", headroom=False),
    HeadroomTask("paper-step-noisy", "paper-step", {"sensor_noise": 0.0087},
                 "Case 1 with 0.5 deg of angle noise alone (docs/model.md #30)",
                 headroom=False),
)


def spec_of(name: str) -> HeadroomTask:
    """The task of :data:`TASKS` named ``name``."""
    return {t.name: t for t in TASKS}[name]


def task_of(spec: HeadroomTask, seeds):
    import quad_att_env

    return quad_att_env.make_task(spec.base, seeds=tuple(seeds), **spec.overrides)


def tune_set(spec: HeadroomTask, budget: int = TUNE_BUDGET, seed: int = 0) -> dict:
    """The one tuned set of ``spec`` on :data:`TRAIN`: its gains, unit point and cost."""
    import optimizers

    task = task_of(spec, TRAIN)
    opt = optimizers.make("cmaes", dim=task.space.dim, budget=budget, seed=seed)
    res = optimizers.minimize(lambda U: task.evaluate(task.space.from_unit(U)), opt)
    u = np.asarray(res.u, dtype=float)
    return {"task": spec.name, "unit": u.tolist(),
            "gains": dict(zip(task.space.names, map(float, task.space.from_unit(u)),
                              strict=True)),
            "train_cost": float(res.cost), "evaluations": int(res.n_evals),
            "at_bounds": bounds_report(u, task.space.names)}


def bounds_report(u: np.ndarray, names) -> dict:
    """The gains of unit point ``u`` within :data:`BOUND_TOL` of the box's lower or upper
    bound."""
    u = np.asarray(u, dtype=float)
    low = [n for n, x in zip(names, u, strict=True) if x <= BOUND_TOL]
    high = [n for n, x in zip(names, u, strict=True) if x >= 1.0 - BOUND_TOL]
    return {"n": len(low) + len(high), "lower": low, "upper": high}


def episode_costs(task, U: np.ndarray, seeds) -> tuple[np.ndarray, np.ndarray]:
    """Costs and lost flags of unit points ``U`` (B, d), each on its own gust seed (B,): one
    batch-kernel call."""
    from quad_att_env import kernel

    gains = task.simulator.layout.validate(task.space.from_unit(U))
    st = task.simulator.run_batch(gains, [int(s) for s in seeds])
    lost = np.isin(st.status, (kernel.LOST, kernel.DIVERGED))
    return task.costs(st.acc, st.status, 1), lost  # each a bank of one seed


def oracle(spec: HeadroomTask, tuned_unit, seeds=HELD_OUT, budget: int = ORACLE_BUDGET,
           restarts: int = ORACLE_RESTARTS) -> dict:
    """Per held-out seed: the tuned set's cost and lost flag, and the oracle's (module doc)."""
    import optimizers

    task = task_of(spec, seeds[:1])
    u0 = np.asarray(tuned_unit, dtype=float)
    c0, l0 = episode_costs(task, np.tile(u0, (len(seeds), 1)), seeds)
    runs = [(i, optimizers.make("cmaes", dim=u0.size, budget=budget, seed=1000 * r + i,
                                **({"x0": tuple(u0)} if r == 0 else {})))
            for r in range(restarts) for i in range(len(seeds))]
    best_c, best_u, best_l = c0.copy(), np.tile(u0, (len(seeds), 1)), l0.copy()
    while runs:
        asked = [(i, opt, opt.ask()) for i, opt in runs]
        U = np.concatenate([a for _, _, a in asked])
        who = np.concatenate([np.full(len(a), i) for i, _, a in asked])
        cost, lost = episode_costs(task, U, np.asarray(seeds)[who])
        k = 0
        for i, opt, a in asked:
            c = cost[k: k + len(a)]
            opt.tell(a, c)
            j = int(np.argmin(c))
            if c[j] < best_c[i]:
                best_c[i], best_u[i], best_l[i] = c[j], a[j], lost[k + j]
            k += len(a)
        going = []
        for i, opt in runs:
            if opt.stop():
                opt.close()
            else:
                going.append((i, opt))
        runs = going
    return {"seed": list(seeds), "tuned_cost": c0.tolist(), "tuned_lost": l0.tolist(),
            "oracle_cost": best_c.tolist(), "oracle_lost": best_l.tolist(),
            "oracle_unit": best_u.tolist(),
            "oracle_at_bounds": [bounds_report(u, task.space.names)["n"] for u in best_u]}


def run_headroom(tasks=TASKS, *, tune_budget=TUNE_BUDGET, oracle_budget=ORACLE_BUDGET,
                 restarts=ORACLE_RESTARTS, seeds=HELD_OUT, say=print) -> dict:
    """Every task's tuned set and, for the headroom tasks, the oracle per held-out seed."""
    out = {"tuned": {}, "oracle": {}, "wall_s": {}, "seeds": list(seeds),
           "tune_budget": tune_budget, "oracle_budget": oracle_budget, "restarts": restarts}
    for spec in tasks:
        t0 = time.perf_counter()
        out["tuned"][spec.name] = tuned = tune_set(spec, tune_budget)
        if spec.headroom:
            out["oracle"][spec.name] = oracle(spec, tuned["unit"], seeds, oracle_budget,
                                              restarts)
        out["wall_s"][spec.name] = time.perf_counter() - t0
        say(f"{spec.name}: tuned {tuned['train_cost']:.5g} on the training bank, "
            f"{tuned['at_bounds']['n']} gains at a bound ({out['wall_s'][spec.name]:.0f} s)")
    return out


# --- formatting (from the result dict only) -----------------------------------------------------
def headroom_rows(out: dict) -> list[dict]:
    rows = []
    for name, o in out["oracle"].items():
        c0, c1 = np.asarray(o["tuned_cost"]), np.asarray(o["oracle_cost"])
        rel = (c0 - c1) / c0
        rows.append({"task": name, "tuned_median": float(np.median(c0)),
                     "oracle_median": float(np.median(c1)),
                     "gain_median": float(np.median(rel)), "gain_min": float(rel.min()),
                     "gain_max": float(rel.max()), "tuned_lost": int(np.sum(o["tuned_lost"])),
                     "oracle_lost": int(np.sum(o["oracle_lost"])), "n": int(c0.size)})
    return rows


def format_readme(out: dict, command: str) -> str:
    seeds = out["seeds"]
    lines = ["# Headroom: what knowing the scenario is worth to the law", "",
             f"Rebuilt by `{command}`. "
             f"Held-out gust seeds {seeds[0]}..{seeds[-1]}; one tuned set per task: CMA-ES, "
             f"{out['tune_budget']} evaluations on gust seeds {TRAIN[0]}..{TRAIN[-1]}; the "
             "oracle: CMA-ES on "
             f"each held-out seed alone, {out['restarts']} x {out['oracle_budget']} "
             "evaluations (the first run started at the tuned set). Cost: ITSE summed over "
             "the three channels, bounded failure rule. The causal references (what a "
             "controller that sees only the env's observations takes of the oracle's gain) "
             "are `python -m experiments.rl_report --task TASK`'s, in docs/rl-report/.", "",
             "| task | tuned set, median cost | oracle, median cost | oracle's gain per seed, "
             "median [min, max] | lost (tuned / oracle) |", "|---|---|---|---|---|"]
    for r in headroom_rows(out):
        lines.append(f"| {r['task']} | {r['tuned_median']:.5g} | {r['oracle_median']:.5g} | "
                     f"{100 * r['gain_median']:.1f} % [{100 * r['gain_min']:.1f}, "
                     f"{100 * r['gain_max']:.1f}] | {r['tuned_lost']} / {r['oracle_lost']} "
                     f"of {r['n']} |")
    lines += ["", "## Where the tuned gains sit in the box", "",
              f"Gains of each task's tuned set within {100 * BOUND_TOL:g} % of a bound of the "
              "box (docs/model.md #24; log-scaled gains measured in their log-range).", "",
              "| task | at a bound (of 12) | at the lower bound | at the upper bound | "
              "training cost |", "|---|---|---|---|---|"]
    for name, t in out["tuned"].items():
        b = t["at_bounds"]
        lines.append(f"| {name} | {b['n']} | {', '.join(b['lower']) or '-'} | "
                     f"{', '.join(b['upper']) or '-'} | {t['train_cost']:.5g} |")
    return "\n".join(lines) + "\n"


def write(out: dict, dest: Path, command: str) -> None:
    import csv

    dest.mkdir(parents=True, exist_ok=True)
    with open(dest / "headroom.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["task", "seed", "tuned_cost", "tuned_lost", "oracle_cost", "oracle_lost"])
        for name, o in out["oracle"].items():
            for row in zip(o["seed"], o["tuned_cost"], o["tuned_lost"], o["oracle_cost"],
                           o["oracle_lost"], strict=True):
                s, c0, l0, c1, l1 = row
                w.writerow([name, s, repr(c0), int(l0), repr(c1), int(l1)])
    (dest / "tuned.json").write_text(json.dumps(
        {k: out[k] for k in ("tuned", "wall_s", "tune_budget", "oracle_budget", "restarts")},
        indent=1) + "\n")
    (dest / "README.md").write_text(format_readme(out, command))


# --- the command --------------------------------------------------------------------------------
def add_parser(sub):
    p = sub.add_parser("headroom", help="per task: one tuned set against the per-seed oracle, "
                       "and the tuned gains at the box's bounds")
    names = [t.name for t in TASKS]
    p.add_argument("--tasks", nargs="+", default=names, type=cliargs.name_in(lambda: names,
                                                                             "task"))
    p.add_argument("--out", required=True, help="directory for headroom.csv, tuned.json, "
                   "README.md")
    p.add_argument("--quick", action="store_true",
                   help="4 held-out seeds, budgets 200 / 1 x 100 (a smoke run)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    tasks = tuple(t for t in TASKS if t.name in args.tasks)
    kw = (dict(tune_budget=200, oracle_budget=100, restarts=1, seeds=HELD_OUT[:4])
          if args.quick else {})
    out = run_headroom(tasks, **kw)
    cmd = "quadatt headroom --out " + str(args.out) + (
        "" if set(args.tasks) == {t.name for t in TASKS} else " --tasks " + " ".join(args.tasks))
    write(out, Path(args.out), cmd + (" --quick" if args.quick else ""))
    print(format_readme(out, cmd))
    return 0
