"""Seeding: reset(seed) -> np_random -> gust seed; same seed same episode, bit for bit."""
import numpy as np
import pytest
from gymnasium.utils import seeding

from quad_att_env.env import SEED_HIGH, QuadAttitudeEnv


def rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [obs]
    rews = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
        rews.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rews), info


@pytest.mark.parametrize("mode", ["gains", "torque"])
def test_same_seed_same_rollout_bit_for_bit(mode):
    e1, e2 = QuadAttitudeEnv(action_mode=mode), QuadAttitudeEnv(action_mode=mode)
    rng = np.random.default_rng(3)
    acts = rng.uniform(-1, 1, (60,) + e1.action_space.shape).astype(np.float32)
    if mode == "torque":
        acts *= 0.05
    o1, r1, i1 = rollout(e1, 123, acts)
    o2, r2, i2 = rollout(e2, 123, acts)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    assert i1["gust_seed"] == i2["gust_seed"]
    # a second episode of the same env with the same seed repeats too
    o3, r3, _ = rollout(e1, 123, acts)
    np.testing.assert_array_equal(o1, o3)
    np.testing.assert_array_equal(r1, r3)


def test_different_seed_different_gust():
    e = QuadAttitudeEnv()
    a = np.zeros((30, 12), np.float32)
    o1, r1, i1 = rollout(e, 1, a)
    o2, r2, i2 = rollout(e, 2, a)
    assert i1["gust_seed"] != i2["gust_seed"]
    f1, f2 = o1[:, 2::4][:, :3], o2[:, 2::4][:, :3]  # LESO disturbance estimates
    assert not np.array_equal(f1, f2)
    assert not np.array_equal(r1, r2)


def test_gust_seed_is_drawn_from_np_random():
    e = QuadAttitudeEnv()
    _, info = e.reset(seed=42)
    rng, _ = seeding.np_random(42)
    assert info["gust_seed"] == int(rng.integers(0, SEED_HIGH))
    # the next unseeded reset continues the same stream
    _, info = e.reset()
    assert info["gust_seed"] == int(rng.integers(0, SEED_HIGH))


def test_options_do_not_shift_the_stream():
    e1, e2 = QuadAttitudeEnv(), QuadAttitudeEnv()
    e1.reset(seed=5)
    e2.reset(seed=5, options={"gust_seed": 9})
    assert e1.reset()[1]["gust_seed"] == e2.reset()[1]["gust_seed"]


def test_explicit_gust_seed_reproduces_the_drawn_one():
    e = QuadAttitudeEnv()
    a = np.full((25, 12), 0.2, np.float32)
    o1, r1, i1 = rollout(e, 77, a)
    e.reset(seed=0)
    obs, info = e.reset(options={"gust_seed": i1["gust_seed"]})
    rews = [e.step(x)[1] for x in a]
    np.testing.assert_array_equal(r1, rews)
