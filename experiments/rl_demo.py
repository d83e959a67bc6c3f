"""Learning demonstration: an SB3 agent as the attitude controller (torque mode) of QuadAttitude-v1.

    python -m experiments.rl_demo        # PPO, 200k env steps, then the held-out comparison

Task ``paper-step`` (Case 1: steps of [1, -1, 0.5] rad, zoh gust, cost = ITSE of the three
channels) with the Table-1-derived torque limits (``torque_limit="paper"``, docs/model.md #7):
1.88 N m on roll and pitch, 0.30 N m on yaw, against a yaw gust of mean 0.2 N m that exceeds the
yaw limit ~10 % of the time. The control period stays 10 ms.

What it takes to learn within 200k steps (each tried here; PPO, 8 envs x 256-step rollouts):

* observation normalisation (SB3 ``VecNormalize``) and a reward scale (Gymnasium
  ``TransformReward``, ``REWARD_SCALE`` = 10 / C_max: a loss of control at t = 0 returns -10,
  a good episode ~ -0.1);
* a curriculum over the reference (``STEP_SCALES``): Case 1 starts roll and pitch 1 rad from
  the loss bound of pi/2, where an untrained policy's exploration loses control within ~1 s;
  envs whose steps are scaled by 0 .. 0.75 start far from it, and since the policy observes the
  error, what it learns there carries over to the full steps;
* smooth exploration (gSDE, ``use_sde=True``), learning rate 1e-3, gamma 0.99. Without gSDE
  (log_std -1 or -1.5, lr 3e-4) PPO still lost control on 20/20 held-out seeds after 200k
  steps, with or without the curriculum; with gSDE, gamma 0.98 lost 2/20 (scale 10 / C_max)
  and 11/20 (scale 1 / C_max), and 0/20 (median ITSE 28.7) with the scale 1 / C_max and a
  learning rate decaying to 0 (``--lr-decay``). SAC ran at ~30 steps/s on the shared cores
  (200k steps: > 1 h): not used.

The learnt policy is run deterministically on ``HELD_OUT`` gust seeds (training episodes draw
their seeds from the env's generator over [0, 2^31 - 1): a collision has probability ~1e-8 per
episode) and reported beside Table 2's NFTSMC-LESO gains and CMA-ES-tuned gains under the same
limits (``optimizers.make("cmaes", dim=12, budget=600, seed=0)`` on
``make_task("paper-step", torque_limit="paper")``, gust seed 0). Nothing is saved unless
``--save`` is given (model zips do not belong in git).

Measured here (2 cores shared with other jobs; seed 0, bit-reproducible): training 105-237 s,
the whole script 2 min 17 s. Held-out seeds, cost = ITSE (bounded rule), median [max]:
PPO 0/20 lost, 18.7 [24.8] (seed 1: 0/20, 25.6); Table 2's gains 3/20 lost, 5.5 [363];
CMA-ES-tuned gains 0/20 lost, 0.095 [0.86].
"""
from __future__ import annotations

import argparse
import json
import time
from functools import partial

import numpy as np

HELD_OUT = tuple(range(1000, 1020))  # gust seeds never used in training or tuning
TASK = dict(task="paper-step", torque_limit="paper")


def c_max(task) -> float:
    """The bounded rule's cost scale sum_c w_c E_c^2 T^2 / 2 (quad_att_env.metrics)."""
    from quad_att_env import metrics as M

    return M.tail_weight(task.weights, task.config.error_bound) * task.horizon ** 2


REWARD_SCALE = 10.0 / 370.1  # 10 / C_max of paper-step (C_max = 3 (pi/2)^2 10^2 / 2)


def gains_results(gains, seeds=HELD_OUT) -> dict:
    """Per-seed cost and loss flags of a fixed gain vector on the demo's task."""
    import quad_att_env
    from quad_att_env import kernel as K

    task = quad_att_env.make_task(TASK["task"], torque_limit=TASK["torque_limit"],
                                  seeds=tuple(seeds))
    st = task.simulator.run_batch(np.asarray(gains, dtype=float)[None, :], list(seeds))
    costs = task.simulator.cost(st.acc, st.status, task.weights)
    return {"costs": costs, "terminations": int(np.sum(st.status != K.DONE))}


