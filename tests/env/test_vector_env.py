"""The native vector env equals N single envs step for step, across autoresets."""
import warnings

import gymnasium as gym
import numba
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from quad_att_env.env import QuadAttitudeEnv, QuadAttitudeVectorEnv
from quad_att_env.env.vector import ENV_CHUNKS
from quad_att_env.kernel import LANES_MIN
from quad_att_env.sim import n_chunks


def test_make_vec_uses_the_native_vector_env():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        venv = gym.make_vec("QuadAttitude-v0", num_envs=4,
                            vectorization_mode="vector_entry_point")
    assert [str(w.message) for w in caught] == []
    assert isinstance(venv.unwrapped, QuadAttitudeVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.num_envs == 4 and venv.max_episode_steps == 1000
    assert venv.observation_space.shape == (4, 13) and venv.action_space.shape == (4, 12)
    obs, infos = venv.reset(seed=0)
    assert obs.shape == (4, 13) and obs.dtype == np.float32
    obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
    assert rew.shape == (4,) and term.dtype == bool and infos["itse"].shape == (4, 3)
    assert venv.observation_space.contains(obs)


def single_envs_like_vector(n, seed, actions, **kw):
    """N single envs with NEXT_STEP autoreset applied by hand (seed + i for env i)."""
    envs = [QuadAttitudeEnv(**kw) for _ in range(n)]
    obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(envs)]
    ended = [False] * n
    out = []
    for a in actions:
        row = []
        for i, e in enumerate(envs):
            if ended[i]:
                o, r, te, tr = e.reset()[0], 0.0, False, False
            else:
                o, r, te, tr, _ = e.step(a[i])
            ended[i] = te or tr
            row.append((o, r, te, tr))
        out.append(row)
    return np.array(obs), out


def assert_step_is(ref_t, t, obs, rew, term, trunc):
    """The vector env's step t equals the single envs' ``ref_t`` (obs, reward, flags), bit
    for bit."""
    for got, want in zip((obs, rew, term, trunc), (np.array(x) for x in zip(*ref_t)),
                         strict=True):
        np.testing.assert_array_equal(got, want, err_msg=f"step {t}")


def vector_against_single_envs(n, seed, actions, **kw):
    """A vector env of n envs reset with ``seed`` and stepped with ``actions``, each step
    held against n single envs (:func:`single_envs_like_vector`) bit for bit; returns (the
    env, the terminations, the truncations)."""
    obs0, ref = single_envs_like_vector(n, seed, actions, **kw)
    venv = QuadAttitudeVectorEnv(num_envs=n, **kw)
    obs, _ = venv.reset(seed=seed)
    np.testing.assert_array_equal(obs, obs0)
    n_term = n_trunc = 0
    for t, a in enumerate(actions):
        obs, rew, term, trunc, _ = venv.step(a)
        assert_step_is(ref[t], t, obs, rew, term, trunc)
        n_term += term.sum()
        n_trunc += trunc.sum()
    return venv, n_term, n_trunc


@pytest.mark.parametrize("extra", [{}, dict(sensor_noise=1e-4, gust="sine"), dict(gust="dryden"),
                                   dict(randomize=(0.1, 0.05), gust="sine")],
                         ids=["nominal", "noise-unseeded-gust", "dryden",
                              "randomize-unseeded-gust"])
@pytest.mark.parametrize("mode", ["gains", "torque"])
def test_vector_equals_single_envs_across_autoreset(mode, extra):
    """Also with the sensor noise on and a gust law without a seed: the envs' own noise rows
    (docs/model.md #30); the dryden law (#31); a randomized plant and an unseeded gust: the
    envs' own plant rows (#32)."""
    n, seed, steps = 4, 10, 75
    kw = dict(action_mode=mode, horizon=0.3, **extra)  # 30 steps per episode: two autoresets
    rng = np.random.default_rng(1)
    shape = (12,) if mode == "gains" else (3,)
    actions = rng.uniform(-1, 1, (steps, n) + shape).astype(np.float32)
    if mode == "gains":
        actions[:, 0] = 1.0  # env 0 diverges at once, every episode: terminations + autoresets
    else:
        actions[:, 1:] *= 0.1
        actions[:, 0] = 1.0  # full torque: pitch (r = -1) loses control at ~0.24 s
    _, n_term, n_trunc = vector_against_single_envs(n, seed, actions, **kw)
    assert n_trunc >= 2 * (n - 1)
    assert n_term >= (10 if mode == "gains" else 2)


