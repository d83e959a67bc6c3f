"""Learning demonstration: can a learned policy beat the best tuned controller on held-out gusts?

    python -m experiments.rl_demo --mode residual   # PPO on the residual of the tuned base law
    python -m experiments.rl_demo --mode torque     # PPO as the whole controller (torque mode)
    python -m experiments.rl_demo --mode both       # both, one table
    python -m experiments.rl_demo --tune-base       # re-run the CMA-ES behind tuned.RESIDUAL_BASE

Task ``paper-step-limited``: Case 1 (steps of [1, -1, 0.5] rad, zoh gust, cost = ITSE of the
three channels) with the assumed torque limits (``torque_limit="paper"``,
docs/model.md #7): 1.885 N m on roll and pitch, 0.302 N m on yaw. Every controller is scored
the same way, by :func:`quad_att_env.env.score.score_policy` on the 20 ``HELD_OUT`` gust seeds
(never used in training, tuning or the exploration below): per-seed cost = ITSE under the
bounded failure rule, lost = the loss-of-control rule ended the episode. Gain rows are the
residual env with a zero action, which scores exactly ``task.evaluate(gains)``. The table gives
the lost count, the median ITSE [interquartile range], the max, and the paired two-sided
Wilcoxon signed-rank test (``scipy.stats.wilcoxon``) of each row against the base gains over
the 20 seeds.

* ``residual``: ``QuadAttitude-v0`` with ``action_mode="residual"``: the torque is the NFTSMC-LESO
  law with the tuned base gains of ``quad_att_env.tuned`` plus the policy's correction
  (``RESIDUAL.residual_scale`` x the limits), clamped. PPO through the native vector env
  (:class:`quad_att_env.env.sb3.QuadAttitudeSB3VecEnv`), observations normalised
  (``VecNormalize``), rewards scaled by ``RESIDUAL.reward_scale``.
* ``torque``: the policy is the whole controller; PPO on ``DummyVecEnv`` of single envs with a
  curriculum over the step size (see ``TORQUE``), as in quad-att-env 0.1.

Nothing is saved unless ``--save`` is given (model zips do not belong in git).

How much room there is. The base gains (CMA-ES, 2000 evaluations on gust seeds 0..15) cost
0.0549 (median over 20 seeds), 95 % of it in the first second: the roll and pitch steps are
torque-limited (20 rad/s^2), and the base's roll ITSE (0.0171-0.0175) is already at the
bang-bang bound of a double integrator without gust (0.0175, computed here by searching the
switch time); yaw saturates 41 % of the time under its 0.30 N m limit and a 0.2 N m mean
gust. An open-loop residual (10 time pieces of 0.1 s per channel over the first second,
CMA-ES, 40 iterations on 8 training seeds, scale 1) gained 0.16 % on the validation seeds
(16/20 better). A learned residual can only win by a fraction of a percent.

What was tried (PPO unless said, 64 envs through the adapter, VecNormalize on observations,
seed 0; scored on the 20 VALIDATION seeds 2000..2019, never on the held-out ones; "+x %" is
the median over the seeds of the policy's cost relative to the base's on the same seed,
"k/20" the seeds where the policy costs less, p the paired Wilcoxon test; wall time of the
training on the 2 shared cores, load average 5-9):

* 50k steps, residual scale 0.25, log_std -2, reward x 20: +1.5 %, 1/20 (the untrained
  policy's small non-zero output already costs this much).
* 300k steps, same: +6.8 %, 0/20 (723 s). The policy drifts in the steady state (t > 1 s,
  where the base's cost is ~0): a mean residual of ~0.08 and its feedback through the 10 ms
  hold cost +0.003 ITSE on pitch, a signal PPO cannot see among the gusts' variance.
* scale 1.0, log_std -2.5: +6.9 %, 0/20 (424 s). (VecNormalize reward normalisation and
  gamma 0.98 / n_steps 128 were started and stopped unfinished.)
* the reward relative to the base controller on the same gust (:func:`base_advantage`; the
  return is base cost - policy cost), x 1000: +0.79 %, 3/20 (384 s); with scale 1.0,
  log_std -2.5: +0.26 %, 4/20, p = 0.11 (653 s).
* + training episodes of 1.5 s and the residual gated to t < 1.5 s: +0.12 %, 3/20 (506 s);
  + n_epochs 10, n_steps 150, batch 2400: -0.02 %, 14/20, p = 0.036 (885 s); n_epochs 20
  and lr 1e-4: -0.01 %, 12/20, p = 0.62 (444 s).
* TD3 (16 envs, actor output layer scaled to ~0, Gaussian action noise 0.1 or 0.05, lr 1e-3
  or 3e-4, 200k steps): +0.61 % and +0.80 %, 1/20 and 2/20 (217-233 s).
* 1 s training episodes, gate 1 s, n_epochs 10, n_steps 100, batch 1600 (the defaults):
  -0.06 %, 15/20, p = 0.044 (437 s). The same for 400k steps: -0.02 %, 12/20, p = 0.47
  (900 s); with training seed 1: +0.02 %, 6/20, p = 0.036 in the base's favour (493 s).

So on the validation seeds the residual policy ties the base to within a few hundredths of a
percent: one training seed wins (p < 0.05), another loses (p < 0.05), longer training does
not help. The reported run uses those defaults with seed 0 (chosen on the validation seeds,
before any held-out score was seen).
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass, replace
from functools import partial

import numpy as np

HELD_OUT = tuple(range(1000, 1020))  # gust seeds of the table: never trained, tuned or explored
VALIDATION = tuple(range(2000, 2020))  # gust seeds the hyperparameter exploration was scored on
TASK = dict(task="paper-step", torque_limit="paper")


@dataclass(frozen=True)
class ResidualConfig:
    """The residual agent (defaults: the configuration of the reported run).

    ``advantage``: rewards relative to the base controller on the same gust
    (:func:`base_advantage`); ``train_steps_per_episode``: training episodes truncated after
    this many env steps (None: the full horizon; the time observation stays t / T, so the
    truncated episodes are the first part of the scored ones); ``gate_s``: the policy acts
    for t < gate_s only (the base law alone afterwards; None: always), in training (by the
    truncation) and in scoring alike.
    """

    algo: str = "ppo"           # "ppo" or "td3"
    steps: int = 300_000
    n_envs: int = 64
    residual_scale: float = 1.0
    reward_scale: float = 1000.0
    advantage: bool = True
    train_steps_per_episode: int | None = 100
    gate_s: float | None = 1.0
    learning_rate: float = 3e-4
    gamma: float = 0.99
    net: tuple = (64, 64)
    # PPO
    n_steps: int = 100          # rollout length per env: one training episode
    batch_size: int = 1600
    n_epochs: int = 10
    gae_lambda: float = 0.95
    log_std_init: float = -2.5
    # TD3
    action_noise: float = 0.1
    seed: int = 0


@dataclass(frozen=True)
class TorqueConfig:
    """PPO in torque mode, quad-att-env 0.1's demo (gSDE, curriculum, reward 10 / C_max)."""

    steps: int = 200_000
    n_envs: int = 8
    n_steps: int = 256
    learning_rate: float = 1e-3
    gamma: float = 0.99
    log_std_init: float = -1.5
    reward_scale: float = 10.0 / 370.1  # 10 / C_max of paper-step
    seed: int = 0


