"""Rewards: the return of an episode is minus its task cost, penalty included."""
import numpy as np
import pytest

from quad_att_env import kernel as K
from quad_att_env import metrics as M
from quad_att_env.env import QuadAttitudeEnv


def episode(env, policy, seed=0, options=None):
    obs, info = env.reset(seed=seed, options=options)
    ret, n, infos = 0.0, 0, [info]
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        assert np.isfinite(r) and np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        ret += r
        n += 1
        infos.append(info)
        if term or trunc:
            return ret, n, term, trunc, infos


def paper_action(task):
    """The paper's gains as the env's constant action (float32, [-1, 1])."""
    return task.space.to_symmetric(task.paper_gains()).astype(np.float32)


def return_of_constant(env, a, seed=4):
    """Run ``env`` under the constant action ``a`` and check the identity: its return is minus
    the task's cost of the same gains on the episode's gust seed (rel 1e-9), and exactly minus
    the last info's episode cost; ``(ret, n, term, trunc, infos)``."""
    ret, n, term, trunc, infos = episode(env, lambda o: a, seed=seed)
    task = env.task
    gains = task.space.from_symmetric(a.astype(np.float64))
    cost = task.evaluate(gains, seeds=(infos[0]["gust_seed"],))[0]
    assert ret == pytest.approx(-cost, rel=1e-9)
    assert ret == -infos[-1]["episode_cost"]
    return ret, n, term, trunc, infos


@pytest.mark.parametrize("name", ["paper-step", "paper-cosine"])
def test_constant_gains_return_is_minus_task_cost(name):
    env = QuadAttitudeEnv(name)
    task = env.task
    a = task.space.to_symmetric(task.paper_gains()).astype(np.float32)
    ret, n, term, trunc, infos = episode(env, lambda o: a, seed=4)
    assert (n, term, trunc) == (1000, False, True)
    gust_seed = infos[0]["gust_seed"]
    gains = task.space.from_symmetric(a.astype(np.float64))
    cost = task.evaluate(gains, seeds=(gust_seed,))[0]
    assert ret == pytest.approx(-cost, rel=1e-9)
    # the float64 running sum of the rewards is exactly minus the episode cost
    last = infos[-1]
    assert ret == -last["episode_cost"]
    # and the online metric the last info reports
    online = sum(w * last["metrics"][ch]["itse"] for w, ch in zip(task.weights,
                                                                   ("roll", "pitch", "yaw")))
    assert ret == pytest.approx(-online, rel=1e-12)
    assert last["episode_cost"] == pytest.approx(cost, rel=1e-12)
    assert not last["diverged"] and last["t_end"] == pytest.approx(10.0)


@pytest.mark.parametrize("kw", [dict(motor_tau=0.004),
                                dict(motor_tau=(0.002, 0.005, 0.003), torque_limit="paper")])
def test_constant_gains_return_is_minus_task_cost_with_the_actuator_lag(kw):
    """The identity holds with the actuator lag on (docs/model.md #28): the env's task runs it,
    and the env's return is minus what the tuning objective says."""
    env = QuadAttitudeEnv("paper-step", **kw)
    task = env.task
    assert task.simulator.icfg[K.I_LAG] == 1
    a = paper_action(task)
    ret, n, term, trunc, infos = return_of_constant(env, a)
    assert (n, term, trunc) == (1000, False, True)
    # and the lag moved it: the same episode without it returns something else
    nominal = QuadAttitudeEnv("paper-step", **{k: v for k, v in kw.items() if k != "motor_tau"})
    ret0, *_ = episode(nominal, lambda o: a, seed=4)
    assert ret < ret0 < 0.0


@pytest.mark.parametrize("d, lost", [(1, False), (2, True)])
def test_constant_gains_return_is_minus_task_cost_with_the_delay(d, lost):
    """The identity holds with the transport delay on (docs/model.md #29), for a run that keeps
    control (one 2 ms period) and one that loses it (two)."""
    env = QuadAttitudeEnv("paper-step", control_period=0.002, control="sampled",
                          delay_steps=d)
    task = env.task
    assert task.simulator.icfg[K.I_DELAY] == d and task.config.hold_steps == 2
    a = paper_action(task)
    ret, n, term, trunc, infos = return_of_constant(env, a)
    assert (n < 5000 and term and not trunc) if lost else (n, term, trunc) == (5000, False, True)
    nominal = QuadAttitudeEnv("paper-step", control_period=0.002, control="sampled")
    ret0, *_ = episode(nominal, lambda o: a, seed=4)
    assert ret < ret0 < 0.0


