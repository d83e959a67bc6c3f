"""The SB3 adapter over the native vector env equals DummyVecEnv of single envs, bit for bit."""
import numpy as np
import pytest

from quad_att_env.env import QuadAttitudeEnv

pytestmark = pytest.mark.rl


def _dummy(n, **kw):
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv([lambda: QuadAttitudeEnv(**kw) for _ in range(n)])


def _adapter(n, **kw):
    from quad_att_env.env.sb3 import QuadAttitudeSB3VecEnv

    return QuadAttitudeSB3VecEnv(n, **kw)


def _assert_same_info(a: dict, b: dict, where: str):
    assert set(a) == set(b), where
    for k, v in a.items():
        w = b[k]
        if isinstance(v, dict):
            _assert_same_info(v, w, f"{where}[{k}]")
        elif isinstance(v, np.ndarray):
            assert isinstance(w, np.ndarray) and v.dtype == w.dtype, f"{where}[{k}]"
            np.testing.assert_array_equal(v, w, err_msg=f"{where}[{k}]")
        else:
            same = v == w or (v != v and w != w)  # NaN metrics of a diverged run
            assert type(v) is type(w) and same, f"{where}[{k}]: {v!r} != {w!r}"


# env 0 acts +1 throughout: full torque (residual: a weak base law + 2 x the limits, clamped)
# loses pitch control within 0.3 s, gains at their upper bounds diverge at once (terminations);
# the other envs act at random and reach the horizon (truncations); several autoresets each
WEAK = (100.0, 1.0, 1.0, 1.0) * 3  # w_o, beta, k1, k2 per channel: a law of ~0.1 N m
CASES = [dict(action_mode="residual", base_gains=WEAK, residual_scale=2.0, horizon=0.3),
         dict(action_mode="torque", horizon=0.3),
         dict(action_mode="gains", horizon=0.2)]


@pytest.mark.parametrize("kw", CASES, ids=[c["action_mode"] for c in CASES])
@pytest.mark.parametrize("seed", [0, 7, 123])
def test_adapter_equals_dummy_vec_env(kw, seed):
    n, steps = 5, 130
    fast, slow = _adapter(n, **kw), _dummy(n, **kw)
    fast.seed(seed)
    slow.seed(seed)
    np.testing.assert_array_equal(fast.reset(), slow.reset())
    assert fast.reset_infos == slow.reset_infos
    rng = np.random.default_rng(seed)
    dones_seen = {"term": 0, "trunc": 0}
    for t in range(steps):
        a = rng.uniform(-1, 1, (n,) + fast.action_space.shape).astype(np.float32)
        a[0] = 1.0
        o1, r1, d1, i1 = fast.step(a)
        o2, r2, d2, i2 = slow.step(a)
        np.testing.assert_array_equal(o1, o2, err_msg=f"obs, step {t}")
        assert r1.dtype == r2.dtype == np.float32 and d1.dtype == d2.dtype == bool
        np.testing.assert_array_equal(r1, r2, err_msg=f"rewards, step {t}")
        np.testing.assert_array_equal(d1, d2, err_msg=f"dones, step {t}")
        for i in range(n):
            _assert_same_info(i1[i], i2[i], f"step {t} env {i}")
            if d1[i]:
                assert i1[i]["terminal_observation"].shape == fast.observation_space.shape
                dones_seen["trunc" if i1[i]["TimeLimit.truncated"] else "term"] += 1
        assert fast.reset_infos == slow.reset_infos
    assert dones_seen["trunc"] >= n - 1 and dones_seen["term"] >= 2


def test_adapter_reset_options_and_seeds():
    fast = _adapter(3, action_mode="residual", horizon=0.1)
    fast.set_options({"gust_seed": 42})
    fast.reset()
    assert [d["gust_seed"] for d in fast.reset_infos] == [42, 42, 42]
    fast.set_options([{"scenario": 0}, {"scenario": 0}, {"scenario": 0}])
    fast.reset()
    assert [d["gust_seed"] for d in fast.reset_infos] == [0, 0, 0]
    fast.set_options([{"gust_seed": 1}, {}, {}])
    with pytest.raises(ValueError, match="same option keys"):
        fast.reset()
    assert fast.seed(5) == [5, 6, 7]
    assert fast.get_attr("render_mode") == [None] * 3
    assert fast.get_attr("action_mode", indices=[1]) == ["residual"]
    assert fast.env_is_wrapped(object) == [False] * 3
    with pytest.raises(NotImplementedError, match="vector_env"):
        fast.env_method("reset")
    with pytest.raises(ValueError, match="applies to all"):
        fast.set_attr("foo", 1, indices=[0])
    with pytest.raises(TypeError, match="SAME_STEP"):
        _adapter(2, autoreset_mode="NextStep")


def test_vec_monitor_and_vec_normalize_on_the_adapter():
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    kw = dict(action_mode="torque", horizon=0.3)
    fast = VecNormalize(VecMonitor(_adapter(2, **kw)), gamma=0.99)
    slow = VecNormalize(VecMonitor(_dummy(2, **kw)), gamma=0.99)
    for v in (fast, slow):
        v.seed(3)
    np.testing.assert_array_equal(fast.reset(), slow.reset())
    episodes = []
    rng = np.random.default_rng(0)
    for _ in range(70):
        a = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        o1, r1, d1, i1 = fast.step(a)
        o2, r2, d2, i2 = slow.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)  # normalised rewards
        for x, y in zip(i1, i2, strict=True):
            np.testing.assert_array_equal(x.get("terminal_observation", 0),
                                          y.get("terminal_observation", 0))
            if "episode" in x:
                assert (x["episode"]["r"], x["episode"]["l"]) == (y["episode"]["r"],
                                                                  y["episode"]["l"])
                assert x["episode"]["r"] == pytest.approx(-x["episode_cost"], rel=1e-5)
                episodes.append(x["episode"]["l"])
    assert len(episodes) >= 2 and all(0 < n <= 30 for n in episodes)


def test_ppo_learns_the_same_through_the_adapter_and_dummy_vec_env():
    """Same seed, same envs: PPO's rollouts and updated weights are identical."""
    import torch
    from stable_baselines3 import PPO

    kw = dict(action_mode="residual", torque_limit="paper", horizon=0.5)
    params = []
    for venv in (_adapter(4, **kw), _dummy(4, **kw)):
        model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=2, seed=3,
                    device="cpu")
        model.learn(total_timesteps=256)
        params.append((model.rollout_buffer.observations.copy(),
                       model.rollout_buffer.rewards.copy(),
                       torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach()))
    for x, y in zip(*params, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