def tune(budget: int = 600, seed: int = 0) -> tuple[np.ndarray, float, float]:
    """CMA-ES on the demo's task (gust seed 0); returns (gains, cost, wall time [s])."""
    import optimizers
    import quad_att_env

    task = quad_att_env.make_task(TASK["task"], torque_limit=TASK["torque_limit"])
    opt = optimizers.make("cmaes", dim=task.space.dim, budget=budget, seed=seed)
    t0 = time.perf_counter()
    res = optimizers.minimize(lambda U: task.evaluate(task.space.from_unit(U)), opt)
    return task.space.from_unit(np.asarray(res.u)), float(res.cost), time.perf_counter() - t0


# Training curriculum: env i follows the paper-step reference scaled by STEP_SCALES[i]. Case 1
# starts 1 rad (roll, pitch) from a loss bound of pi/2: an untrained policy's exploration noise
# loses control within ~1 s there, and learns little. Smaller steps start far from the bound,
# and the error observation lets what is learnt there carry over to the full steps.
STEP_SCALES = (0.0, 0.25, 0.5, 0.75, 1.0, 1.0, 1.0, 1.0)
PAPER_STEPS = (1.0, -1.0, 0.5)  # rad, Case 1


def make_env(step_scale: float = 1.0, reward_scale: float = REWARD_SCALE):
    """A training env: QuadAttitude-v1 in torque mode on the demo's task with its reference
    steps scaled by ``step_scale``, reward scaled by ``reward_scale`` (``TransformReward``)."""
    import gymnasium as gym

    import quad_att_env  # noqa: F401  (registers QuadAttitude-v1)

    kw = dict(TASK)
    if step_scale != 1.0:
        kw["reference"] = tuple(step_scale * r for r in PAPER_STEPS)
    env = gym.make("QuadAttitude-v1", action_mode="torque", **kw)
    return gym.wrappers.TransformReward(env, lambda r: reward_scale * r)


def train(algo: str = "ppo", steps: int = 200_000, seed: int = 0, n_envs: int = 8,
          verbose: int = 0, gamma: float = 0.99, n_steps: int = 256, curriculum: bool = True,
          log_std_init: float = -1.5, learning_rate: float = 1e-3, sde: bool = True,
          reward_scale: float = REWARD_SCALE, lr_decay: bool = False):
    """Train an SB3 agent; returns (model, VecNormalize wrapper, wall time [s])."""
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    if algo not in ("ppo", "sac"):
        raise ValueError(f"unknown algo {algo!r}; allowed: ['ppo', 'sac']")
    n = n_envs if algo == "ppo" else 1
    scales = [STEP_SCALES[i % len(STEP_SCALES)] for i in range(n)] if curriculum else [1.0] * n
    fns = [partial(make_env, sc, reward_scale) for sc in scales]
    venv = DummyVecEnv([(lambda f=f: Monitor(f())) for f in fns])
    venv.seed(seed)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=False, gamma=gamma)
    t0 = time.perf_counter()
    if algo == "ppo":
        model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=256, n_epochs=10,
                    gamma=gamma, gae_lambda=0.95, ent_coef=0.0,
                    learning_rate=(lambda f: learning_rate * f) if lr_decay else learning_rate,
                    use_sde=sde, sde_sample_freq=4 if sde else -1,
                    policy_kwargs=dict(log_std_init=log_std_init, net_arch=[64, 64]),
                    seed=seed, device="cpu", verbose=verbose)
    else:
        model = SAC("MlpPolicy", venv, learning_rate=3e-4, buffer_size=200_000,
                    learning_starts=5_000, batch_size=256, gamma=gamma, train_freq=1,
                    gradient_steps=1, policy_kwargs=dict(net_arch=[64, 64]), seed=seed,
                    device="cpu", verbose=verbose)
    model.learn(total_timesteps=steps)
    return model, venv, time.perf_counter() - t0


