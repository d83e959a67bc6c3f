"""Residual mode: the base NFTSMC-LESO law plus a learned correction, and policy scoring."""
import gymnasium as gym
import numpy as np
import pytest

import quad_att_env
from quad_att_env import kernel as K
from quad_att_env import pyref, tuned
from quad_att_env.env import QuadAttitudeEnv, QuadAttitudeVectorEnv
from quad_att_env.env.layout import OBS_UBASE, RESIDUAL_OBS_DIM
from quad_att_env.env.score import score_policy

LIMITED = dict(torque_limit="paper")
ZERO = np.zeros(3, np.float32)
# (overrides, gust seed): four episodes of torque-limited Case 1 that keep control, and one
# that loses it: with the gust x1.5 the tuned base loses yaw at t = 9.449 s (found by a search
# over seeds 0..99: at x1.5 it loses 99 of 100)
CASES = [(LIMITED, 0), (LIMITED, 3), (LIMITED, 1000), (LIMITED, 2024),
         (dict(LIMITED, amplitude=1.5), 1)]


def run(env, policy, options=None):
    obs, info = env.reset(seed=0, options=options)
    ret, infos, observations = 0.0, [info], [obs]
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        ret += r
        infos.append(info)
        observations.append(obs)
        if term or trunc:
            return ret, term, infos, observations


@pytest.mark.parametrize("overrides, seed", CASES)
def test_zero_residual_is_the_base_controller_to_the_last_bit(overrides, seed):
    env = QuadAttitudeEnv(action_mode="residual", **overrides)
    base = tuned.residual_base_gains()
    np.testing.assert_array_equal(env._s.g0, base)  # the documented default
    task = quad_att_env.make_task("paper-step", **overrides)
    cost = task.evaluate(base, seeds=(seed,))[0]
    ret, term, infos, _ = run(env, lambda o: ZERO, options={"gust_seed": seed})
    assert ret == -cost
    assert infos[-1]["episode_cost"] == cost
    st = task.simulator.run_batch(base[None], [seed])
    lost = bool(st.status[0] == K.LOST)
    assert term == lost == infos[-1]["lost_control"]
    assert infos[-1]["t_end"] == st.acc[0, K.A_TDIV]
    if seed == 1:  # the lost case
        assert lost and infos[-1]["t_end"] == pytest.approx(9.449)


def test_default_base_gains_still_cost_what_tuned_py_records():
    # golden value of this code (the CMA-ES run recorded in quad_att_env/tuned.py)
    task = quad_att_env.make_task("paper-step", seeds=tuned.RESIDUAL_BASE_BANK, **LIMITED)
    assert task.evaluate(tuned.residual_base_gains())[0] == pytest.approx(
        tuned.RESIDUAL_BASE_COST, rel=1e-9)
    assert task.evaluate(task.paper_gains())[0] > 100 * tuned.RESIDUAL_BASE_COST


@pytest.mark.parametrize("scale", [0.25, 0.5, 2.0])
def test_the_action_is_a_fraction_of_the_limits_added_to_the_law(scale):
    env = QuadAttitudeEnv(action_mode="residual", residual_scale=scale, horizon=0.3, **LIMITED)
    lim = env.task.config.torque_limits()
    env.reset(seed=0, options={"gust_seed": 5})
    a = np.array([0.5, -1.0, 0.25], np.float32)
    for _ in range(30):
        *_, info = env.step(a)
    np.testing.assert_array_equal(env._st.uh[0], a.astype(float) * scale * lim)
    # the same held torque in the kernel's residual mode, run directly
    sim = env.task.simulator
    st = sim.reset_batch(env._s.g0[None], [5])
    st.uh[:] = a.astype(float) * scale * lim
    sim.run(st, sim.config.n_steps, sim.icfg_residual)
    assert info["episode_cost"] == sim.cost(st.acc, st.status, env.task.weights)[0]
    peak = [info["metrics"][ch]["max_abs_u"] for ch in ("roll", "pitch", "yaw")]
    assert np.all(np.array(peak) <= lim)  # clamped to the limits
    zero = run(QuadAttitudeEnv(action_mode="residual", residual_scale=scale, horizon=0.3,
                               **LIMITED), lambda o: ZERO, options={"gust_seed": 5})
    assert zero[2][-1]["episode_cost"] != info["episode_cost"]


def test_base_torque_observation_is_the_nftsmc_law():
    """obs[13 + c] = u_law / limit at the step start, against the plain-Python law."""
    scale = 0.25
    env = QuadAttitudeEnv(action_mode="residual", horizon=2.0, **LIMITED)
    assert env.observation_space.shape == (RESIDUAL_OBS_DIM,)
    np.testing.assert_array_equal(env.observation_space.high[OBS_UBASE:], 1 + scale)
    cfg = env.task.config
    lim = cfg.torque_limits()
    b = 1.0 / cfg.params.inertia
    g = env._s.g0.reshape(3, 4)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0, options={"gust_seed": 7})
    seen_unsaturated = 0
    for k in range(200):
        x = env._st.x[0]
        kk = int(env._st.k[0])
        r0 = env._s.r0[kk]  # reference (r, r_dot, r_ddot) at t_k (table data)
        for c in range(3):
            z = x[K.X_Z + 3 * c: K.X_Z + 3 * c + 3]
            u = pyref.nftsmc(z, r0[c, 0], r0[c, 1], r0[c, 2], g[c], b[c], cfg.gamma, cfg.p,
                             cfg.sig)
            want = np.clip(u / lim[c], -1 - scale, 1 + scale)
            assert obs[OBS_UBASE + c] == pytest.approx(want, rel=1e-6, abs=1e-6), (k, c)
            seen_unsaturated += abs(want) < 1
        obs, *_ = env.step(rng.uniform(-0.2, 0.2, 3).astype(np.float32))
    assert seen_unsaturated > 100


