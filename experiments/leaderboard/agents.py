"""`quadatt evaluate-agent`: score an external policy on the leaderboard's held-out scenarios.

An agent is ``sb3:ALGO`` (a stable-baselines3 class, trained here on ``QuadAttitude-v0`` or
loaded with ``--load``) or ``module:attr`` (an object with ``predict(obs)`` returning an action
or ``(action, state)``, or a plain callable ``obs -> action``; a class is instantiated with no
arguments). Its deterministic policy is run
on every held-out scenario of the task (the bank of :func:`.specs.heldout_scenarios`, the same
derivation as the leaderboard's), one ``QuadAttitude-v0`` episode per (inertia variant, gust
seed), and the episode costs are combined exactly as :meth:`quad_att_env.Task.evaluate` and
:func:`.specs.combine` combine them, so a constant-gain policy scores what the leaderboard's
objective says.

Training uses gust seeds from the agent's own stream (even seeds, so never a held-out one) and,
for the robust task, an inertia variant drawn per episode from [0.8, 1.2]^3.
"""
from __future__ import annotations

import importlib

import numpy as np

from optimizers import RNGSandbox
from quad_att_env.env import ACTION_MODES

from . import (
    specs,  #: the env's action modes an agent may use (``residual``: on the tuned base gains of
    stats,
)

#: ``quad_att_env.tuned``, which the row's paired test compares the policy with)
MODES = ACTION_MODES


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


def _make_env(task, mode):
    import gymnasium as gym

    import quad_att_env  # noqa: F401  (registers QuadAttitude-v0)

    return gym.make("QuadAttitude-v0", task=task, action_mode=mode)


def _training_env(spec: specs.TaskSpec, mode: str, plan_seed: int, seed: int):
    """An env that draws, at every reset, a training gust seed (even) and, for tasks with
    inertia errors, an inertia variant from the agent's own stream; counts episodes."""
    import gymnasium as gym

    seq = np.random.SeedSequence(plan_seed, spawn_key=(specs.STREAM_AGENT, spec.key, seed))
    rng = np.random.default_rng(seq)
    variants = specs.Scenarios((0,), None if not spec.train_inertia else tuple(
        tuple(float(x) for x in v) for v in rng.uniform(*specs.INERTIA_RANGE, (8, 3))))
    envs = [_make_env(t, mode) for t in specs.Objective(spec, variants).tasks]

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
            return self.env.reset(options={"gust_seed": 2 * int(rng.integers(specs.SEED_HALF))})

        def step(self, action):
            self.steps += 1
            return self.env.step(action)

    return TrainingEnv()


def heldout_episodes(agent, spec: specs.TaskSpec, plan_seed: int, mode: str) -> dict:
    """The agent's deterministic policy on every held-out episode of the task (rows: inertia
    variants, columns: the bank's gust seeds): ``cost``, ``t_end``, ``lost``, ``diverged``
    (K, G) and ``peak_torque`` (K, G, 3; max |u| of the applied torque per channel [N m])."""
    from quad_att_env.params import CHANNELS

    held = specs.heldout_scenarios(spec, plan_seed)
    obj = specs.Objective(spec, held)
    shape = (len(obj.tasks), len(held.gusts))
    out = {k: np.zeros(shape) for k in ("cost", "t_end")}
    out |= {k: np.zeros(shape, dtype=bool) for k in ("lost", "diverged")}
    out["peak_torque"] = np.zeros(shape + (3,))
    for v, task in enumerate(obj.tasks):
        env = _make_env(task, mode)
        for j, g in enumerate(held.gusts):
            obs, _ = env.reset(seed=0, options={"gust_seed": g})
            done = False
            while not done:
                obs, _, term, trunc, info = env.step(act(agent, obs))
                done = term or trunc
            out["cost"][v, j], out["t_end"][v, j] = info["episode_cost"], info["t_end"]
            out["lost"][v, j], out["diverged"][v, j] = info["lost_control"], info["diverged"]
            out["peak_torque"][v, j] = [info["metrics"][c]["max_abs_u"] for c in CHANNELS]
        env.close()
    return _with_bank(out, obj.tasks)


