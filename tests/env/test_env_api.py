"""API of QuadAttitude-v0: registration, checkers without warnings, arguments, errors, render."""
import os
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import quad_att_env
from quad_att_env import make_task
from quad_att_env.env import OBS_DIM, OBS_NAMES, QuadAttitudeEnv
from quad_att_env.env.layout import RESIDUAL_OBS_DIM, RESIDUAL_OBS_NAMES

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MODES = ("gains", "torque", "residual")


def test_registration_spec():
    spec = gym.spec("QuadAttitude-v0")
    assert spec.entry_point == "quad_att_env.env:QuadAttitudeEnv"
    assert spec.vector_entry_point == "quad_att_env.env:QuadAttitudeVectorEnv"
    # no fixed time limit at registration: the env truncates at its own horizon
    assert spec.max_episode_steps is None
    env = gym.make("QuadAttitude-v0")
    assert env.spec.max_episode_steps == env.unwrapped.max_episode_steps == 1000
    assert env.unwrapped.task.config.horizon / env.unwrapped.control_period == pytest.approx(1000)


@pytest.mark.parametrize("kw,steps", [(dict(horizon=20.0), 2000),
                                      (dict(horizon=2.0, control_period=0.02), 100),
                                      (dict(horizon=0.105, dt=5e-3, control_period=0.01), 11)])
def test_time_limit_follows_the_horizon(kw, steps):
    env = gym.make("QuadAttitude-v0", **kw)
    assert env.spec.max_episode_steps == env.unwrapped.max_episode_steps == steps
    env.reset(seed=0)
    a = env.unwrapped.task.space.to_symmetric(env.unwrapped.task.paper_gains()).astype(np.float32)
    n = 0
    while True:
        *_, term, trunc, info = env.step(a)
        n += 1
        if term or trunc:
            break
    assert (n, term, trunc) == (steps, False, True)
    assert info["t"] == pytest.approx(kw["horizon"])
    assert info["t_end"] == pytest.approx(kw["horizon"])
    # an explicit time limit still wins, and the outer spec says so
    short = gym.make("QuadAttitude-v0", max_episode_steps=7, **kw)
    assert short.spec.max_episode_steps == 7


@pytest.mark.rl
def test_sb3_checker_silent_with_a_long_horizon():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("QuadAttitude-v0", horizon=20.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env, warn=True)
    assert [str(w.message) for w in caught] == []


def test_make_with_module_prefix_without_import():
    code = ("import sys, gymnasium as gym\n"
            "assert 'quad_att_env' not in sys.modules\n"
            "env = gym.make('quad_att_env:QuadAttitude-v0')\n"
            "obs, _ = env.reset(seed=0)\n"
            "assert obs.shape == (13,)\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("mode", MODES)
def test_gymnasium_checker_passes_without_warnings(mode):
    env = gym.make("QuadAttitude-v0", action_mode=mode)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


@pytest.mark.rl
@pytest.mark.parametrize("mode", MODES)
def test_sb3_checker_passes_without_warnings(mode):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("QuadAttitude-v0", action_mode=mode)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env.unwrapped, warn=True)
    assert [str(w.message) for w in caught] == []


FRESH_MAKE = """
import gymnasium as gym
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import quad_att_env

for mode in ("gains", "torque", "residual"):
    env = gym.make("QuadAttitude-v0", action_mode=mode)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    check_env(env.unwrapped)
    sb3_check_env(env.unwrapped, warn=True)
print("ok")
"""


