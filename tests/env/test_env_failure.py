"""QuadAttitude-v0: loss-of-control termination, its bounded return; the earlier rank rule."""
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import quad_att_env  # noqa: F401  (registers the ids)
from quad_att_env import metrics as M
from quad_att_env.env import QuadAttitudeEnv
from quad_att_env.env.layout import OBS_E, OBS_EDOT, OBS_PER_CH

MODES = ("gains", "torque")
IXX = 0.094  # kg m^2, Table 1


def episode(env, policy, seed=0, options=None):
    obs, info = env.reset(seed=seed, options=options)
    rewards, infos, observations = [], [info], [obs]
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        assert env.observation_space.contains(obs) and np.isfinite(r)
        rewards.append(r)
        infos.append(info)
        observations.append(obs)
        if term or trunc:
            return np.array(rewards), term, trunc, infos, observations


def test_v0_is_the_one_id_and_has_the_bounded_rule():
    assert sorted(k for k in gym.registry if "QuadAttitude" in k) == ["QuadAttitude-v0"]
    spec = gym.spec("QuadAttitude-v0")
    assert spec.kwargs == {} and spec.max_episode_steps is None
    assert spec.vector_entry_point == "quad_att_env.env:QuadAttitudeVectorEnv"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make("QuadAttitude-v0")
        venv = gym.make_vec("QuadAttitude-v0", num_envs=2)
        old = gym.make("QuadAttitude-v0", failure="rank")  # the earlier rule, on request
    assert [str(w.message) for w in caught] == []
    assert env.unwrapped.task.config.failure == "bounded"
    assert venv.unwrapped.task.config.failure == "bounded"
    assert old.unwrapped.task.config.failure == "rank"


@pytest.mark.parametrize("mode", MODES)
def test_checkers_pass_without_warnings_limited(mode):
    sb3_env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make("QuadAttitude-v0", action_mode=mode, torque_limit="paper")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
        sb3_env_checker.check_env(env.unwrapped, warn=True)
    assert [str(w.message) for w in caught] == []


def test_observation_bounds_follow_the_loss_bounds():
    env = QuadAttitudeEnv(action_mode="torque")
    hi = env.observation_space.high
    for c in range(3):
        o = OBS_PER_CH * c
        assert hi[o + OBS_E] == np.float32(math.pi / 2 + 500.0 * 1e-3)  # E + Edot dt
        assert hi[o + OBS_EDOT] == np.float32(1000.0)  # 2 Edot
    v0 = QuadAttitudeEnv(action_mode="torque", failure="rank")
    assert v0.observation_space.high[OBS_E] == np.float32(101.0)  # 100 rad + r_b


def test_constant_torque_terminates_at_the_loss_step_with_the_bounded_return():
    """Pitch pushed by the full 1.88 N m against r = -1 rad: e = -1 - alpha t^2 / 2 (the zoh
    gust adds < 1 %); loss when |e| > pi/2, i.e. near t = sqrt(2 (pi/2 - 1) / alpha)."""
    env = QuadAttitudeEnv("paper-step", action_mode="torque", gust="none")
    lim = env.task.config.torque_limits()
    alpha = lim[1] / IXX
    a = np.array([0.0, 1.0, 0.0], np.float32)
    rewards, term, trunc, infos, obs = episode(env, lambda o: a)
    k_loss = math.ceil(math.sqrt(2 * (math.pi / 2 - 1.0) / alpha) / 1e-3)  # kernel steps
    last = infos[-1]
    assert term and not trunc and last["lost_control"] and not last["diverged"]
    assert last["t_end"] == pytest.approx(k_loss * 1e-3, rel=1e-12)
    assert len(rewards) == math.ceil(k_loss / 10)  # env steps of 10 ms
    # the state: just inside the bound at the previous step, past it at the last
    assert abs(obs[-2][OBS_PER_CH + OBS_E]) < math.pi / 2 < abs(obs[-1][OBS_PER_CH + OBS_E])
    # the return is minus the bounded cost, by hand from the accrued ITSE and t_loss
    T, t = 10.0, last["t_end"]
    itse = last["itse"]
    hand = itse.sum() + 3 * (math.pi / 2) ** 2 * (T ** 2 - t ** 2) / 2
    assert last["episode_cost"] == pytest.approx(hand, rel=1e-14)
    assert rewards.sum() == pytest.approx(-hand, rel=1e-14)
    # the terminating reward is the step's ITSE plus the whole tail
    assert rewards[-1] == pytest.approx(-(itse.sum() - infos[-2]["cost"])
                                        - 3 * (math.pi / 2) ** 2 * (T ** 2 - t ** 2) / 2,
                                        rel=1e-12)
    assert np.all(rewards[:-1] > -0.05)  # the 1 rad step alone: tiny ITSE increments