def evaluate_policy(model, vecnorm, seeds=HELD_OUT) -> dict:
    """Deterministic episodes of the policy on the gust ``seeds`` in an unscaled v1 env."""
    import gymnasium as gym

    env = gym.make("QuadAttitude-v1", action_mode="torque", **TASK)
    costs, terms, t_end = [], 0, []
    for s in seeds:
        obs, _ = env.reset(seed=0, options={"gust_seed": int(s)})
        ret, done = 0.0, False
        while not done:
            a, _ = model.predict(vecnorm.normalize_obs(obs[None]), deterministic=True)
            obs, r, term, trunc, info = env.step(a[0].astype(np.float32))
            ret += r
            done = term or trunc
        terms += int(term)
        costs.append(info["episode_cost"])
        t_end.append(info["t_end"])
        assert abs(ret + info["episode_cost"]) <= 1e-9 * max(1.0, info["episode_cost"])
    return {"costs": np.array(costs), "terminations": terms, "t_end": np.array(t_end)}


def _summary(name: str, res: dict) -> dict:
    c = res["costs"]
    return {"name": name, "terminations": int(res["terminations"]), "n": int(c.size),
            "itse_median": float(np.median(c)), "itse_mean": float(np.mean(c)),
            "itse_max": float(np.max(c))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.rl_demo", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algo", default="ppo", choices=["ppo", "sac"])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-envs", type=int, default=8)
    ap.add_argument("--tune-budget", type=int, default=600)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--n-steps", type=int, default=256, help="PPO rollout length per env")
    ap.add_argument("--log-std-init", type=float, default=-1.5)
    ap.add_argument("--no-curriculum", action="store_true")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--no-sde", action="store_true",
                    help="PPO: independent Gaussian exploration instead of gSDE")
    ap.add_argument("--reward-scale", type=float, default=REWARD_SCALE)
    ap.add_argument("--lr-decay", action="store_true", help="PPO: learning rate decays to 0")
    ap.add_argument("--save", default=None, help="path prefix to save the model and VecNormalize")
    ap.add_argument("--verbose", type=int, default=0)
    args = ap.parse_args(argv)
    if not 1 <= args.steps <= 200_000:
        raise SystemExit(f"--steps must be in [1, 200000] (the demo's budget), got {args.steps}")

    import torch

    import quad_att_env

    torch.set_num_threads(1)
    task = quad_att_env.make_task(TASK["task"], torque_limit=TASK["torque_limit"])
    rows = [_summary("Table 2 NFTSMC-LESO gains", gains_results(task.paper_gains()))]
    tuned, tuned_cost, tune_wall = tune(args.tune_budget, args.seed)
    rows.append(_summary(f"CMA-ES tuned gains ({args.tune_budget} evals, gust seed 0, "
                         f"{tune_wall:.0f} s)", gains_results(tuned)))
    model, vecnorm, wall = train(args.algo, args.steps, args.seed, args.n_envs, args.verbose,
                                args.gamma, args.n_steps, not args.no_curriculum,
                                args.log_std_init, args.lr, not args.no_sde,
                                args.reward_scale, args.lr_decay)
    vecnorm.training = False
    res = evaluate_policy(model, vecnorm)
    rows.append(_summary(f"{args.algo.upper()} torque policy ({args.steps} steps, {wall:.0f} s)",
                         res))
    if args.save:
        model.save(args.save + "_model")
        vecnorm.save(args.save + "_vecnormalize.pkl")
    print(f"held-out gust seeds {HELD_OUT[0]}..{HELD_OUT[-1]}; cost = ITSE (bounded rule, "
          f"C_max = {c_max(task):.1f})")
    print(f"{'controller':64s} {'lost':>5s} {'median':>9s} {'mean':>9s} {'max':>9s}")
    for r in rows:
        print(f"{r['name']:64s} {r['terminations']:2d}/{r['n']:2d} {r['itse_median']:9.4g} "
              f"{r['itse_mean']:9.4g} {r['itse_max']:9.4g}")
    print(json.dumps({"rows": rows, "train_wall_s": wall, "tuned_gains": tuned.tolist(),
                      "tuned_cost_seed0": tuned_cost}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