@pytest.mark.parametrize("kw", [dict(sensor_noise=0.002),
                                dict(sensor_noise=(0.005, 0.0, 0.001), gust="sine")])
def test_constant_gains_return_is_minus_task_cost_with_the_sensor_noise(kw):
    """The identity holds with the sensor noise on (docs/model.md #30): the env's episode
    draws the noise of its gust seed, as the tuning objective does."""
    env = QuadAttitudeEnv("paper-step", **kw)
    task = env.task
    assert task.simulator.icfg[K.I_NOISE] == 1
    a = paper_action(task)
    ret, n, term, trunc, infos = return_of_constant(env, a)
    assert (n, term, trunc) == (1000, False, True)
    nominal = QuadAttitudeEnv("paper-step", **{k: v for k, v in kw.items() if k != "sensor_noise"})
    ret0, *_ = episode(nominal, lambda o: a, seed=4)
    assert ret != ret0


def test_observed_error_is_the_measured_one_with_the_sensor_noise():
    """With the sensor noise on, the observation's error is r - y for the angle y the law
    measures at t_k (docs/model.md #30: the simulator's ``measured_angle`` trace), not the true
    angle; with it off the two are the same."""
    env = QuadAttitudeEnv("paper-step", sensor_noise=0.01, control_period=0.001)
    a = paper_action(env.task)
    obs, info = env.reset(seed=3)
    tr = env.task.simulator.simulate(env.task.space.from_symmetric(a.astype(np.float64)),
                                     info["gust_seed"]).traces
    rows = [obs]
    for _ in range(50):
        rows.append(env.step(a)[0])
    e = np.array(rows)[:, [0, 4, 8]]
    meas = tr["reference"][:51] - tr["measured_angle"][:51]
    true = tr["reference"][:51] - tr["angle"][:51]
    np.testing.assert_allclose(e, meas.astype(np.float32), rtol=1e-6, atol=1e-7)
    assert np.min(np.abs(e[1:] - true[1:].astype(np.float32)).max(axis=0)) > 1e-3


@pytest.mark.parametrize("kw", [dict(gust="dryden"),
                                dict(randomize=(0.2, 0.1)),
                                dict(randomize=(0.3, 0.2), gust="none", sensor_noise=0.001)])
def test_constant_gains_return_is_minus_task_cost_with_dryden_or_randomized_plants(kw):
    """The identity holds with the dryden law (docs/model.md #31) and with randomized plants
    (#32): the env's episode draws the turbulence and the plant of its gust seed, as the tuning
    objective does."""
    env = QuadAttitudeEnv("paper-step", **kw)
    task = env.task
    a = paper_action(task)
    ret, n, term, trunc, infos = return_of_constant(env, a)
    assert (n, term, trunc) == (1000, False, True)
    nominal = QuadAttitudeEnv("paper-step", **{k: v for k, v in kw.items()
                                               if k in ("gust", "sensor_noise")
                                               and v != "dryden"})
    ret0, *_ = episode(nominal, lambda o: a, seed=4)
    assert ret != ret0


def test_return_against_trapezoid_itse_of_the_traces():
    """from_traces integrates t e^2 by the 2nd-order trapezoid on the 1 ms grid: rtol 1e-3."""
    env = QuadAttitudeEnv("paper-step")
    task = env.task
    gains = task.paper_gains()
    a = task.space.to_symmetric(gains).astype(np.float32)
    ret, *_, infos = episode(env, lambda o: a, seed=0, options={"gust_seed": 5})
    res = task.simulate(task.space.from_symmetric(a.astype(np.float64)), seed=5)
    trap = M.from_traces(res.traces)
    itse_trap = sum(w * trap[ch]["itse"] for w, ch in zip(task.weights, ("roll", "pitch", "yaw")))
    assert ret == pytest.approx(-itse_trap, rel=1e-3)
    assert ret == pytest.approx(-res.cost, rel=1e-12)  # the online metric of the same episode
    for ch in ("roll", "pitch", "yaw"):
        # the env maps actions with from_symmetric's formula in compiled code (libm pow), which
        # can differ from numpy's SIMD pow by one ulp: agreement to rounding, not bit for bit
        assert infos[-1]["metrics"][ch]["itse"] == pytest.approx(res.metrics[ch]["itse"],
                                                                  rel=1e-12)


