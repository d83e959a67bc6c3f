"""A learned gain schedule against the one tuned gain set, on the task with the most headroom.

    python -m experiments.rl_report --out docs/rl-report      # train, score, write the report
    python -m experiments.rl_report --validate                # the same, scored on VALIDATION

The policy is PPO (stable-baselines3) through the native vector env
(:class:`quad_att_env.env.sb3.QuadAttitudeSB3VecEnv`) in ``action_mode="gains"``: every env
step (``Config.control_period``, 50 ms) it corrects the gains the NFTSMC-LESO law runs with
over the next period, around the task's tuned set: a = clip(a_tuned + scale pi(obs), -1, 1)
in the env's symmetric gain coordinates, on the gains of ``Config.channels`` (roll and
pitch; the others stay the tuned set's), for t < ``Config.gate_s`` (2 s). A zero output is
the tuned set itself and scores exactly ``task.evaluate`` of it (docs/env.md's identity).
It sees the last ``Config.stack`` (4) observations of the env (measured error, the LESO's
rate and disturbance estimates, the reference, the time; :func:`push`), never the episode's
gust or plant: a causal controller, against the headroom table's non-causal oracle
(``quadatt headroom``).

Training rewards are relative to the tuned set on the same episode
(:func:`experiments.rl_demo.base_advantage`), divided by its cost of the episode
(``Config.relative``): an episode returns the per-seed improvement. Every controller is
scored by :func:`quad_att_env.env.score.score_policy` on the held-out seeds (never trained on,
tuned on or explored with; hyperparameters were chosen on ``VALIDATION``): per-seed cost, the lost
flag, and the paired two-sided Wilcoxon signed-rank test (``scipy.stats.wilcoxon``) of the
policy against the tuned set. The run writes ``heldout.csv`` (``seed, controller, cost,
lost``), ``result.json`` and ``README.md`` into ``--out``; the report's run also scores
the validation seeds, in ``result.json`` under ``validation``.

What was tried on ``robust``, first round (PPO, 64 envs, VecNormalize on observations,
rewards relative to the tuned set x 1000, scale 0.25, log_std -2, training seed 0; scored on
the validation seeds 2000..2019, never on the held-out ones; "+x %" is the median over the
seeds of the policy's improvement on the tuned set, "k/20" the seeds it wins, p the paired
Wilcoxon test; wall time of the training on the 2 shared cores, other work running beside
it):

* the schedule every 20 ms on all 12 gains, 2 s training episodes (100 steps), the policy
  gated to t < 2 s, gamma 0.99, lambda 0.95, n_steps 100, batch 1600: 200k steps +2.02 %,
  14/20, p = 0.81 (70 s); 1M +7.16 %, 15/20, p = 0.60 (197 s); 2M +9.05 %, 15/20, p = 0.57
  (659 s). It wins 6-12 % on 15 seeds and loses 8-29 % on the five (2000, 2005, 2006, 2007,
  2014) whose yaw ITSE is 0.1-1.2 and accrues after 2 s: a truncated training episode never
  sees it.
* 5 s training episodes (250 steps), gate 5 s, n_steps 250, batch 4000, 2M: +6.49 %, 15/20,
  p = 0.60 (919 s); the same five seeds lost.
* roll and pitch gains only (8 of the 12), 2 s episodes, 1M: +8.49 %, 15/20, p = 0.60
  (581 s); the same five seeds lost by 7-22 %: their yaw cost comes from faster roll and pitch
  transients (the plant's cross-coupling into the torque-limited yaw on those plants), not
  from the yaw gains.
* full 10 s training episodes, the schedule every 50 ms (200 steps), the gate in training as
  in scoring, gamma 0.995, lambda 0.98, n_steps 200, batch 3200, 1M: all 12 gains +1.29 %,
  14/20, p = 0.058 (262 s); roll and pitch only +3.09 %, 18/20, p = 0.00021 (770 s): the
  yaw-heavy seeds no longer lost (2014: +14.9 %). Every 20 ms with full episodes (500 steps,
  gamma 0.998, batch 4000), roll and pitch only: 2M stopped unfinished; 1M +1.55 %, 13/20,
  p = 0.076 (79 s alone on the cores), scored on the held-out seeds in the same run but not
  adopted (the rule: a larger validation improvement than the reported one's, at p < 0.01).
* the last configuration with scale 0.5: +3.59 %, 15/20, p = 0.0032; with log_std -1.5:
  +3.25 %, 15/20, p = 0.0073 (668 s each, the two side by side). Both pass the rule; scale
  0.5, the larger improvement, is the reported run.

That configuration (whole episodes every 50 ms, roll and pitch, scale 0.5, 1M steps; 1M was
kept over 2M: scale 0.25 gave 3.09 % against 2.62 % on validation) was the first round's
report: held-out +4.66 %, 14/20, p = 0.076.

Second round. Its rule, fixed before its first run: VALIDATION grows to 40 seeds (2000..2039;
the first round's 20 gave a noisy ranking), and a variant is adopted only if its validation
median improvement is larger than the adopted one's, at validation p < 0.01. Each run scored
the held-out seeds too (reported here, never used to choose). Wall times: alone on the cores,
except where a benchmark paused the run (longer). The first round's report, retrained
(bit-identical held-out scores): validation +4.69 %, 31/40, p = 6.9e-06 (145 s).

* ``relative``: each reward divided by the tuned set's cost of the episode (an episode returns
  the per-seed improvement the report takes the median of; before, the episodes with the
  largest costs dominated the gradient), ``reward_scale`` 100: validation +10.25 %, 35/40,
  p = 2.8e-05 (held-out +10.00 %, 14/20, p = 0.011). Adopted.
* with ``stack`` 4 (the policy sees its last four observations, 150 ms from first to last:
  enough to tell the plant's inertia from its response, which one observation cannot):
  +11.18 %, 35/40, p = 3.1e-05 (held-out +10.77 %, 16/20, p = 0.0020; 142 s). Adopted: the
  reported run.
* relative, scale 1.0: +10.06 %, 34/40 (held-out +10.07 %, p = 0.048); relative, no gate
  (the policy acts for the whole episode): +10.27 %, 35/40 (held-out +10.00 %, p = 0.011);
  relative, stack 8: +11.15 %, 33/40, p = 0.0018 (held-out +11.34 %, 15/20, p = 0.019). None
  larger than the adopted one's.
* the reported configuration with training seed 1 (not a candidate, the seed's spread):
  validation +11.19 %, 35/40, p = 2.5e-04; held-out +11.37 %, 16/20, p = 0.0027 (84 s).

The reported configuration is the defaults of :class:`Config`.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

HELD_OUT = tuple(range(1000, 1020))  # the headroom table's held-out seeds
VALIDATION = tuple(range(2000, 2040))  # 40 seeds since the search's second round
TASK_NAME = "robust"  # docs/headroom: the most headroom of the three tasks
CONTROL_PERIOD = 0.05  # s: the schedule's period (the law itself runs every kernel step)


@dataclass(frozen=True)
class Config:
    """The agent (defaults: the reported run)."""

    steps: int = 1_000_000
    n_envs: int = 64
    scale: float = 0.5         # the correction's range in symmetric gain coordinates
    reward_scale: float = 100.0
    stack: int = 4              # the policy sees its last `stack` observations (1: the current)
    relative: bool = True       # rewards relative to the tuned set's episode cost (base_advantage)
    train_steps_per_episode: int | None = None  # truncated training episodes (None: full)
    gate_s: float | None = 2.0  # the policy acts for t < gate_s only (the tuned set after)
    learning_rate: float = 3e-4
    gamma: float = 0.995
    n_steps: int = 200          # rollout length per env: one training episode
    batch_size: int = 3200
    n_epochs: int = 10
    gae_lambda: float = 0.98
    log_std_init: float = -2.0
    net: tuple = (64, 64)
    channels: tuple = (0, 1)    # the channels (roll, pitch, yaw) whose 4 gains it corrects
    seed: int = 0
    control_period: float = CONTROL_PERIOD  # s, over a continuous law (a sampled task: its own)

    def gain_rows(self) -> np.ndarray:
        """The indices, among the 12 gains, of the gains the policy corrects."""
        return np.array([4 * c + j for c in self.channels for j in range(4)])


CONFIG = Config()


def env_kwargs(task_name: str = TASK_NAME, period: float = CONTROL_PERIOD) -> dict:
    """The env arguments of ``task_name`` (a task of the headroom table) in gains mode: the
    schedule's ``period`` over the continuous law, or a sampled task's own period (its law's
    sampling period: changing it would change the task)."""
    from .headroom import spec_of, task_of

    spec = spec_of(task_name)
    sampled = task_of(spec, (0,)).config.control != "continuous"
    return dict(task=spec.base, action_mode="gains",
                control_period=None if sampled else period, **spec.overrides)


def tuned_action(task_name: str = TASK_NAME) -> np.ndarray:
    """The task's tuned set (``quad_att_env.tuned.TASK_TUNED``) as the env's float32 action."""
    from quad_att_env import tuned

    from .headroom import spec_of, task_of

    task = task_of(spec_of(task_name), (0,))
    return task.space.to_symmetric(tuned.task_tuned_gains(task_name)).astype(np.float32)


def scheduled(policy, a0, scale: float, gate_s: float | None, rows=None,
              horizon: float = 10.0):
    """The env action of a correction ``policy``: clip(a0 + scale policy(obs)) on the gains
    ``rows`` (default: all), the tuned set ``a0`` alone from t >= gate_s
    (:func:`experiments.rl_demo.gated`)."""
    from .rl_demo import gated

    rows = np.arange(a0.size) if rows is None else np.asarray(rows)

    def correction(obs):
        d = np.zeros((len(obs), a0.size), dtype=np.float32)
        d[:, rows] = scale * np.asarray(policy(obs), dtype=np.float32)
        return d

    gate = gated(correction, gate_s, horizon)
    return lambda obs: np.clip(a0 + gate(obs), -1.0, 1.0)


def push(hist, obs, stack: int):
    """The history ``hist`` (n, stack x obs_dim, or None) with the observations ``obs`` (n,
    obs_dim) appended, the oldest dropped; an episode's first observation (t = obs[OBS_T] =
    0) fills its whole row (training and scoring share this rule)."""
    from quad_att_env.env.layout import OBS_T

    d = obs.shape[1]
    if hist is None:
        hist = np.tile(obs, (1, stack))
    else:
        hist = np.concatenate([hist[:, d:], obs], axis=1)
    first = obs[:, OBS_T] == 0
    if first.any():
        hist[first] = np.tile(obs[first], (1, stack))
    return hist


def stacked(policy, stack: int):
    """``policy`` (of ``stack`` stacked observations) as a policy of the current observation
    that keeps the history itself (for :func:`scheduled`; one call per env step)."""
    if stack == 1:
        return policy
    state = {"hist": None}

    def act(obs):
        h = state["hist"]
        state["hist"] = push(h if h is not None and len(h) == len(obs) else None, obs, stack)
        return policy(state["hist"])
    return act


def _venv(cfg: Config, task_name: str, a0):
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor, VecNormalize

    from quad_att_env.env.sb3 import QuadAttitudeSB3VecEnv

    from .rl_demo import _scaled, base_advantage

    kw = env_kwargs(task_name, cfg.control_period)
    sb = QuadAttitudeSB3VecEnv(cfg.n_envs, max_episode_steps=cfg.train_steps_per_episode, **kw)
    sb.seed(cfg.seed)
    venv = base_advantage(sb, a0, cfg.relative, **kw)
    rows, horizon = cfg.gain_rows(), sb.vector_env.task.horizon

    class Correction(VecEnvWrapper):
        def reset(self):
            self.obs = self.venv.reset()
            return self.obs

        def step_async(self, actions):
            act = scheduled(lambda o: actions, a0, cfg.scale, cfg.gate_s, rows, horizon)
            self.venv.step_async(act(self.obs))

        def step_wait(self):
            self.obs, rew, done, infos = self.venv.step_wait()
            return self.obs, rew, done, infos

    class Stack(VecEnvWrapper):
        def reset(self):
            self.hist = push(None, self.venv.reset(), cfg.stack)
            return self.hist

        def step_wait(self):
            obs, rew, done, infos = self.venv.step_wait()
            d = obs.shape[1]
            for i in np.flatnonzero(done):  # the ended episode's last stacked observation
                infos[i]["terminal_observation"] = np.concatenate(
                    [self.hist[i, d:], infos[i]["terminal_observation"]])
            self.hist = push(self.hist, obs, cfg.stack)
            return self.hist, rew, done, infos

    space = spaces.Box(-1.0, 1.0, (rows.size,), dtype=np.float32)
    inner = Correction(venv, action_space=space)
    if cfg.stack > 1:
        box = inner.observation_space
        inner = Stack(inner, observation_space=spaces.Box(
            np.tile(box.low, cfg.stack), np.tile(box.high, cfg.stack), dtype=box.dtype))
    return VecNormalize(_scaled(VecMonitor(inner),
                                cfg.reward_scale),
                        norm_obs=True, norm_reward=False, gamma=cfg.gamma)


def train(cfg: Config = CONFIG, task_name: str = TASK_NAME, verbose: int = 0):
    """PPO on the correction; (model, VecNormalize, wall s)."""
    from stable_baselines3 import PPO

    a0 = tuned_action(task_name)
    venv = _venv(cfg, task_name, a0)
    model = PPO("MlpPolicy", venv, n_steps=cfg.n_steps, batch_size=cfg.batch_size,
                n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate, gamma=cfg.gamma,
                gae_lambda=cfg.gae_lambda,
                policy_kwargs=dict(log_std_init=cfg.log_std_init, net_arch=list(cfg.net)),
                seed=cfg.seed, device="cpu", verbose=verbose)
    t0 = time.perf_counter()
    model.learn(total_timesteps=cfg.steps)
    venv.training = False
    return model, venv, time.perf_counter() - t0


def run(cfg: Config = CONFIG, task_name: str = TASK_NAME, seeds=HELD_OUT,
        validation=None, verbose: int = 0) -> dict:
    """Train once, then score the tuned set and the policy on ``seeds`` (and, if given, on
    the ``validation`` seeds: the choice between configurations); the result as a dict."""
    from .headroom import spec_of, task_of
    from .rl_demo import sb3_policy

    model, vecnorm, wall = train(cfg, task_name, verbose)
    policy = sb3_policy(model, vecnorm)
    kw = env_kwargs(task_name, cfg.control_period)
    task = task_of(spec_of(task_name), (0,))
    period = kw["control_period"] or task.config.control_period
    out = {"task": task_name, "env": {k: (list(v) if isinstance(v, tuple) else v)
                                      for k, v in kw.items()},
           "period_s": period, "horizon_s": task.horizon, "config": asdict(cfg),
           "train_wall_s": wall,
           **scores(policy, cfg, task_name, seeds)}
    if validation is not None:
        out["validation"] = scores(policy, cfg, task_name, validation)
    return out


def scores(policy, cfg: Config, task_name: str, seeds) -> dict:
    """The tuned set and the schedule of ``policy`` on ``seeds``: costs, lost flags, the
    median improvement, the seeds won and the paired Wilcoxon test."""
    from quad_att_env.env.score import score_policy

    from .leaderboard.stats import wilcoxon_test

    kw = env_kwargs(task_name, cfg.control_period)
    a0 = tuned_action(task_name)
    base = score_policy(lambda o: np.broadcast_to(a0, (len(o), a0.size)), seeds, **kw)
    pol = score_policy(scheduled(stacked(policy, cfg.stack), a0, cfg.scale, cfg.gate_s,
                                 cfg.gain_rows()), seeds, **kw)
    rel = (base.cost - pol.cost) / base.cost
    return {"seeds": list(seeds),
            "tuned": {"cost": base.cost.tolist(), "lost": base.lost.tolist()},
            "policy": {"cost": pol.cost.tolist(), "lost": pol.lost.tolist()},
            "median_improvement": float(np.median(rel)),
            "better": int(np.sum(pol.cost < base.cost)),
            "wilcoxon": wilcoxon_test(pol.cost, base.cost)}


def headroom_share(out: dict, headroom_csv: Path) -> dict | None:
    """The share of the oracle's headroom (``quadatt headroom``'s per-seed csv) the policy
    took on the seeds both scored: per seed (tuned - policy) / (tuned - oracle), its median,
    and the ratio of the two median improvements. None when the csv has no such seeds."""
    rows = [r for r in csv.DictReader(open(headroom_csv)) if r["task"] == out["task"]]
    oracle = {int(r["seed"]): float(r["oracle_cost"]) for r in rows}
    idx = [i for i, s in enumerate(out["seeds"]) if s in oracle]
    if not idx:
        return None
    c0 = np.asarray(out["tuned"]["cost"])[idx]
    c1 = np.asarray(out["policy"]["cost"])[idx]
    co = np.array([oracle[out["seeds"][i]] for i in idx])
    room = c0 - co
    share = np.where(room > 0, (c0 - c1) / np.where(room > 0, room, 1.0), np.nan)
    return {"n": len(idx), "oracle_median_improvement": float(np.median(room / c0)),
            "median_share": float(np.nanmedian(share)),
            "ratio_of_medians": float(np.median((c0 - c1) / c0) / np.median(room / c0))}


def format_table(out: dict) -> str:
    lines = ["| controller | lost | cost, median [IQR] | max | median improvement | better | "
             "Wilcoxon p |", "|---|---|---|---|---|---|---|"]
    n = len(out["seeds"])
    for name, label in (("tuned", "tuned set (quad_att_env.tuned.TASK_TUNED)"),
                        ("policy", f"PPO gain schedule ({out['config']['steps']} steps, "
                                   f"{out['train_wall_s']:.0f} s)")):
        c = np.asarray(out[name]["cost"])
        q1, q2, q3 = np.percentile(c, [25, 50, 75])
        imp, bet, p = ("-", "-", "-") if name == "tuned" else (
            f"{100 * out['median_improvement']:.2f} %", f"{out['better']}/{n}",
            f"{out['wilcoxon']['p']:.2g}")
        lines.append(f"| {label} | {sum(out[name]['lost'])}/{n} | {q2:.5g} [{q1:.5g}, "
                     f"{q3:.5g}] | {c.max():.5g} | {imp} | {bet} | {p} |")
    return "\n".join(lines)


def write(out: dict, dest: Path, command: str) -> None:
    dest.mkdir(parents=True, exist_ok=True)
    with open(dest / "heldout.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["seed", "controller", "cost", "lost"])
        for name in ("tuned", "policy"):
            for s, c, lost in zip(out["seeds"], out[name]["cost"], out[name]["lost"],
                                  strict=True):
                w.writerow([s, name, repr(float(c)), int(lost)])
    (dest / "result.json").write_text(json.dumps({**out, "command": command}, indent=1)
                                      + "\n")
    (dest / "README.md").write_text(format_readme(out, command))


def format_readme(out: dict, command: str) -> str:
    """The report: the command, the setting, the table, the test and the headroom share."""
    n, w = len(out["seeds"]), out["wilcoxon"]
    period, steps, horizon = out["period_s"], out["config"]["steps"], out["horizon_s"]
    own = "" if out["env"]["control_period"] else (
        " (the period of the task's sampled law: changing it would change the task)")
    when = (f"The schedule acts every {1000 * period:g} ms{own}; its {steps} training steps "
            f"are {steps * period / horizon:.0f} episodes of {horizon:g} s.")
    lines = ["# A learned gain schedule against the tuned gains", "",
             f"Rebuilt by `{command}` (the module's docstring: the method, and every "
             "configuration tried on the validation seeds). Task "
             f"`{out['task']}` ({out['env']}), held-out gust seeds {out['seeds'][0]}.."
             f"{out['seeds'][-1]} (never trained on, tuned on or explored with). {when} "
             "The per-seed "
             "scores are in `heldout.csv` (seed, controller, cost, lost); `result.json` has "
             "the configuration and every figure below.", "", format_table(out), "",
             f"Median improvement per seed, (tuned - policy) / tuned: "
             f"{100 * out['median_improvement']:.2f} %; the policy costs less on "
             f"{out['better']}/{n} seeds; paired two-sided Wilcoxon signed-rank test "
             f"(`scipy.stats.wilcoxon`, exact at n = {n}): p = {w['p']:.2g} (the smallest "
             f"attainable p at n = {n}: {2.0 ** (1 - n):.2g}).", ""]
    v = out.get("validation")
    if v:
        where = ("where the configuration was chosen" if out["task"] == TASK_NAME else
                 f"of this task; the configuration was chosen on `{TASK_NAME}`'s, and this "
                 "report is its causal reference for the headroom table")
        lines += [f"The same policy on the validation seeds {v['seeds'][0]}..{v['seeds'][-1]} "
                  f"({where}): {100 * v['median_improvement']:.2f} "
                  f"%, {v['better']}/{len(v['seeds'])} seeds, p = {v['wilcoxon']['p']:.2g}, "
                  f"lost {sum(v['policy']['lost'])}.", ""]
    h = out.get("headroom_share")
    if h:
        lines += [f"Headroom (`quadatt headroom`, the same {h['n']} seeds): the non-causal "
                  f"oracle improves on the tuned set by {100 * h['oracle_median_improvement']:.1f}"
                  f" % on the median seed; the policy took {100 * h['median_share']:.0f} % of "
                  "the oracle's improvement on the median seed (ratio of the median "
                  f"improvements: {100 * h['ratio_of_medians']:.0f} %).", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.rl_report", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=None, help="directory for heldout.csv and result.json")
    ap.add_argument("--validate", action="store_true", help="score on VALIDATION instead")
    ap.add_argument("--task", default=TASK_NAME, choices=["paper-step-limited", "robust",
                                                          "realistic"])
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                    help="Config overrides (exploration), e.g. scale=0.5 gate_s=none")
    ap.add_argument("--headroom", default=None, metavar="CSV",
                    help="quadatt headroom's headroom.csv: report the share of the oracle's "
                    "headroom the policy took")
    ap.add_argument("--verbose", type=int, default=0)
    args = ap.parse_args(argv)
    over = {} if args.steps is None else {"steps": args.steps}
    fields = {f: type(v) for f, v in asdict(CONFIG).items()}
    for item in args.set:
        k, _, v = item.partition("=")
        if k not in fields:
            ap.error(f"unknown Config field {k!r}; allowed: {sorted(fields)}")
        over[k] = None if v.lower() == "none" else (
            tuple(int(x) for x in v.split(",")) if fields[k] is tuple else
            (float(v) if fields[k] in (float, type(None)) else int(v)))
    import torch

    torch.set_num_threads(1)
    out = run(replace(CONFIG, **over), args.task, VALIDATION if args.validate else HELD_OUT,
              None if args.validate else VALIDATION, args.verbose)
    p = out["wilcoxon"]["p"]
    print(f"{args.task}: policy vs tuned set, median improvement "
          f"{100 * out['median_improvement']:.2f} %, better on {out['better']}/"
          f"{len(out['seeds'])}, Wilcoxon p {p:.3g}, lost {sum(out['policy']['lost'])} "
          f"(tuned {sum(out['tuned']['lost'])}), training {out['train_wall_s']:.0f} s")
    if args.headroom:
        out["headroom_share"] = headroom_share(out, Path(args.headroom))
    print(format_table(out))
    if out.get("headroom_share"):
        print(json.dumps(out["headroom_share"]))
    if args.out:
        write(out, Path(args.out), "python -m experiments.rl_report " + " ".join(
            sys.argv[1:] if argv is None else argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
