"""`quadatt simulate`: one closed-loop episode from the command line."""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from quad_att_env.gusts import GUST_LAWS
from quad_att_env.metrics import METRIC_NAMES
from quad_att_env.params import CHANNELS, CONTROLLERS, paper_gains
from quad_att_env.references import REFERENCES
from quad_att_env.sim import INTEGRATORS, OBSERVERS
from quad_att_env.tasks import make_task


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("simulate", help="simulate one episode and print its metrics")
    p.add_argument("--controller", choices=CONTROLLERS, default="nftsmc-leso")
    p.add_argument("--gains", default="paper",
                   help="'paper' (Tables 2, 5, 6) or a JSON list of the controller's gains")
    p.add_argument("--reference", choices=REFERENCES, default="paper-step",
                   help="paper-step (Case 1, cost = ITSE of all channels) or paper-cosine "
                        "(Case 3, cost = roll ITSE)")
    p.add_argument("--gust", choices=GUST_LAWS, default="zoh")
    p.add_argument("--amplitude", type=float, default=None,
                   help="gust torque scale (default: 1 for paper-step, 10 for paper-cosine)")
    p.add_argument("--seed", type=int, default=0, help="gust seed (>= 0)")
    p.add_argument("--dt", type=float, default=1e-3, help="integration step [s]")
    p.add_argument("--horizon", type=float, default=10.0, help="[s]")
    p.add_argument("--integrator", choices=INTEGRATORS, default="rk4")
    p.add_argument("--observer", choices=OBSERVERS, default="leso")
    p.add_argument("--control", choices=("continuous", "sampled"), default="continuous")
    p.add_argument("--torque-limit", default=None,
                   help="N m (one number for all channels) or 'paper' (Table-1-derived)")
    p.add_argument("--inertia-scale", type=float, default=1.0,
                   help="plant inertia = scale x Table 1 (controllers keep the nominal b)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="write the Fig. 4-7 style figure")
    p.set_defaults(func=run)
    return p


def _fail(msg: str) -> int:
    print(f"quadatt simulate: error: {msg}", file=sys.stderr)
    return 2


def run(args) -> int:
    if args.gains == "paper":
        gains = paper_gains(args.controller)
    else:
        try:
            gains = np.asarray(json.loads(args.gains), dtype=float)
        except (ValueError, TypeError) as exc:
            return _fail(f"--gains must be 'paper' or a JSON list of numbers, got "
                         f"{args.gains!r} ({exc})")
    tl = args.torque_limit
    if tl is not None and tl != "paper":
        try:
            tl = float(tl)
        except ValueError:
            return _fail(f"--torque-limit must be a number of N m or 'paper', got {tl!r}")
    overrides = dict(controller=args.controller, gust=args.gust, seed=args.seed, dt=args.dt,
                     horizon=args.horizon, integrator=args.integrator, observer=args.observer,
                     control=args.control, torque_limit=tl, inertia_scale=args.inertia_scale)
    if args.amplitude is not None:
        overrides["amplitude"] = args.amplitude
    try:
        task = make_task(args.reference, **overrides)
        task.simulator.layout.validate(gains)
    except ValueError as exc:
        return _fail(str(exc))
    result = task.simulate(gains)
    if args.plot:
        from quad_att_env.plots import save_episode_figure
        save_episode_figure(result, args.plot,
                            f"{args.controller}, {args.reference}, gust {args.gust} "
                            f"x{task.config.gust_spec.amplitude:g}, seed {args.seed}")
    if args.json:
        print(json.dumps(result.to_json()))
        return 0
    print(f"{args.controller} on {args.reference}: cost {result.cost:.6g}"
          + (f"  DIVERGED at t = {result.t_div:.4g} s" if result.diverged else ""))
    print(f"{'channel':8s}" + "".join(f"{k:>12s}" for k in METRIC_NAMES))
    for ch in CHANNELS:
        print(f"{ch:8s}" + "".join(f"{result.metrics[ch][k]:12.5g}" for k in METRIC_NAMES))
    return 0