def test_constant_gains_return_is_minus_task_cost_when_control_is_lost():
    # Table 2's gains under the Table-1-derived limits lose yaw on gust seed 13 at 1.958 s
    env = QuadAttitudeEnv("paper-step", torque_limit="paper")
    task = env.task
    a = task.space.to_symmetric(task.paper_gains()).astype(np.float32)
    rewards, term, trunc, infos, _ = episode(env, lambda o: a, options={"gust_seed": 13})
    assert term and not trunc and infos[-1]["lost_control"] and len(rewards) == 196
    assert infos[-1]["t_end"] == pytest.approx(1.958)
    cost = task.evaluate(task.space.from_symmetric(a.astype(np.float64)), seeds=(13,))[0]
    assert 100 < cost < 370.2  # most of C_max = 370.1: the tail after 1.958 s
    assert rewards.sum() == pytest.approx(-cost, rel=1e-12)
    assert infos[-1]["episode_cost"] == pytest.approx(cost, rel=1e-14)
    # and the same env on a seed that keeps control returns minus the plain ITSE
    rewards, term, trunc, infos, _ = episode(env, lambda o: a, options={"gust_seed": 0})
    assert trunc and not term and not infos[-1]["lost_control"]
    gains = task.space.from_symmetric(a.astype(np.float64))
    assert rewards.sum() == pytest.approx(-task.evaluate(gains, seeds=(0,))[0], rel=1e-9)


def test_guard_returns_minus_c_max():
    env = QuadAttitudeEnv("paper-step")
    rewards, term, _, infos, _ = episode(env, lambda o: np.ones(12, np.float32),
                                         options={"gust_seed": 0})
    assert term and infos[-1]["diverged"] and not infos[-1]["lost_control"]
    c_max = 3 * (math.pi / 2) ** 2 * 10.0 ** 2 / 2
    assert rewards.sum() == pytest.approx(-c_max, rel=1e-14)


def test_rank_rule_keeps_the_earlier_numbers():
    # golden value of the earlier rule (before the loss rule; registered as v0 until
    # quad-att-env 0.1): full torque, gust seed of reset(seed=0); the return is now exact
    env = gym.make("QuadAttitude-v0", action_mode="torque", failure="rank")
    rewards, term, _, infos, _ = episode(env, lambda o: np.ones(3, np.float32))
    assert term and infos[-1]["t_end"] == pytest.approx(2.841)
    assert rewards.sum() == pytest.approx(-1715900000.0, rel=1e-15)
    assert sum(rewards.tolist()) == -infos[-1]["episode_cost"]
    assert infos[-1]["episode_cost"] == pytest.approx(M.PENALTY * (2 - 2.841 / 10), rel=1e-15)


@pytest.mark.rl
def test_sb3_ppo_runs_on_torque_with_normalisation():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    scale = 1.0 / 370.1  # the documented recipe: reward / C_max
    venv = make_vec_env(lambda: gym.wrappers.TransformReward(
        gym.make("QuadAttitude-v0", action_mode="torque", torque_limit="paper", horizon=0.5),
        lambda r: scale * r), n_envs=2, seed=0)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=False)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    assert np.all(np.isfinite(venv.obs_rms.mean)) and venv.obs_rms.mean.shape == (13,)


def test_unknown_failure_rule_is_a_value_error():
    with pytest.raises(ValueError, match=r"unknown failure rule 'strict'; allowed: "
                                         r"\['bounded', 'rank'\]"):
        gym.make("QuadAttitude-v0", failure="strict")