RESIDUAL = ResidualConfig()
TORQUE = TorqueConfig()
# torque curriculum: env i follows the paper-step reference scaled by STEP_SCALES[i]. Case 1
# starts 1 rad (roll, pitch) from a loss bound of pi/2: an untrained policy's exploration noise
# loses control within ~1 s there, and learns little; smaller steps start far from the bound.
STEP_SCALES = (0.0, 0.25, 0.5, 0.75, 1.0, 1.0, 1.0, 1.0)
PAPER_STEPS = (1.0, -1.0, 0.5)  # rad, Case 1


# --- scoring ------------------------------------------------------------------------------------
def score(policy, mode: str, seeds=HELD_OUT, **env_kwargs):
    """:func:`score_policy` on the demo's task (``mode``: ``residual`` or ``torque``)."""
    from quad_att_env.env.score import score_policy

    return score_policy(policy, seeds, action_mode=mode, **{**TASK, **env_kwargs})


def score_gains(gains, seeds=HELD_OUT):
    """Fixed gains: the residual env with a zero action (exactly ``task.evaluate(gains)``)."""
    return score(lambda obs: np.zeros((len(obs), 3)), "residual", seeds,
                 base_gains=np.asarray(gains, dtype=float))


def sb3_policy(model, vecnorm):
    """The deterministic policy of a trained SB3 model behind its VecNormalize statistics."""
    return lambda obs: model.predict(vecnorm.normalize_obs(obs), deterministic=True)[0]