def base_episodes(spec: specs.TaskSpec, plan_seed: int) -> dict:
    """:func:`heldout_episodes` of the residual mode's base controller (the zero residual,
    :func:`zero_residual`): each inertia variant's bank in one
    :func:`quad_att_env.env.score.score_policy` call (the vector env: same kernel, same
    results bit for bit as the single env's episodes)."""
    from quad_att_env.env.score import score_policy

    held = specs.heldout_scenarios(spec, plan_seed)
    tasks = specs.Objective(spec, held).tasks
    runs = [score_policy(lambda o: np.zeros((len(o), 3)), held.gusts, task=t,
                         action_mode="residual") for t in tasks]
    out = {k: np.stack([getattr(r, k) for r in runs])
           for k in ("cost", "t_end", "lost", "diverged", "peak_torque")}
    return _with_bank(out, tasks)


def _with_bank(ep: dict, tasks) -> dict:
    """``ep`` with ``bank`` (K,): each variant's bank cost by its task's failure rule
    (:meth:`quad_att_env.Task.bank_cost`, as :meth:`~quad_att_env.Task.evaluate` prices it)."""
    ep["bank"] = np.array([t.bank_cost(c, d, e) for t, c, d, e in
                           zip(tasks, ep["cost"], ep["diverged"], ep["t_end"], strict=True)])
    return ep


def combined_cost(ep: dict) -> float:
    """The held-out cost of :func:`heldout_episodes`' results, combined exactly as
    :meth:`quad_att_env.Task.evaluate` (per variant: :meth:`~quad_att_env.Task.bank_cost`)
    and :func:`.specs.combine` (over variants) combine them."""
    from quad_att_env.metrics import PENALTY

    return float(specs.combine(ep["bank"][:, None], PENALTY)[0])


def heldout_cost(agent, spec: specs.TaskSpec, plan_seed: int, mode: str) -> tuple[float, int]:
    """(cost, episodes) of the agent's deterministic policy on the task's held-out bank."""
    ep = heldout_episodes(agent, spec, plan_seed, mode)
    return combined_cost(ep), int(ep["cost"].size)


def zero_residual(obs):
    """The residual mode's base controller as an agent: no correction."""
    return np.zeros(3, dtype=np.float32)


def episode_summary(ep: dict, base: dict | None = None) -> dict:
    """Distribution columns of a policy row over its held-out episodes: median and IQR of the
    episode cost, the lost-control share, the peak torque per channel (max over episodes) and,
    given the base controller's episodes (``base``, same bank), the paired two-sided Wilcoxon
    signed-rank test of the policy against it (:func:`.stats.wilcoxon_test`; None when every
    episode ties) and the episodes the policy wins."""

    c = ep["cost"].ravel()
    q25, q50, q75 = np.percentile(c, [25, 50, 75])
    row = {"heldout_median": float(q50), "heldout_q25": float(q25), "heldout_q75": float(q75),
           "lost_share": float(ep["lost"].mean()),
           "peak_torque": ep["peak_torque"].max(axis=(0, 1)).tolist()}
    if base is not None:
        b = base["cost"].ravel()
        row |= {"base_heldout_cost": combined_cost(base),
                "base_heldout_median": float(np.median(b)),
                "base_lost_share": float(base["lost"].mean()),
                "wilcoxon_p": None if np.array_equal(c, b) else stats.wilcoxon_test(c, b)["p"],
                "wins": int(np.sum(c < b))}
    return row


def train_or_load(kind, obj, spec, mode, timesteps, seed, plan_seed, load=None):
    """(agent, training episodes, training env steps). sb3: ``load`` a zip or train for
    ``timesteps`` env steps (SB3 rounds up to whole rollouts; the steps taken are returned)."""
    if kind != "sb3":
        return obj, 0, 0
    env = _training_env(spec, mode, plan_seed, seed)
    with RNGSandbox(torch="auto"):  # SB3 seeds the global generators
        if load:
            model = obj.load(load, env=env)
        else:
            model = obj("MlpPolicy", env, seed=seed, verbose=0, device="cpu")
            model.learn(total_timesteps=timesteps)
    return model, env.episodes, env.steps