@pytest.mark.rl
def test_fresh_interpreter_with_warnings_as_errors():
    """``python -W error``: importing the package, gym.make in every action mode, a step and
    both env checkers raise no warning (import-time ones included) and print nothing."""
    r = subprocess.run([sys.executable, "-W", "error", "-c", FRESH_MAKE], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert (r.returncode, r.stdout, r.stderr) == (0, "ok\n", "")


@pytest.mark.parametrize("mode", MODES)
def test_gym_make_is_silent_in_every_mode(mode, capsys):
    """No warning (Gymnasium's 'out of date' notice included) and no logger output from
    make, the passive checker's reset/step, the vector env and both env checkers."""
    import gymnasium.logger

    assert gymnasium.logger.min_level <= gymnasium.logger.WARN  # warnings would be shown
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make("QuadAttitude-v0", action_mode=mode)
        env.reset(seed=0)
        env.step(env.action_space.sample())
        venv = gym.make_vec("QuadAttitude-v0", num_envs=2, action_mode=mode)
        venv.reset(seed=0)
        venv.step(venv.action_space.sample())
        gym_check_env(gym.make("QuadAttitude-v0", action_mode=mode).unwrapped)
    assert [str(w.message) for w in caught] == []
    out = capsys.readouterr()
    assert (out.out, out.err) == ("", "")


def test_gym_make_env_steps_without_warnings():
    env = gym.make("QuadAttitude-v0")  # with the PassiveEnvChecker wrapper
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env.reset(seed=0)
        for _ in range(3):
            env.step(env.action_space.sample())
        env.close()
    assert [str(w.message) for w in caught] == []


def test_checker_with_rgb_render_mode_without_warnings():
    env = gym.make("QuadAttitude-v0", render_mode="rgb_array", horizon=0.2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("mode", MODES)
def test_spaces(mode):
    env = QuadAttitudeEnv(action_mode=mode)
    assert env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert env.action_space.shape == ((12,) if mode == "gains" else (3,))
    if mode == "residual":  # the base law's torque over the limit, after the 13 of every mode
        assert env.observation_space.shape == (RESIDUAL_OBS_DIM,) == (len(RESIDUAL_OBS_NAMES),)
        assert RESIDUAL_OBS_NAMES[:OBS_DIM] == OBS_NAMES
    else:
        assert env.observation_space.shape == (OBS_DIM,) == (len(OBS_NAMES),)
    assert env.observation_space.dtype == np.float32
    assert np.all(np.isfinite(env.observation_space.low))
    assert np.all(np.isfinite(env.observation_space.high))


def test_initial_observation_matches_table():
    env = QuadAttitudeEnv("paper-step")
    obs, info = env.reset(seed=0)
    # e = r - angle = r, e_dot = 0 - 0, f_hat = 0, r = (1, -1, 0.5), t / T = 0
    expected = np.array([1, 0, 0, 1, -1, 0, 0, -1, 0.5, 0, 0, 0.5, 0], dtype=np.float32)
    np.testing.assert_array_equal(obs, expected)
    obs, *_ = env.step(np.zeros(12, np.float32))
    assert obs[12] == pytest.approx(0.001)  # one 10 ms step of 10 s
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)


def test_info_dicts_are_fresh_objects():
    env = QuadAttitudeEnv()
    _, info0 = env.reset(seed=1)
    _, _, _, _, info1 = env.step(np.zeros(12, np.float32))
    _, _, _, _, info2 = env.step(np.zeros(12, np.float32))
    assert info0 is not info1 and info1 is not info2
    assert info1["itse"] is not info2["itse"]
    assert info2["itse"].shape == (3,) and np.all(info2["itse"] >= info1["itse"])
    assert info2["t"] == pytest.approx(0.02)


def test_constructor_arguments():
    env = QuadAttitudeEnv("paper-cosine", control_period=0.02, horizon=2.0, gust="filtered",
                          amplitude=3.0)
    assert env.task.name == "paper-cosine"
    assert env.task.config.gust == "filtered" and env.task.config.amplitude == 3.0
    assert env.max_episode_steps == 100
    task = make_task("paper-step", horizon=1.0)
    env = QuadAttitudeEnv(task)
    assert env.task is task and env.max_episode_steps == 100
    env = QuadAttitudeEnv(task, amplitude=0.0)  # overrides rebuild the given Task
    assert env.task.config.amplitude == 0.0 and env.task.config.horizon == 1.0
    # a horizon that is not a whole number of periods: the last period is shorter
    env = QuadAttitudeEnv(horizon=0.105)
    assert env.max_episode_steps == 11
    env.reset(seed=0)
    for _ in range(11):
        *_, term, trunc, info = env.step(np.zeros(12, np.float32))
    assert trunc and not term and info["t"] == pytest.approx(0.105)


def test_torque_mode_gets_paper_limits_when_unlimited():
    env = QuadAttitudeEnv(action_mode="torque")
    lim = quad_att_env.PAPER_PARAMS.paper_torque_limit
    np.testing.assert_array_equal(env.task.config.torque_limits(), lim)
    np.testing.assert_array_equal(env.task.simulator.cfg[7:10], lim)  # the kernel clips at them
    env = QuadAttitudeEnv(action_mode="torque", torque_limit=0.5)
    np.testing.assert_array_equal(env.task.config.torque_limits(), [0.5, 0.5, 0.5])
    env = QuadAttitudeEnv(action_mode="torque", leso_gains=300.0)
    np.testing.assert_array_equal(env._s.g0.reshape(3, 4)[:, 0], 300.0)
    # the gains-mode task keeps the task as printed (no limits)
    assert np.all(np.isinf(QuadAttitudeEnv().task.config.torque_limits()))


@pytest.mark.parametrize("kwargs, err, match", [
    (dict(control_period=0.0105), ValueError, "whole multiple"),
    (dict(control_period=0.0), ValueError, "control_period"),
    (dict(control_period=float("nan")), ValueError, "control_period"),
    (dict(action_mode="rates"), ValueError, "action_mode"),
    (dict(task="paper-sine"), ValueError, "unknown task"),
    (dict(task=3), ValueError, "task must be"),
    (dict(wind=3), TypeError, "wind"),
    (dict(render_mode="human"), ValueError, "render_mode"),
    (dict(leso_gains=100.0), ValueError, "torque"),
    (dict(action_mode="torque", leso_gains=5.0), ValueError, "leso_gains"),
    (dict(amplitude=-1.0), ValueError, "amplitude"),
])
def test_bad_constructor_arguments(kwargs, err, match):
    with pytest.raises(err, match=match):
        QuadAttitudeEnv(**kwargs)


def test_gym_make_unknown_kwarg_is_type_error():
    with pytest.raises(TypeError, match="wind"):
        gym.make("QuadAttitude-v0", wind=3)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("bad, shown", [(np.nan, "nan"), (np.inf, "inf"), (-np.inf, "-inf"),
                                        (1.5, "1.5"), (-1.0001, "-1.0001")])
def test_bad_actions_raise_value_error(mode, bad, shown):
    env = QuadAttitudeEnv(action_mode=mode)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, np.float64)
    a[1] = bad
    with pytest.raises(ValueError, match=r"action\[1\] = " + shown.replace(".", r"\.")
                       + r".*\[-1, 1\]"):
        env.step(a)
    # nothing was simulated: a valid action still works from t = 0
    obs, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
    assert obs[12] == pytest.approx(0.001)