def summary(name: str, res, base=None) -> dict:
    """One table row; ``base``: the scores the Wilcoxon test pairs with (same seeds)."""
    from experiments.leaderboard.stats import wilcoxon_test

    c = res.cost
    q25, q75 = np.percentile(c, [25, 75])
    row = {"name": name, "lost": int(res.lost.sum()), "n": int(c.size),
           "itse_median": float(np.median(c)), "itse_q25": float(q25), "itse_q75": float(q75),
           "itse_max": float(np.max(c)), "wilcoxon_p": None, "better": None,
           "costs": c.tolist()}
    if base is not None and not np.array_equal(c, base.cost):
        row["wilcoxon_p"] = wilcoxon_test(c, base.cost)["p"]
        row["better"] = int(np.sum(c < base.cost))
    return row


# --- training -----------------------------------------------------------------------------------
def base_cost_curves(seeds, max_steps: int, base_action=None, **env_kwargs) -> np.ndarray:
    """(len(seeds), max_steps + 1): the base controller's running cost (``info["cost"]``, the
    failure price included at a loss) after each env step on each gust seed, held after the
    episode ends: the env with the constant ``base_action`` (default: a zero action, the
    residual env's base law; ``action_mode`` from ``env_kwargs``, default ``"residual"``),
    the same kernel as the policy's."""
    from quad_att_env.env import QuadAttitudeVectorEnv

    n = len(seeds)
    kw = {"action_mode": "residual", **env_kwargs}
    venv = QuadAttitudeVectorEnv(n, max_episode_steps=max_steps, parallel=False, **kw)
    venv.reset(seed=0, options={"gust_seed": [int(s) for s in seeds]})
    curves = np.zeros((n, max_steps + 1))
    done = np.zeros(n, dtype=bool)
    shape = (n,) + venv.single_action_space.shape
    a = (np.zeros(shape, dtype=np.float32) if base_action is None
         else np.broadcast_to(np.asarray(base_action, dtype=np.float32), shape))
    for k in range(max_steps):
        _, _, term, trunc, info = venv.step(a)
        curves[:, k + 1] = np.where(done, curves[:, k], info["cost"])
        done |= term | trunc
    return curves


def base_advantage(venv, base_action=None, relative: bool = False, **env_kwargs):
    """``venv`` (a :class:`QuadAttitudeSB3VecEnv`) with rewards relative to the base
    controller on the same gust (the env with the constant ``base_action``, default a zero
    residual: :func:`base_cost_curves`): step reward + the base's cost increment at that step,
    and, when the episode terminates early (lost), + the base's cost still to come until the
    truncation point; so an episode returns ``base cost - policy cost`` (0 for the base
    action). The base's rewards do not depend on the policy, so the optimal policy is
    unchanged; they remove most of the gust's variance from the returns (common random
    numbers). ``relative``: each reward divided by the base's whole-episode cost on that
    episode, so an episode returns (base cost - policy cost) / base cost, the per-seed
    improvement a report takes the median of (every episode weighs the same, not by its
    cost)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    def curves(seeds, n_max):
        return base_cost_curves(seeds, n_max, base_action, **env_kwargs)

    class BaseAdvantage(VecEnvWrapper):
        def reset(self):
            obs = self.venv.reset()
            self.n_max = self.venv.vector_env.max_episode_steps
            self.curves = curves([d["gust_seed"] for d in self.venv.reset_infos], self.n_max)
            self.k = np.zeros(self.num_envs, dtype=np.int64)
            return obs

        def step_wait(self):
            obs, rew, done, infos = self.venv.step_wait()
            i, k = np.arange(self.num_envs), self.k + 1
            shaped = rew.astype(np.float64) + self.curves[i, k] - self.curves[i, k - 1]
            term = done & ~np.array([d["TimeLimit.truncated"] for d in infos])
            shaped[term] += self.curves[term, self.n_max] - self.curves[term, k[term]]
            if relative:
                shaped /= self.curves[:, self.n_max]
            self.k = k
            if done.any():
                rows = np.flatnonzero(done)
                self.curves[rows] = curves([self.venv.reset_infos[r]["gust_seed"]
                                            for r in rows], self.n_max)
                self.k[rows] = 0
            return obs, shaped.astype(np.float32), done, infos

    return BaseAdvantage(venv)


def _scaled(venv, scale: float):
    """``venv`` with rewards multiplied by ``scale`` (an SB3 VecEnvWrapper)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class ScaleReward(VecEnvWrapper):
        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            obs, rew, done, info = self.venv.step_wait()
            return obs, rew * np.float32(scale), done, info

    return ScaleReward(venv)


