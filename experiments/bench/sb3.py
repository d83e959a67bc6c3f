"""The ``rl`` rows of ``quadatt bench``: SB3 PPO rollout collection through the native vector
env adapter against ``DummyVecEnv``.

:func:`sb3_cases` returns two :class:`~experiments.bench.timer.Case` rows: PPO's
``collect_rollouts`` (policy inference, env steps, autoresets, buffer writes: everything of a
training iteration but the gradient epochs) in env steps per second, with ``num_envs`` = 64
envs of ``QuadAttitude-v0`` (residual mode on ``paper-step`` with the assumed limits,
the RL demo's setting) behind

* ``VecMonitor(QuadAttitudeSB3VecEnv(64, ...))``: one kernel call per step for all envs, the
  kernel on the calling thread (``parallel=False``, the adapter's default) in one row and over
  the numba threads (``parallel=None``) in the other;
* baseline: ``make_vec_env("QuadAttitude-v0", n_envs=64)``, i.e. ``DummyVecEnv`` of 64
  ``gym.make`` envs each in a ``Monitor``: what SB3 users write.

All three are the same PPO (same seed, ``n_steps`` per env per rollout, ``--quick``: fewer);
the timer interleaves each row's rollouts with the baseline's and warms every model first
(compile, first resets). Target: ratio >= 2. Torch is set to one thread by the set-up (for the
rest of the bench process). Both sides spend most of a step in the same compiled kernel (the
single env's step is ~8 us on a quiet core), so the adapter saves the per-env Python of
DummyVecEnv, Monitor and the Gymnasium wrappers, not the physics.
"""
from __future__ import annotations

import functools

from .timer import Case, Skip, Timed

ENV_KW = dict(action_mode="residual", torque_limit="paper")
TARGET = 2.0  # set before the first measurement
NUM_ENVS = 64
N_STEPS = 128           # per env per rollout
N_STEPS_QUICK = 32


def _ppo(venv, n_steps: int, seed: int):
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=n_steps * venv.num_envs,
                seed=seed, device="cpu")
    _, callback = model._setup_learn(total_timesteps=10**9, callback=None)
    return model, callback


def _rollout(model, callback):
    """One timed call: a full rollout of ``n_steps`` per env."""
    def fn():
        model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    return Timed(fn, per=model.n_steps * model.env.num_envs, before=model.rollout_buffer.reset)


def _models(num_envs, n_steps, seed, env_kwargs) -> dict:
    """The three PPO models (``_ppo``'s model and callback): the adapter with ``parallel``
    False and None, and ``"dummy"``: DummyVecEnv. Skip without the rl extra."""
    try:
        import torch
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import VecMonitor
    except ImportError as exc:
        raise Skip(f"needs the rl extra ({exc})") from None
    import quad_att_env  # noqa: F401  (registration)
    from quad_att_env.env.sb3 import QuadAttitudeSB3VecEnv

    torch.set_num_threads(1)
    got = {p: _ppo(VecMonitor(QuadAttitudeSB3VecEnv(num_envs, parallel=p, **env_kwargs)),
                   n_steps, seed) for p in (False, None)}
    got["dummy"] = _ppo(make_vec_env("QuadAttitude-v0", n_envs=num_envs, seed=seed,
                                     env_kwargs=env_kwargs), n_steps, seed)
    return got


def sb3_cases(quick: bool = False, *, num_envs: int = NUM_ENVS, seed: int = 0,
              **env_kwargs) -> list[Case]:
    """The two PPO collection rows (see the module docstring); ``env_kwargs`` replace the env
    arguments (e.g. ``horizon=`` for a short run)."""
    kw = {**ENV_KW, **env_kwargs}
    n_steps = N_STEPS_QUICK if quick else N_STEPS
    # made once for both rows (the first row's set-up makes them; a Skip is not kept)
    models = functools.cache(lambda: _models(num_envs, n_steps, seed, kw))
    cases = []
    for p, key, label in ((False, "sb3_adapter", "one kernel thread"),
                          (None, "sb3_adapter_threads", "kernel over the numba threads")):
        def setup(p=p):
            got = models()
            return _rollout(*got[p]), _rollout(*got["dummy"])
        cases.append(Case(key, f"SB3 PPO rollout collection, {num_envs} envs: native vector env "
                               f"adapter ({label}) vs DummyVecEnv (make_vec_env)",
                          "steps/s", setup, target=TARGET))
    return cases
