"""Agents: a short SB3 PPO run per action mode, an external policy loop, benchmark rows."""
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import quad_att_env  # noqa: F401  (registers QuadAttitude-v0)


@pytest.mark.rl
@pytest.mark.parametrize("mode", ["gains", "torque"])
def test_sb3_ppo_trains(mode):
    from stable_baselines3 import PPO

    env = gym.make("QuadAttitude-v0", action_mode=mode)  # defaults: 1000-step episodes
    model = PPO("MlpPolicy", env, n_steps=256, batch_size=64, n_epochs=2, seed=0, device="cpu",
                verbose=0)
    model.learn(total_timesteps=2048)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)
    obs, r, *_ = env.step(action)
    assert np.isfinite(r)


@pytest.mark.rl
def test_sb3_ppo_with_sb3_vec_env():
    """SB3 batches Gymnasium single envs in its own VecEnv (it does not take gymnasium.vector)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("QuadAttitude-v0", n_envs=2, seed=0,
                        env_kwargs=dict(horizon=0.5))
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=1, seed=0,
                device="cpu")
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512
    actions, _ = model.predict(venv.reset(), deterministic=True)
    assert actions.shape == (2, 12) and np.all(np.abs(actions) <= 1.0)


def test_external_agent_loop():
    env = gym.make("QuadAttitude-v0", task="paper-cosine", horizon=2.0)
    task = env.unwrapped.task
    tuned = task.space.to_symmetric(task.paper_gains()).astype(np.float32)

    def policy(obs):  # gain scheduling: the paper's tuning, softer observer after 1 s
        a = tuned.copy()
        if obs[12] > 0.5:
            a[0::4] -= 0.1
        return a

    obs, info = env.reset(seed=0)
    ret, done = 0.0, False
    while not done:
        obs, r, term, trunc, info = env.step(policy(obs))
        ret += r
        done = term or trunc
    assert trunc and not term
    assert ret == pytest.approx(-info["episode_cost"], rel=1e-12)


def test_bench_rows_shape():
    from experiments.bench.env import env_rows

    rows = env_rows(repeats=1, steps=500, num_envs=4, horizon=0.2, memory_sizes=(64,))
    assert [r["unit"] for r in rows] == ["steps/s"] + ["s/env step"] * 3 + ["MB"]
    assert "CartPole-v1" in rows[0]["name"] and "4 envs" in rows[1]["name"]
    assert "4 envs, options" in rows[2]["name"] and "gust='dryden'" in rows[2]["name"]
    assert "every action value changing" in rows[3]["name"] and rows[3]["target"] is None
    assert rows[3]["ratio"] == pytest.approx(rows[3]["value"] / rows[3]["baseline"])
    mem = rows[4]
    assert "64 envs" in mem["name"] and mem["target"] is None
    # the earlier layout: 64 tables of 10000 x 3 x 3 float64 (44 MiB); the nodes: 64 x 2.4 kB
    assert mem["baseline"] == pytest.approx(64 * 10000 * 72 / 2**20, rel=0.1)
    assert mem["value"] < mem["baseline"] / 5
    for r in rows[:3]:
        assert set(r) == {"name", "value", "unit", "baseline", "ratio", "target", "ok"}
        assert r["ok"] == (r["ratio"] >= r["target"] if r["unit"] == "steps/s"
                           else r["ratio"] <= r["target"])
        assert r["value"] > 0 and r["baseline"] > 0
        assert r["ratio"] > 0  # one repeat: the paired ratio is value / baseline
        assert r["ratio"] == pytest.approx(r["value"] / r["baseline"])


@pytest.mark.rl
@pytest.mark.parametrize("relative", [False, True])
def test_base_advantage_returns_base_cost_minus_policy_cost(relative):
    """The demo's reward relative to the base on the same gust: a zero action returns 0, any
    policy returns base cost - its cost (lost episodes included: a weak base law, pushed);
    ``relative``: that divided by the base's cost of the episode."""
    from experiments.rl_demo import base_advantage, base_cost_curves
    from quad_att_env.env.sb3 import QuadAttitudeSB3VecEnv

    weak = (100.0, 1.0, 1.0, 1.0) * 3
    kw = dict(torque_limit="paper", base_gains=weak)
    venv = base_advantage(QuadAttitudeSB3VecEnv(3, action_mode="residual", residual_scale=2.0,
                                                max_episode_steps=40, **kw),
                          relative=relative, **kw)
    venv.seed(1)
    venv.reset()
    rng = np.random.default_rng(0)
    ret, n_term, n_ep = np.zeros(3), 0, 0
    for t in range(130):
        a = np.zeros((3, 3), np.float32) if t < 40 else rng.uniform(-1, 1, (3, 3))
        a[2] = 1.0 if t >= 40 else 0.0  # env 2 pushes: loses control
        _, r, done, infos = venv.step(a.astype(np.float32))
        ret += r
        for i in np.flatnonzero(done):
            c_base = base_cost_curves([infos[i]["gust_seed"]], 40, **kw)[0, -1]
            want = (c_base - infos[i]["episode_cost"]) / (c_base if relative else 1.0)
            if t < 40:
                assert abs(ret[i]) < 1e-6  # float32 rewards of a zero action: 0 each
            assert ret[i] == pytest.approx(want, rel=1e-5, abs=1e-6)
            n_term += not infos[i]["TimeLimit.truncated"]
            n_ep += 1
            ret[i] = 0.0
    assert n_ep >= 6 and n_term >= 1


@pytest.mark.rl
def test_rl_demo_runs_end_to_end():
    from experiments.rl_demo import RESIDUAL, TORQUE, format_table, run

    res = replace(RESIDUAL, steps=256, n_envs=4, n_steps=32, batch_size=64)
    tq = replace(TORQUE, steps=256, n_envs=2, n_steps=64)
    out = run("both", res, tq, seeds=(1000, 1001, 1002))
    names = [r["name"] for r in out["rows"]]
    assert len(names) == 4 and names[0].startswith("base") and "torque" in names[3]
    base, table2 = out["rows"][:2]
    assert base["lost"] == 0 and base["wilcoxon_p"] is None
    assert table2["itse_median"] > 10 * base["itse_median"] and table2["wilcoxon_p"] < 1
    assert set(out["train_wall_s"]) == {"residual", "torque"}
    assert "Wilcoxon" in format_table(out)