def _residual_venv(cfg: ResidualConfig):
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from quad_att_env.env.sb3 import QuadAttitudeSB3VecEnv

    venv = QuadAttitudeSB3VecEnv(cfg.n_envs, action_mode="residual",
                                 residual_scale=cfg.residual_scale,
                                 max_episode_steps=cfg.train_steps_per_episode, **TASK)
    venv.seed(cfg.seed)
    if cfg.advantage:
        venv = base_advantage(venv, **TASK)
    return VecNormalize(_scaled(VecMonitor(venv), cfg.reward_scale), norm_obs=True,
                        norm_reward=False, gamma=cfg.gamma)


def _residual_model(cfg: ResidualConfig, venv, verbose: int):
    from stable_baselines3 import PPO, TD3
    from stable_baselines3.common.noise import NormalActionNoise

    if cfg.algo == "ppo":
        return PPO("MlpPolicy", venv, n_steps=cfg.n_steps, batch_size=cfg.batch_size,
                   n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate, gamma=cfg.gamma,
                   gae_lambda=cfg.gae_lambda,
                   policy_kwargs=dict(log_std_init=cfg.log_std_init, net_arch=list(cfg.net)),
                   seed=cfg.seed, device="cpu", verbose=verbose)
    if cfg.algo != "td3":
        raise ValueError(f"unknown algo {cfg.algo!r}; allowed: ['ppo', 'td3']")
    import torch

    model = TD3("MlpPolicy", venv, learning_rate=cfg.learning_rate, buffer_size=300_000,
                learning_starts=0, batch_size=256, gamma=cfg.gamma, train_freq=1,
                action_noise=NormalActionNoise(np.zeros(3), np.full(3, cfg.action_noise)),
                policy_kwargs=dict(net_arch=list(cfg.net)), seed=cfg.seed, device="cpu",
                verbose=verbose)
    with torch.no_grad():  # start at the base controller: the actor's output layer near 0
        for actor in (model.actor, model.actor_target):
            last = [m for m in actor.mu if isinstance(m, torch.nn.Linear)][-1]
            last.weight.mul_(0.01)
            last.bias.zero_()
    return model


def train_residual(cfg: ResidualConfig = RESIDUAL, verbose: int = 0):
    """The residual agent through the native vector env; (model, VecNormalize, wall s)."""
    venv = _residual_venv(cfg)
    model = _residual_model(cfg, venv, verbose)
    t0 = time.perf_counter()
    model.learn(total_timesteps=cfg.steps)
    venv.training = False
    return model, venv, time.perf_counter() - t0


def gated(policy, gate_s: float | None, horizon: float = 10.0):
    """``policy`` acting for t < gate_s only (zero output afterwards): t = obs[OBS_T] T."""
    from quad_att_env.env.layout import OBS_T

    if gate_s is None:
        return policy
    t_gate = gate_s / horizon
    return lambda obs: policy(obs) * (obs[:, OBS_T] < t_gate)[:, None]


def _torque_env(step_scale: float, reward_scale: float):
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor

    import quad_att_env  # noqa: F401  (registers QuadAttitude-v0)

    kw = dict(TASK)
    if step_scale != 1.0:
        kw["reference"] = tuple(step_scale * r for r in PAPER_STEPS)
    env = gym.make("QuadAttitude-v0", action_mode="torque", **kw)
    return Monitor(gym.wrappers.TransformReward(env, lambda r: reward_scale * r))


