"""Score a policy on a list of gust seeds: one call, per-seed cost, loss flags and peak torques.

:func:`score_policy` runs one episode per gust seed, all of them in one
:class:`~quad_att_env.env.QuadAttitudeVectorEnv` (one kernel call per step for every seed), and
scores each exactly as the task scores gain vectors: the episode cost is the env's
``episode_cost`` (weighted ITSE, failures priced by the task's rule), which for a zero residual
action equals ``task.evaluate(base_gains, seeds=(s,))`` bit for bit. This is the function a
leaderboard row of a policy needs::

    from quad_att_env.env.score import score_policy
    res = score_policy(policy, seeds=range(1000, 1020), action_mode="residual",
                       torque_limit="paper")
    res.cost, res.lost, res.peak_torque      # (n,), (n,), (n, 3)

``policy`` maps a batch of observations (n, obs_dim) float32 to actions (n, adim) in [-1, 1]
(e.g. ``lambda o: model.predict(vecnorm.normalize_obs(o), deterministic=True)[0]`` for SB3).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import CHANNELS
from ..sim import check_seed
from .vector import QuadAttitudeVectorEnv


@dataclass(frozen=True)
class PolicyScores:
    """Per-seed results of :func:`score_policy` (row i: gust seed ``seeds[i]``).

    cost         the task cost of the episode (weighted ITSE, failure priced by the rule)
    itse         (n, 3) per-channel ITSE up to the episode's end
    lost         loss of control (the loss-of-control rule ended the episode)
    diverged     the numerical guard ended the episode
    t_end        time the episode ended [s] (the horizon unless it failed)
    peak_torque  (n, 3) max |u| of the applied (clamped) torque per channel [N m]
    """

    seeds: tuple[int, ...]
    cost: np.ndarray
    itse: np.ndarray
    lost: np.ndarray
    diverged: np.ndarray
    t_end: np.ndarray
    peak_torque: np.ndarray

    def rows(self) -> list[dict]:
        """One JSON-ready dict per seed."""
        return [{"gust_seed": s, "cost": float(self.cost[i]),
                 "itse": self.itse[i].tolist(), "lost": bool(self.lost[i]),
                 "diverged": bool(self.diverged[i]), "t_end": float(self.t_end[i]),
                 "peak_torque": self.peak_torque[i].tolist()}
                for i, s in enumerate(self.seeds)]


def score_policy(policy, seeds, **env_kwargs) -> PolicyScores:
    """One episode of ``policy`` per gust seed, in one vector env built from ``env_kwargs``
    (:class:`QuadAttitudeVectorEnv` arguments: task, action_mode, base_gains, residual_scale,
    task overrides ...). Actions are cast to float32 (the action space's dtype) and clipped to
    [-1, 1], as SB3's ``predict`` does. An episode that ends early is scored at its end; its
    env then runs on, unscored, until the last episode ends. The kernel runs on the calling
    thread unless ``parallel=`` says otherwise."""
    seeds = tuple(check_seed(s) for s in seeds)
    if not seeds:
        raise ValueError("score_policy needs at least one gust seed")
    n = len(seeds)
    # the kernel on this thread between the policy's calls (its pool threads would compete
    # with a policy network's for the cores; see QuadAttitudeVectorEnv's ``parallel``)
    venv = QuadAttitudeVectorEnv(num_envs=n, **{"parallel": False, **env_kwargs})
    obs, _ = venv.reset(seed=0, options={"gust_seed": list(seeds)})
    done = np.zeros(n, dtype=bool)
    cost, t_end = np.zeros(n), np.zeros(n)
    lost, diverged = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    itse, peak = np.zeros((n, 3)), np.zeros((n, 3))
    while not done.all():
        obs, _, term, trunc, info = venv.step(_actions(policy, obs, venv))
        new = (term | trunc) & ~done
        if new.any():
            cost[new] = info["episode_cost"][new]
            t_end[new] = info["t_end"][new]
            lost[new] = info["lost_control"][new]
            diverged[new] = info["diverged"][new]
            for c, ch in enumerate(CHANNELS):
                itse[new, c] = info["metrics"][ch]["itse"][new]
                peak[new, c] = info["metrics"][ch]["max_abs_u"][new]
            done |= new
    venv.close()
    return PolicyScores(seeds, cost, itse, lost, diverged, t_end, peak)


def _actions(policy, obs, venv) -> np.ndarray:
    a = np.asarray(policy(obs), dtype=np.float32)
    want = (venv.num_envs,) + venv.single_action_space.shape
    if a.shape != want:
        raise ValueError(f"policy must return actions of shape {want} for observations of "
                         f"shape {obs.shape}, got shape {a.shape}")
    return np.clip(a, -1.0, 1.0)
