"""SB3 PPO rollout collection through the native-vector-env adapter against ``DummyVecEnv``.

``sb3_rows(repeats=5)`` returns one row: PPO's ``collect_rollouts`` (policy inference, env
steps, autoresets, buffer writes: everything of a training iteration but the gradient epochs)
in env steps per second, with ``num_envs`` = 64 envs of ``QuadAttitude-v0`` (residual mode on
``paper-step`` with the assumed limits, the RL demo's setting) behind

* ``VecMonitor(QuadAttitudeSB3VecEnv(64, ...))``: one kernel call per step for all envs;
* baseline: ``make_vec_env("QuadAttitude-v0", n_envs=64)``, i.e. ``DummyVecEnv`` of 64
  ``gym.make`` envs each in a ``Monitor``: what SB3 users write.

Both models are the same PPO (same seed, ``n_steps`` per env per rollout); each repeat collects
one rollout with each, back to back, so that load from other processes hits both; ``ratio`` is
the median of the paired ratios adapter / DummyVecEnv, ``value`` and ``baseline`` the medians
of each series. Two rows: the adapter's default (the kernel on the calling thread,
``parallel=False``) and the kernel over the numba threads (``parallel=None``). Target: ratio
>= 2. Torch runs on one thread during the measurement. Both sides spend most of a step in the
same compiled kernel (the single env's step is ~8 us on a quiet core), so the adapter saves
the per-env Python of DummyVecEnv, Monitor and the Gymnasium wrappers, not the physics.
"""
from __future__ import annotations

import time

import numpy as np

ENV_KW = dict(action_mode="residual", torque_limit="paper")
TARGET = 2.0  # set before the first measurement


def _ppo(venv, n_steps: int, seed: int):
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=n_steps * venv.num_envs,
                seed=seed, device="cpu")
    _, callback = model._setup_learn(total_timesteps=10**9, callback=None)
    return model, callback


def _collect(model, callback) -> float:
    """Env steps per second of one rollout."""
    model.rollout_buffer.reset()
    t0 = time.perf_counter()
    model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    return model.n_steps * model.env.num_envs / (time.perf_counter() - t0)


def sb3_rows(repeats: int = 5, *, num_envs: int = 64, n_steps: int = 128, seed: int = 0,
             **env_kwargs) -> list[dict]:
    """The adapter's PPO collection row (see the module docstring); ``env_kwargs`` replace
    the env arguments (e.g. ``horizon=`` for a short run)."""
    import torch
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecMonitor

    import quad_att_env  # noqa: F401  (registration)
    from quad_att_env.env.sb3 import QuadAttitudeSB3VecEnv

    kw = {**ENV_KW, **env_kwargs}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        models = {p: _ppo(VecMonitor(QuadAttitudeSB3VecEnv(num_envs, parallel=p, **kw)),
                          n_steps, seed) for p in (False, None)}
        slow = _ppo(make_vec_env("QuadAttitude-v0", n_envs=num_envs, seed=seed, env_kwargs=kw),
                    n_steps, seed)
        for m in (*models.values(), slow):  # warm-up: compile, first resets
            _collect(*m)
        sps = {p: [] for p in models}
        base = []
        for _ in range(repeats):
            base.append(_collect(*slow))
            for p, m in models.items():
                sps[p].append(_collect(*m))
    finally:
        torch.set_num_threads(threads)
    rows = []
    for p, label in ((False, "one kernel thread"), (None, "kernel over the numba threads")):
        ratio = float(np.median(np.divide(sps[p], base)))
        rows.append({"name": f"SB3 PPO rollout collection, {num_envs} envs: native vector env "
                             f"adapter ({label}) vs DummyVecEnv (make_vec_env)",
                     "value": float(np.median(sps[p])), "unit": "steps/s",
                     "baseline": float(np.median(base)), "ratio": ratio, "target": TARGET,
                     "ok": ratio >= TARGET})
    return rows


if __name__ == "__main__":  # pragma: no cover
    for row in sb3_rows():
        print(row)