def test_unlimited_task_gets_the_table1_limits():
    env = QuadAttitudeEnv(action_mode="residual")
    np.testing.assert_array_equal(env.task.config.torque_limits(),
                                  quad_att_env.PAPER_PARAMS.paper_torque_limit)


def test_other_controllers_need_explicit_base_gains():
    with pytest.raises(ValueError, match="no tuned base gains for controller 'ladrc'"):
        QuadAttitudeEnv(action_mode="residual", controller="ladrc")
    env = QuadAttitudeEnv(action_mode="residual", controller="ladrc",
                          base_gains=quad_att_env.paper_gains("ladrc"), horizon=0.2)
    ret, *_ = run(env, lambda o: ZERO, options={"gust_seed": 2})
    assert ret == -env.task.evaluate(quad_att_env.paper_gains("ladrc"), seeds=(2,))[0]


@pytest.mark.parametrize("kwargs, match", [
    (dict(residual_scale=0.0), "residual_scale"),
    (dict(residual_scale=2.5), r"residual_scale must be a number in \(0, 2.0\]"),
    (dict(residual_scale=float("nan")), "residual_scale"),
    (dict(residual_scale=True), "residual_scale"),
    (dict(residual_scale="0.1"), "residual_scale"),
    (dict(base_gains=np.ones(3)), "base_gains must be the 12 gains"),
    (dict(base_gains=np.full(12, 5000.0)), "outside its documented bounds"),
    (dict(base_gains=[np.nan] * 12), "must be finite"),
    (dict(control="sampled"), "continuous law"),
    (dict(leso_gains=100.0), "leso_gains"),
])
def test_bad_residual_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        QuadAttitudeEnv(action_mode="residual", **kwargs)


@pytest.mark.parametrize("mode", ["gains", "torque"])
def test_residual_arguments_belong_to_residual_mode(mode):
    with pytest.raises(ValueError, match="applies to action_mode='residual' only"):
        QuadAttitudeEnv(action_mode=mode, residual_scale=0.5)
    with pytest.raises(ValueError, match="applies to action_mode='residual' only"):
        QuadAttitudeEnv(action_mode=mode, base_gains=tuned.residual_base_gains())


def test_vector_residual_equals_single_envs():
    n, kw = 3, dict(action_mode="residual", residual_scale=1.0, horizon=0.25, **LIMITED)
    rng = np.random.default_rng(4)
    actions = rng.uniform(-1, 1, (40, n, 3)).astype(np.float32)
    venv = QuadAttitudeVectorEnv(num_envs=n, **kw)
    vobs, _ = venv.reset(seed=11)
    singles = [QuadAttitudeEnv(**kw) for _ in range(n)]
    sobs = [e.reset(seed=11 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(vobs, sobs)
    ended = [False] * n
    for a in actions:
        vobs, vr, vte, vtr, _ = venv.step(a)
        for i, e in enumerate(singles):
            o, r, te, tr = (e.reset()[0], 0.0, False, False) if ended[i] else e.step(a[i])[:4]
            ended[i] = te or tr
            np.testing.assert_array_equal(vobs[i], o)
            assert (vr[i], vte[i], vtr[i]) == (r, te, tr)


def test_score_policy_zero_residual_equals_task_evaluate():
    seeds = (1, 1000, 3)
    over = dict(LIMITED, amplitude=1.5)  # seed 1 loses control, the other two later or not
    res = score_policy(lambda o: np.zeros((len(o), 3)), seeds, action_mode="residual", **over)
    task = quad_att_env.make_task("paper-step", **over)
    base = tuned.residual_base_gains()
    st = task.simulator.run_batch(np.repeat(base[None], 3, 0), list(seeds))
    np.testing.assert_array_equal(res.cost, task.simulator.cost(st.acc, st.status,
                                                                task.weights))
    np.testing.assert_array_equal(res.cost, [task.evaluate(base, seeds=(s,))[0] for s in seeds])
    np.testing.assert_array_equal(res.lost, st.status == K.LOST)
    np.testing.assert_array_equal(res.t_end, st.acc[:, K.A_TDIV])
    np.testing.assert_array_equal(res.peak_torque, st.acc[:, [K.NA * c + K.A_MAXU
                                                               for c in range(3)]])
    assert res.lost[0] and not res.diverged.any()
    assert np.all(res.peak_torque <= task.config.torque_limits())
    rows = res.rows()
    assert [r["gust_seed"] for r in rows] == list(seeds) and rows[0]["lost"] is True


def test_score_policy_errors():
    with pytest.raises(ValueError, match="at least one gust seed"):
        score_policy(lambda o: o, (), action_mode="residual")
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        score_policy(lambda o: np.zeros((2, 12)), (1, 2), action_mode="residual")
    with pytest.raises(ValueError, match="gust seed"):
        score_policy(lambda o: np.zeros((1, 3)), (-1,), action_mode="residual")


def test_gym_make_residual_runs_the_registered_env():
    env = gym.make("QuadAttitude-v0", action_mode="residual", **LIMITED)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (RESIDUAL_OBS_DIM,) and env.observation_space.contains(obs)
    # at t = 0 the roll and pitch errors are 1 rad: the law asks for far beyond the limits
    assert obs[OBS_UBASE] == pytest.approx(1.25) and obs[OBS_UBASE + 1] == pytest.approx(-1.25)