def evaluate_agent(store, agent: str, task: str = "paper-step", mode: str = "gains",
                   timesteps: int = 20000, seed: int = 0, plan: str = "default",
                   plan_seed: int = 0, load: str | None = None, save: str | None = None) -> dict:
    """Train (or load) ``agent``, score it on the plan's held-out bank of ``task`` and store
    the row in ``policies`` of ``store`` (a Store or a path, opened only once the arguments
    are checked). A failing agent is a ``failed`` row with its error, not an exception; bad
    arguments raise ValueError before anything runs. Returns the stored row (a
    :class:`~experiments.runtime.store.PolicyRow`)."""
    import time
    from datetime import datetime, timezone

    from experiments.runtime.store import PolicyRow, using

    kind, obj, spec = _check(agent, task, mode, timesteps, plan, load, save)
    with using(store) as st:
        row = _policy_row(agent, kind, spec, mode, timesteps, seed, plan_seed, load)
        t0 = time.perf_counter()
        try:
            model, n_ep, n_steps = train_or_load(kind, obj, spec, mode, timesteps, seed,
                                                 plan_seed, load)
            if save:
                model.save(save)
            ep = heldout_episodes(model, spec, plan_seed, mode)
            base = base_episodes(spec, plan_seed) if mode == "residual" else None
            row.update(train_episodes=n_ep, train_steps=n_steps, heldout_cost=combined_cost(ep),
                       heldout_episodes=int(ep["cost"].size), status="done", error=None,
                       **episode_summary(ep, base))
        except Exception as exc:  # stored as failed, like a leaderboard run
            row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
        row["ended"] = datetime.now(timezone.utc).isoformat(timespec="milliseconds")
        row["wall_s"] = time.perf_counter() - t0
        stored = PolicyRow.from_dict(row)
        st.put_policy(stored)
    return stored


def _check(agent, task, mode, timesteps, plan, load, save):
    """(kind, agent object, task spec with the plan's horizon); ValueError on bad input."""
    import os

    from .plan import PLANS

    spec = specs.get_spec(task)
    if plan not in PLANS:
        raise ValueError(f"unknown plan {plan!r}; allowed: {list(PLANS)}")
    if mode not in MODES:
        raise ValueError(f"mode must be one of {list(MODES)}, got {mode!r}")
    if isinstance(timesteps, bool) or not isinstance(timesteps, int) or timesteps < 1:
        raise ValueError(f"timesteps must be an integer >= 1, got {timesteps!r}")
    if load and not os.path.isfile(load):
        raise ValueError(f"load {load!r} is not a file")
    kind, obj = resolve_agent(agent)
    if (load or save) and kind != "sb3":
        raise ValueError(f"--load/--save need an sb3:ALGO agent, got {agent!r}")
    if PLANS[plan].horizon is not None:
        spec = spec.with_horizon(PLANS[plan].horizon)
    return kind, obj, spec


def _policy_row(agent, kind, spec, mode, timesteps, seed, plan_seed, load) -> dict:
    """The identity and provenance part of a ``policies`` row."""
    from datetime import datetime, timezone

    from experiments.runtime.provenance import provenance

    prov = provenance()
    row = {"agent": agent, "mode": mode, "task": spec.name, "task_hash": spec.hash,
           "heldout_hash": specs.heldout_scenarios(spec, plan_seed).hash, "plan_seed": plan_seed,
           "seed": seed, "loaded_from": load,
           "timesteps": 0 if (load or kind != "sb3") else timesteps,
           "version": prov["version"], "git_commit": prov["git_commit"],
           "git_dirty": prov["git_dirty"], "sb3": prov["sb3"],
           "started": datetime.now(timezone.utc).isoformat(timespec="milliseconds")}
    row["policy_id"] = specs.digest({k: row[k] for k in ("agent", "mode", "task_hash",
                                                    "heldout_hash", "seed", "loaded_from",
                                                    "timesteps", "version")})
    return row