def test_control_period_does_not_change_a_fixed_tuning():
    env = QuadAttitudeEnv("paper-step", control_period=0.05)
    task = env.task
    a = np.full(12, 0.3, np.float32)
    ret, n, *_ = episode(env, lambda o: a, seed=1, options={"gust_seed": 8})
    assert n == 200
    assert ret == pytest.approx(-task.evaluate(task.space.from_symmetric(a.astype(float)),
                                               seeds=(8,))[0], rel=1e-9)


def test_rewards_are_itse_increments():
    env = QuadAttitudeEnv("paper-step", horizon=1.0)
    env.reset(seed=0)
    prev = ret = 0.0
    for _ in range(30):
        _, r, _, _, info = env.step(np.zeros(12, np.float32))
        cost = float(env.task.weights @ info["itse"])
        # the increment, nudged by at most a few ulps of the cost (exact_step_reward)
        assert r == pytest.approx(-(cost - prev), rel=1e-12, abs=4 * np.spacing(cost))
        assert info["cost"] == cost and r <= 0.0
        ret += r
        assert ret == -cost
        prev = cost


def _diverging_corner(task):
    """A corner of the gain box that diverges (here, on paper-step, within 2 ms)."""
    rng = np.random.default_rng(0)
    A = rng.choice([-1.0, 1.0], size=(64, 12))
    st = task.simulator.run_batch(task.space.from_symmetric(A), [0] * 64)
    div = st.status == K.DIVERGED
    assert div.any()
    return A[int(np.argmax(div))].astype(np.float32)


def test_diverging_constant_gains_terminate_with_the_penalty_return():
    env = QuadAttitudeEnv("paper-step", failure="rank")  # v0's rule
    task = env.task
    a = _diverging_corner(task)
    ret, n, term, trunc, infos = episode(env, lambda o: a, options={"gust_seed": 0})
    assert term and not trunc and n == 1
    t_div = infos[-1]["t_end"]
    assert infos[-1]["diverged"] and 0 < t_div <= 0.01
    pen = M.PENALTY * (2.0 - t_div / task.horizon)
    assert ret == -pen
    assert ret == pytest.approx(-task.evaluate(task.space.from_symmetric(a.astype(float)),
                                               seeds=(0,))[0], rel=1e-12)
    assert infos[-1]["episode_cost"] == pen


def test_torque_full_push_diverges_with_the_penalty_return():
    env = QuadAttitudeEnv("paper-step", action_mode="torque", failure="rank")  # v0's rule
    ret, n, term, trunc, infos = episode(env, lambda o: np.ones(3, np.float32))
    assert term and not trunc
    t_div = infos[-1]["t_end"]
    # 1.88 N m on 0.094 kg m^2 -> ~20 rad/s^2: 100 rad after ~3.2 s
    assert 2.0 < t_div < 5.0 and n == int(np.ceil(t_div / 0.01))
    assert ret == pytest.approx(-M.PENALTY * (2.0 - t_div / 10.0), rel=1e-15)
    # the terminating reward pays the penalty minus the cost already paid
    assert infos[-2]["cost"] > 0
    assert infos[-1]["episode_cost"] == M.PENALTY * (2.0 - t_div / 10.0)
    assert infos[-1]["metrics"]["roll"]["max_abs_u"] == pytest.approx(
        env.task.config.torque_limits()[0])


def test_torque_mode_zero_torque_is_finite_and_observer_runs():
    # v0's rule: with zero torque the x10 gust would take yaw past pi/2 within the second
    env = QuadAttitudeEnv("paper-cosine", action_mode="torque", horizon=1.0, failure="rank")
    ret, n, term, trunc, infos = episode(env, lambda o: np.zeros(3, np.float32), seed=2)
    assert trunc and not term and n == 100 and ret < 0
    m = infos[-1]["metrics"]
    assert m["roll"]["max_abs_u"] == 0.0
    # the LESO tracks the gust torque it cannot see: its estimate correlates with the truth
    assert m["roll"]["robustness"] > 90
