"""`quadatt evaluate-agent`: score an external policy on the leaderboard's held-out scenarios.

An agent is ``sb3:ALGO`` (a stable-baselines3 class, trained here on ``QuadAttitude-v0`` or
loaded with ``--load``) or ``module:attr`` (an object with ``predict(obs)`` returning an action
or ``(action, state)``, or a plain callable ``obs -> action``; a class is instantiated with no
arguments). Its deterministic policy is run
on every held-out scenario of the task (the bank of :func:`.tasks.heldout_scenarios`, the same
derivation as the leaderboard's), one ``QuadAttitude-v0`` episode per (inertia variant, gust
seed), and the episode costs are combined exactly as :meth:`quad_att_env.Task.evaluate` and
:func:`.tasks.combine` combine them, so a constant-gain policy scores what the leaderboard's
objective says.

Training uses gust seeds from the agent's own stream (even seeds, so never a held-out one) and,
for the robust task, an inertia variant drawn per episode from [0.8, 1.2]^3.
"""
from __future__ import annotations

import importlib
from contextlib import contextmanager

import numpy as np

from . import tasks as T


def resolve_agent(spec: str):
    """('sb3', class) or ('object', obj) for an agent spec; ValueError if it cannot be imported."""
    if not isinstance(spec, str) or ":" not in spec:
        raise ValueError(f"agent {spec!r} must be 'sb3:PPO|SAC|TD3|...' or 'module:callable'")
    mod, _, attr = spec.partition(":")
    if mod == "sb3":
        try:
            sb3 = importlib.import_module("stable_baselines3")
        except ImportError:
            raise ValueError(f"agent {spec!r} needs stable-baselines3: pip install "
                             f"'quad-att-env[rl]'") from None
        cls = getattr(sb3, attr, None)
        if cls is None or not hasattr(cls, "learn"):
            raise ValueError(f"agent {spec!r}: stable_baselines3 has no algorithm {attr!r}; "
                             f"allowed: PPO, SAC, TD3, A2C, DDPG")
        return "sb3", cls
    try:
        module = importlib.import_module(mod)
    except Exception as exc:
        raise ValueError(f"agent {spec!r}: module {mod!r} cannot be imported "
                         f"({type(exc).__name__}: {exc})") from None
    obj = module
    for part in attr.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise ValueError(f"agent {spec!r}: {mod!r} has no attribute {attr!r}")
    if isinstance(obj, type):  # a class is a factory: build the agent with no arguments
        try:
            obj = obj()
        except Exception as exc:
            raise ValueError(f"agent {spec!r}: {attr}() failed ({type(exc).__name__}: "
                             f"{exc})") from None
    if not (hasattr(obj, "predict") or callable(obj)):
        raise ValueError(f"agent {spec!r}: {attr!r} has neither predict(obs) nor is callable")
    return "object", obj


def act(agent, obs):
    """The agent's deterministic action for one observation."""
    if hasattr(agent, "predict"):
        try:
            out = agent.predict(obs, deterministic=True)
        except TypeError:
            out = agent.predict(obs)
    else:
        out = agent(obs)
    if isinstance(out, tuple):
        out = out[0]
    return np.asarray(out, dtype=np.float32)


@contextmanager
def _own_global_rng():
    """SB3 seeds Python's, numpy's and torch's global generators; restore the caller's."""
    import random

    py, npst = random.getstate(), np.random.get_state()
    try:
        import torch
        tst = torch.random.get_rng_state()
    except ImportError:
        torch, tst = None, None
    try:
        yield
    finally:
        random.setstate(py)
        np.random.set_state(npst)
        if torch is not None:
            torch.random.set_rng_state(tst)


def _make_env(task, mode):
    import gymnasium as gym

    import quad_att_env  # noqa: F401  (registers QuadAttitude-v0)

    return gym.make("QuadAttitude-v0", task=task, action_mode=mode)


def _training_env(spec: T.TaskSpec, mode: str, plan_seed: int, seed: int):
    """An env that draws, at every reset, a training gust seed (even) and, for tasks with
    inertia errors, an inertia variant from the agent's own stream; counts episodes."""
    import gymnasium as gym

    seq = np.random.SeedSequence(plan_seed, spawn_key=(T.STREAM_AGENT, spec.key, seed))
    rng = np.random.default_rng(seq)
    variants = T.Scenarios((0,), None if not spec.train_inertia else tuple(
        tuple(float(x) for x in v) for v in rng.uniform(*T.INERTIA_RANGE, (8, 3))))
    envs = [_make_env(t, mode) for t in T.Objective(spec, variants).tasks]

    class TrainingEnv(gym.Env):
        observation_space = envs[0].observation_space
        action_space = envs[0].action_space

        def __init__(self):
            self.episodes = self.steps = 0
            self.env = envs[0]

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self.env = envs[int(rng.integers(len(envs)))]
            self.episodes += 1
            return self.env.reset(options={"gust_seed": 2 * int(rng.integers(T.SEED_HALF))})

        def step(self, action):
            self.steps += 1
            return self.env.step(action)

    return TrainingEnv()


def heldout_cost(agent, spec: T.TaskSpec, plan_seed: int, mode: str) -> tuple[float, int]:
    """(cost, episodes) of the agent's deterministic policy on the task's held-out bank."""
    from quad_att_env.metrics import PENALTY

    held = T.heldout_scenarios(spec, plan_seed)
    obj = T.Objective(spec, held)
    per_variant = []
    for task in obj.tasks:
        env = _make_env(task, mode)
        costs, t_end, diverged = [], [], False
        for g in held.gusts:
            obs, _ = env.reset(seed=0, options={"gust_seed": g})
            done = False
            while not done:
                obs, _, term, trunc, info = env.step(act(agent, obs))
                done = term or trunc
            costs.append(info["episode_cost"])
            t_end.append(info["t_end"])
            diverged |= bool(info["diverged"])
        env.close()
        # as Task.evaluate: the bank mean, or the penalty on the mean time to divergence
        per_variant.append(PENALTY * (2.0 - np.mean(t_end) / task.horizon) if diverged
                           else float(np.mean(costs)))
    return float(T.combine(np.array(per_variant)[:, None], PENALTY)[0]), held.n_episodes


def train_or_load(kind, obj, spec, mode, timesteps, seed, plan_seed, load=None):
    """(agent, training episodes, training env steps). sb3: ``load`` a zip or train for
    ``timesteps`` env steps (SB3 rounds up to whole rollouts; the steps taken are returned)."""
    if kind != "sb3":
        return obj, 0, 0
    env = _training_env(spec, mode, plan_seed, seed)
    with _own_global_rng():
        if load:
            model = obj.load(load, env=env)
        else:
            model = obj("MlpPolicy", env, seed=seed, verbose=0, device="cpu")
            model.learn(total_timesteps=timesteps)
    return model, env.episodes, env.steps