def test_wrong_action_shape_and_order():
    env = QuadAttitudeEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(12))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    env = QuadAttitudeEnv(horizon=0.01)
    env.reset(seed=0)
    *_, trunc, _ = env.step(np.zeros(12))
    assert trunc
    with pytest.raises(RuntimeError, match="ended"):
        env.step(np.zeros(12))


def test_reset_options():
    task = make_task("paper-step", seeds=(11, 22, 33))
    env = QuadAttitudeEnv(task)
    assert env.reset(seed=0, options={"scenario": 2})[1]["gust_seed"] == 33
    assert env.reset(options={"gust_seed": 7})[1]["gust_seed"] == 7
    for bad in ({"scenario": 3}, {"scenario": -1}, {"scenario": 1.0}, {"gust_seed": -2},
                {"scenario": 0, "gust_seed": 1}, {"wind": 1}):
        with pytest.raises(ValueError):
            env.reset(options=bad)


def test_render_rgb_array_and_no_history_without_render_mode():
    env = QuadAttitudeEnv(render_mode="rgb_array", horizon=0.5)
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.zeros(12, np.float32))
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    assert img.shape[0] > 100 and img.shape[1] > 100 and img.std() > 0
    assert len(env._history) == 21
    env = QuadAttitudeEnv()
    env.reset(seed=0)
    env.step(env.action_space.sample())
    assert env._history == []
