"""Stable-Baselines3 on the native vector env: :class:`QuadAttitudeSB3VecEnv`.

SB3 algorithms take their own ``VecEnv`` API, not ``gymnasium.vector``; their usual batching,
``DummyVecEnv`` of single envs, steps the envs one at a time in Python. This adapter presents
one :class:`~quad_att_env.env.QuadAttitudeVectorEnv` (``SAME_STEP`` autoreset) as an SB3
``VecEnv``: one process, one kernel call per step for all envs, and the same numbers as
``DummyVecEnv([QuadAttitudeEnv(...)] * N)`` with the same seeds, bit for bit (observations,
float32 rewards, dones, infos and their terminal observations; tests/env/test_sb3_adapter.py)::

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize
    from quad_att_env.env.sb3 import QuadAttitudeSB3VecEnv

    venv = VecNormalize(VecMonitor(QuadAttitudeSB3VecEnv(64, action_mode="residual",
                                                         torque_limit="paper")))
    model = PPO("MlpPolicy", venv, seed=0).learn(100_000)

SB3 conventions kept: ``step`` returns the first observation of the next episode for an env
that ended, with the last one in ``infos[i]["terminal_observation"]`` and
``infos[i]["TimeLimit.truncated"]`` (``truncated and not terminated``); the reset's own info
goes to ``reset_infos[i]``; ``seed(s)`` seeds env i with ``s + i`` at the next ``reset``;
``set_options`` passes reset options (``scenario`` / ``gust_seed``). Each step's per-env
info has the keys and types of :class:`~quad_att_env.env.QuadAttitudeEnv`'s. Episode
statistics for SB3's logger (``info["episode"]``) come from wrapping in SB3's ``VecMonitor``.

It lives in the core package because it is what a user imports to train on the env; SB3 is
the optional extra ``rl`` (``pip install quad-att-env[rl]``): importing this module without
it raises an ImportError that names the extra, and ``import quad_att_env`` never imports it.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError as exc:  # pragma: no cover - exercised without the extra only
    raise ImportError("quad_att_env.env.sb3 needs stable-baselines3: pip install "
                      "'quad-att-env[rl]'") from exc

from ..params import CHANNELS
from .vector import QuadAttitudeVectorEnv

__all__ = ["QuadAttitudeSB3VecEnv"]

_FINAL_SCALARS = (("episode_cost", float), ("diverged", bool), ("lost_control", bool),
                  ("t_end", float))


class QuadAttitudeSB3VecEnv(VecEnv):
    """``num_envs`` episodes of ``QuadAttitude-v0`` as an SB3 ``VecEnv`` over one native
    vector env. Arguments after ``num_envs`` are :class:`QuadAttitudeVectorEnv`'s (task,
    action_mode, control_period, base_gains, residual_scale, leso_gains, max_episode_steps,
    task overrides); ``autoreset_mode`` is fixed to ``SAME_STEP``. ``parallel`` defaults to
    False: the kernel steps the envs on the calling thread, between the policy's forward
    passes (faster than over the numba threads beside torch: ``quadatt bench`` sb3 rows)."""

    def __init__(self, num_envs: int = 1, *, parallel: bool | None = False, **env_kwargs):
        if "autoreset_mode" in env_kwargs:
            raise TypeError("QuadAttitudeSB3VecEnv sets autoreset_mode=SAME_STEP itself "
                            "(SB3's convention)")
        self.vector_env = venv = QuadAttitudeVectorEnv(
            num_envs, autoreset_mode=AutoresetMode.SAME_STEP, parallel=parallel, **env_kwargs)
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space,
                         venv.single_action_space)

    # --- SB3 VecEnv API ---------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        options = self._batched_options()
        obs, infos = self.vector_env.reset(seed=list(self._seeds), options=options)
        self.reset_infos = [{"t": 0.0, "gust_seed": int(g)} for g in infos["gust_seed"]]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("call step_async(actions) before step_wait()")
        actions, self._actions = self._actions, None
        obs, rewards, term, trunc, infos = self.vector_env.step(actions)
        dones = term | trunc
        # DummyVecEnv's buffers: float32 rewards, bool dones
        return obs, rewards.astype(np.float32), dones, self._sb3_infos(term, trunc, dones, infos)

    def close(self) -> None:
        self.vector_env.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """The attribute of the shared vector env (the same for every env)."""
        value = getattr(self.vector_env, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        idx = list(self._get_indices(indices))
        if sorted(idx) != list(range(self.num_envs)):
            raise ValueError(f"the {self.num_envs} envs share one QuadAttitudeVectorEnv: "
                             f"set_attr({attr_name!r}) applies to all of them, got indices "
                             f"{indices!r}")
        setattr(self.vector_env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        raise NotImplementedError(
            f"the envs of QuadAttitudeSB3VecEnv are rows of one QuadAttitudeVectorEnv, not "
            f"objects: call .vector_env.{method_name}(...) for all of them")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    # --- internals ----------------------------------------------------------------------------
    def _batched_options(self) -> dict | None:
        """SB3's per-env options (list of dicts) as the vector env's (one list per key)."""
        given = [o for o in self._options if o]
        if not given:
            return None
        keys = {tuple(sorted(o)) for o in self._options}
        if len(keys) != 1:
            raise ValueError(f"set_options: every env needs the same option keys (the envs "
                             f"reset together), got {self._options!r}")
        return {k: [o[k] for o in self._options] for k in keys.pop()}

    def _sb3_infos(self, term, trunc, dones, infos) -> list[dict]:
        """One dict per env, with the single env's keys and types, plus SB3's keys."""
        final = infos.get("final_info")
        ended = np.flatnonzero(dones)
        src = dict(infos)
        if ended.size:  # the ended envs' step infos are in final_info
            for k in ("t", "itse", "me", "cost"):
                src[k] = np.where(dones.reshape((-1,) + (1,) * (infos[k].ndim - 1)),
                                  final[k], infos[k])
            seeds = np.where(dones, final["gust_seed"], self.vector_env.episode_seeds)
        else:
            seeds = self.vector_env.episode_seeds
        t, cost, itse, me = src["t"].tolist(), src["cost"].tolist(), src["itse"], src["me"]
        seeds = seeds.tolist()
        out = [{"t": t[i], "itse": itse[i], "me": me[i], "cost": cost[i], "gust_seed": seeds[i],
                "TimeLimit.truncated": False} for i in range(self.num_envs)]
        for i in ended:
            d = out[i]
            d.update(self._final_info(final, i))
            d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            d["terminal_observation"] = infos["final_obs"][i]
            self.reset_infos[i] = {"t": 0.0, "gust_seed": int(infos["gust_seed"][i])}
        return out

    @staticmethod
    def _final_info(final: dict, i: int) -> dict:
        d = {"metrics": {ch: {k: float(v[i]) for k, v in final["metrics"][ch].items()}
                         for ch in CHANNELS}}
        for k, cast in _FINAL_SCALARS:
            d[k] = cast(final[k][i])
        return d