def train_torque(cfg: TorqueConfig = TORQUE, verbose: int = 0):
    """PPO in torque mode with the step-size curriculum; (model, VecNormalize, wall s)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    scales = [STEP_SCALES[i % len(STEP_SCALES)] for i in range(cfg.n_envs)]
    venv = DummyVecEnv([partial(_torque_env, sc, cfg.reward_scale) for sc in scales])
    venv.seed(cfg.seed)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=False, gamma=cfg.gamma)
    model = PPO("MlpPolicy", venv, n_steps=cfg.n_steps, batch_size=256, n_epochs=10,
                gamma=cfg.gamma, gae_lambda=0.95, learning_rate=cfg.learning_rate,
                use_sde=True, sde_sample_freq=4,
                policy_kwargs=dict(log_std_init=cfg.log_std_init, net_arch=[64, 64]),
                seed=cfg.seed, device="cpu", verbose=verbose)
    t0 = time.perf_counter()
    model.learn(total_timesteps=cfg.steps)
    venv.training = False
    return model, venv, time.perf_counter() - t0


def tune_base(budget: int = 2000, seed: int = 0) -> dict:
    """The CMA-ES run recorded in ``quad_att_env/tuned.py`` (gust bank RESIDUAL_BASE_BANK)."""
    from experiments.tune import tune
    from quad_att_env import tuned

    out = tune(TASK["task"], "cmaes", budget, seed, gust_seeds=tuned.RESIDUAL_BASE_BANK,
               progress=False, torque_limit=TASK["torque_limit"])
    out.pop("history")
    return out


# --- the command --------------------------------------------------------------------------------
def run(mode: str, residual: ResidualConfig = RESIDUAL, torque: TorqueConfig = TORQUE,
        seeds=HELD_OUT, save: str | None = None, verbose: int = 0) -> dict:
    """Train what ``mode`` asks for and score everything on ``seeds``; the table as a dict."""
    import quad_att_env
    from quad_att_env import tuned

    base = score_gains(tuned.residual_base_gains(), seeds)
    rows = [summary("base: CMA-ES-tuned NFTSMC-LESO gains (tuned.py)", base),
            summary("Table 2 NFTSMC-LESO gains", score_gains(quad_att_env.paper_gains(), seeds),
                    base)]
    walls = {}
    trained = ((("residual", train_residual, residual),) if mode in ("residual", "both") else ())
    trained += ((("torque", train_torque, torque),) if mode in ("torque", "both") else ())
    for name, train, cfg in trained:
        model, vecnorm, walls[name] = train(cfg, verbose)
        pol = sb3_policy(model, vecnorm)
        kw = {}
        if name == "residual":
            pol, kw = gated(pol, cfg.gate_s), {"residual_scale": cfg.residual_scale}
        res = score(pol, name, seeds, **kw)
        algo = getattr(cfg, "algo", "ppo").upper()
        rows.append(summary(f"{algo} {name} policy ({cfg.steps} steps, {walls[name]:.0f} s)",
                            res, base))
        if save:
            model.save(f"{save}_{name}_model")
            vecnorm.save(f"{save}_{name}_vecnormalize.pkl")
    return {"rows": rows, "train_wall_s": walls, "seeds": list(seeds),
            "residual": asdict(residual), "torque": asdict(torque)}


def format_table(out: dict) -> str:
    lines = [f"gust seeds {out['seeds'][0]}..{out['seeds'][-1]}; cost = ITSE (bounded rule); "
             f"Wilcoxon: paired, two-sided, against the base gains",
             f"{'controller':56s} {'lost':>5s} {'median':>8s} {'IQR':>19s} {'max':>8s} "
             f"{'p':>8s} {'better':>6s}"]
    for r in out["rows"]:
        p = "-" if r["wilcoxon_p"] is None else f"{r['wilcoxon_p']:.2g}"
        b = "-" if r["better"] is None else f"{r['better']}/{r['n']}"
        lines.append(f"{r['name']:56s} {r['lost']:2d}/{r['n']:2d} {r['itse_median']:8.4g} "
                     f"[{r['itse_q25']:8.4g}, {r['itse_q75']:8.4g}] {r['itse_max']:8.4g} "
                     f"{p:>8s} {b:>6s}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.rl_demo", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", default="residual", choices=["residual", "torque", "both"])
    ap.add_argument("--steps", type=int, default=None,
                    help="env steps per policy (default: each config's, at most 1e6)")
    ap.add_argument("--seed", type=int, default=0, help="training seed")
    ap.add_argument("--tune-base", action="store_true",
                    help="only re-run the CMA-ES tuning of the base gains and print it")
    ap.add_argument("--save", default=None, help="path prefix to save models and VecNormalize")
    ap.add_argument("--verbose", type=int, default=0)
    args = ap.parse_args(argv)
    if args.steps is not None and not 1 <= args.steps <= 1_000_000:
        ap.error(f"--steps must be in [1, 1000000], got {args.steps}")
    if args.tune_base:
        print(json.dumps(tune_base(), indent=1))
        return 0
    import torch

    torch.set_num_threads(1)
    over = {"seed": args.seed} | ({} if args.steps is None else {"steps": args.steps})
    out = run(args.mode, replace(RESIDUAL, **over), replace(TORQUE, **over), save=args.save,
              verbose=args.verbose)
    print(format_table(out))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