def test_many_envs_in_chunks_and_lanes_equal_single_envs():
    """300 envs: each step's job on each thread takes chunks of 75 envs in turn (4 chunks on
    2 threads, ENV_CHUNKS), each advanced in lanes; some envs diverge at once, the rest end
    together at the horizon and autoreset. Every step equals 300 single envs, bit for bit."""
    n, seed, steps = 300, 7, 40
    kw = dict(horizon=0.3)  # 30 steps per episode
    rng = np.random.default_rng(2)
    actions = np.repeat(rng.uniform(-0.3, 0.3, (steps // 4, n, 12)), 4, axis=0)
    actions[:, ::7, 5] = rng.uniform(-1, 1, (steps, len(range(0, n, 7))))  # changing
    actions[:, [0, 150, 299]] = 1.0  # these diverge at once, every episode
    actions = actions.astype(np.float32)
    venv, n_term, n_trunc = vector_against_single_envs(n, seed, actions, **kw)
    nt = numba.get_num_threads()  # 2 threads: 4 chunks of 75 envs
    cuts = venv._cuts[nt]
    assert len(cuts) - 1 == n_chunks(n, nt, ENV_CHUNKS) >= 2
    assert np.diff(cuts).min() >= LANES_MIN
    assert n_trunc == n - 3 and n_term >= 3 * 10


@pytest.mark.parametrize("parallel", [False, True])
def test_held_gains_are_the_gains_of_the_held_actions(parallel):
    """The vector env maps only the action values that changed since an env's gains were last
    written (write_gains_held): held for a few steps, changed, -0.0 for 0.0, across resets
    (autoresets and reset() calls), it equals N single envs step for step, and its gains
    are those write_actions would write."""
    n, seed, steps = 5, 3, 70
    kw = dict(horizon=0.2)  # 20 steps per episode: autoresets
    rng = np.random.default_rng(4)
    actions = np.repeat(rng.uniform(-1, 1, (steps // 7, n, 12)), 7, axis=0).astype(np.float32)
    actions[:, :, 5] = rng.uniform(-1, 1, (steps, n))  # one component changes every step
    actions[1::2, 2, 3] = 0.0
    actions[0::2, 2, 3] = -0.0
    actions[:, 0, 0] = 1.0  # env 0 diverges at once, every episode
    obs0, ref = single_envs_like_vector(n, seed, actions, **kw)
    venv = QuadAttitudeVectorEnv(num_envs=n, parallel=parallel, **kw)
    obs, _ = venv.reset(seed=seed)
    np.testing.assert_array_equal(obs, obs0)
    s = venv._s
    for t, a in enumerate(actions):
        obs, rew, term, trunc, _ = venv.step(a)
        assert_step_is(ref[t], t, obs, rew, term, trunc)
        fresh = venv._st.gains.copy()
        run = np.flatnonzero(~np.isnan(venv._held[:, 0]))
        s.apply_actions(venv._st, a[run].astype(np.float64), run)
        np.testing.assert_array_equal(venv._st.gains, fresh, err_msg=f"step {t}")
    venv.reset(seed=seed)  # gains back to their initial values: nothing held
    assert np.isnan(venv._held).all()
    np.testing.assert_array_equal(venv._st.gains, np.repeat(s.g0_kernel[None], n, axis=0))


def test_vector_constant_gains_return_equals_task_cost():
    n = 3
    venv = QuadAttitudeVectorEnv(num_envs=n, task="paper-cosine", horizon=2.0)
    task = venv.task
    rng = np.random.default_rng(0)
    centre = task.space.to_symmetric(task.paper_gains())
    a = np.clip(centre + rng.uniform(-0.2, 0.2, (n, 12)), -1, 1).astype(np.float32)
    _, infos = venv.reset(seed=5)
    seeds = infos["gust_seed"]
    ret = np.zeros(n)
    for _ in range(venv.max_episode_steps):
        _, r, term, trunc, infos = venv.step(a)
        ret += r
    assert np.all(trunc) and not np.any(term)
    assert np.all(infos["_metrics"]) and np.all(infos["_episode_cost"])
    cost = [task.evaluate(task.space.from_symmetric(a[i].astype(float)), seeds=(int(seeds[i]),))[0]
            for i in range(n)]
    np.testing.assert_allclose(ret, -np.array(cost), rtol=1e-9)
    np.testing.assert_allclose(infos["episode_cost"], cost, rtol=1e-12)
    np.testing.assert_allclose(infos["metrics"]["roll"]["itse"], cost, rtol=1e-12)
    # the next step resets every env: rewards 0, new gust seeds drawn, flags cleared
    obs, r, term, trunc, infos = venv.step(a)
    assert np.all(r == 0) and not term.any() and not trunc.any()
    assert np.all(infos["_gust_seed"]) and np.all(obs[:, 12] == 0)
    assert np.all(infos["t"] == 0) and np.all(infos["itse"] == 0) and "_metrics" not in infos


def test_vector_seeding():
    v1 = QuadAttitudeVectorEnv(num_envs=3, horizon=0.2)
    v2 = QuadAttitudeVectorEnv(num_envs=3, horizon=0.2)
    _, i1 = v1.reset(seed=7)
    _, i2 = v2.reset(seed=[7, 8, 9])
    np.testing.assert_array_equal(i1["gust_seed"], i2["gust_seed"])
    assert len(set(i1["gust_seed"].tolist())) == 3
    _, i3 = v1.reset(seed=8)
    assert i3["gust_seed"][0] == i1["gust_seed"][1]
    _, i4 = v1.reset(options={"scenario": 0})
    assert np.all(i4["gust_seed"] == v1.task.seeds[0])
    _, i5 = v1.reset(options={"gust_seed": [1, 2, 3]})
    np.testing.assert_array_equal(i5["gust_seed"], [1, 2, 3])
    with pytest.raises(ValueError):
        v1.reset(seed=[1, 2])
    with pytest.raises(ValueError):
        v1.reset(options={"gust_seed": [1, 2]})


def test_vector_truncates_at_max_episode_steps():
    venv = QuadAttitudeVectorEnv(num_envs=2, max_episode_steps=5)
    venv.reset(seed=0)
    for _ in range(5):
        _, _, term, trunc, infos = venv.step(np.zeros((2, 12), np.float32))
    assert np.all(trunc) and not np.any(term) and np.all(infos["_metrics"])
    obs, r, *_ = venv.step(np.zeros((2, 12), np.float32))
    assert np.all(obs[:, 12] == 0) and np.all(r == 0)


def test_vector_bad_actions():
    venv = QuadAttitudeVectorEnv(num_envs=2)
    with pytest.raises(RuntimeError):
        venv.step(np.zeros((2, 12)))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 12)))
    a = np.zeros((2, 12))
    a[1, 4] = np.nan
    with pytest.raises(ValueError, match=r"action\[1, 4\] \(env 1\) = nan.*\[-1, 1\]"):
        venv.step(a)
    with pytest.raises(ValueError, match="num_envs"):
        QuadAttitudeVectorEnv(num_envs=0)
    with pytest.raises(TypeError):
        QuadAttitudeVectorEnv(num_envs=2, wind=1)


@pytest.mark.parametrize("mode", ["torque", "residual"])
def test_same_step_autoreset_equals_sync_vector_env(mode):
    """SAME_STEP: the reset observation comes back at once; final_obs / final_info hold the
    last ones, exactly as Gymnasium's SyncVectorEnv(autoreset_mode=SAME_STEP) reports them."""
    n, kw = 3, dict(action_mode=mode, horizon=0.3)
    if mode == "residual":  # a weak base law, so that env 0's +1 push loses control
        kw.update(base_gains=(100.0, 1.0, 1.0, 1.0) * 3, residual_scale=2.0)
    fast = QuadAttitudeVectorEnv(num_envs=n, autoreset_mode="SameStep", **kw)
    assert fast.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    slow = gym.vector.SyncVectorEnv([lambda: QuadAttitudeEnv(**kw) for _ in range(n)],
                                    autoreset_mode=AutoresetMode.SAME_STEP)
    np.testing.assert_array_equal(fast.reset(seed=3)[0], slow.reset(seed=3)[0])
    rng = np.random.default_rng(2)
    ended = 0
    for t in range(80):
        a = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        a[0] = 1.0
        o1, r1, te1, tr1, i1 = fast.step(a)
        o2, r2, te2, tr2, i2 = slow.step(a)
        for x, y in ((o1, o2), (r1, r2), (te1, te2), (tr1, tr2)):
            np.testing.assert_array_equal(x, y, err_msg=f"step {t}")
        done = te1 | tr1
        if not done.any():
            assert "final_obs" not in i1
            continue
        ended += done.sum()
        np.testing.assert_array_equal(i1["_final_obs"], i2["_final_obs"])
        for i in np.flatnonzero(done):
            np.testing.assert_array_equal(i1["final_obs"][i], i2["final_obs"][i])
            f1, f2 = i1["final_info"], i2["final_info"]
            for k in ("t", "cost", "episode_cost", "t_end", "lost_control", "diverged",
                      "gust_seed"):
                assert f1[k][i] == f2[k][i] and f1[f"_{k}"][i], (t, i, k)
            np.testing.assert_array_equal(f1["itse"][i], f2["itse"][i])
            assert i1["gust_seed"][i] == i2["gust_seed"][i] and i1["t"][i] == 0.0
        assert not i1["_itse"][done].any()
    assert ended >= n + 2


def test_bad_autoreset_mode_and_parallel():
    with pytest.raises(ValueError, match="autoreset_mode"):
        QuadAttitudeVectorEnv(num_envs=2, autoreset_mode=AutoresetMode.DISABLED)
    with pytest.raises(ValueError, match="autoreset_mode"):
        QuadAttitudeVectorEnv(num_envs=2, autoreset_mode="later")
    with pytest.raises(ValueError, match="parallel"):
        QuadAttitudeVectorEnv(num_envs=2, parallel="yes")


def test_parallel_and_serial_kernels_agree():
    a = np.random.default_rng(0).uniform(-1, 1, (20, 12)).astype(np.float32)
    out = []
    for p in (True, False):
        venv = QuadAttitudeVectorEnv(num_envs=20, horizon=0.2, parallel=p)
        venv.reset(seed=5)
        out.append([venv.step(a)[:2] for _ in range(5)])
    for (o1, r1), (o2, r2) in zip(*out, strict=True):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)


@pytest.mark.parametrize("mode", ["gains", "torque"])
def test_actions_of_any_dtype_and_layout_give_the_same_steps(mode):
    """float32 actions go to the compiled step as they are, float64 too; other dtypes,
    lists and non-contiguous arrays are converted to float64 first. The float32 values
    convert exactly, so all of them step the envs alike, to the last bit (across autoresets),
    and a bad float32 value is reported as the float64 path reports it."""
    n, steps = 3, 40
    kw = dict(action_mode=mode, horizon=0.2)  # 20 steps per episode: an autoreset
    d = 12 if mode == "gains" else 3
    a32 = np.random.default_rng(5).uniform(-1, 1, (steps, n, d)).astype(np.float32)
    feeds = {"float32": list(a32), "float64": [a.astype(np.float64) for a in a32],
             "fortran": [np.asfortranarray(a) for a in a32],
             "strided": [np.repeat(a, 2, axis=1)[:, ::2] for a in a32],
             "list": [a.tolist() for a in a32]}
    runs = {}
    for name, feed in feeds.items():
        venv = QuadAttitudeVectorEnv(num_envs=n, **kw)
        out = [venv.reset(seed=2)[0]]
        for a in feed:
            obs, rew, term, trunc, _ = venv.step(a)
            out += [obs, rew, term, trunc]
        runs[name] = out
    assert not feeds["strided"][0].flags.c_contiguous
    ended = np.array(runs["float64"][3::4]) | np.array(runs["float64"][4::4])  # per step
    assert ended[:-1].any(axis=1).sum() >= 1  # an episode ended before the last step: reset
    for name, out in runs.items():
        for x, y in zip(out, runs["float64"], strict=True):
            np.testing.assert_array_equal(x, y, err_msg=name)
    venv = QuadAttitudeVectorEnv(num_envs=2, **kw)
    venv.reset(seed=0)
    bad = np.zeros((2, d), np.float32)
    bad[0, 1] = 1.5
    with pytest.raises(ValueError, match=r"action\[0, 1\] \(env 0\) = 1\.5 is outside"):
        venv.step(bad)
