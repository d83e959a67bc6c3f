"""Throughput of the Gymnasium envs against their baselines (rows for the benchmark tables).

``env_rows(repeats=5)`` returns two rows, medians over ``repeats``:

* ``env_steps_per_s``: single-env steps per second, ``gym.make("QuadAttitude-v0")`` defaults
  (wrappers included), random valid actions generated beforehand, resets included as they occur;
  baseline: Gymnasium's ``CartPole-v1`` measured the same way in the same call. Target: ratio
  >= 0.5.
* ``vector_env_s_per_env_step``: seconds per env step of ``QuadAttitudeVectorEnv`` with
  ``num_envs`` envs (one reset plus one full episode each, constant per-env gains near Table 2);
  baseline: ``task.simulator.run_batch`` of the same episodes (same gains, same gust seeds),
  divided by ``num_envs * steps_per_episode``. Target: ratio <= 1.3.

* ``vector_env_memory``: resident memory a fresh process gains by making and resetting
  ``gym.make_vec("QuadAttitude-v0", num_envs=N)`` (N = 1024 and 16384; target: 16384 envs under
  1 GB); baseline, in the same process: the gust tables of the earlier layout (one (steps, 3, 3)
  float64 table per env, allocated and filled; for more than 4096 envs their size is computed
  rather than allocated), i.e. what the nodes replace.
* ``vector_env_create_s``: seconds to make and reset 1024 envs (target < 1 s); baseline:
  ``gym.make_vec("CartPole-v1", 1024, vectorization_mode="vector_entry_point")`` made and reset
  in the same process.

Each repeat times the env and its baseline back to back; ``ratio`` is the median of these paired
ratios (robust to load from other processes on shared cores), ``value`` and ``baseline`` the
medians of each series. Both sides include their gust-table generation (1.7 ms per seed).
"""
from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from quad_att_env import kernel as K


def _median(xs):
    return float(np.median(np.asarray(xs, dtype=float)))


def _steps_per_s(env, actions) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return len(actions) / (time.perf_counter() - t0)


def single_env_row(repeats: int = 5, steps: int = 20000, seed: int = 0) -> dict:
    import quad_att_env  # noqa: F401  (registration)

    quad = gym.make("QuadAttitude-v0")
    cart = gym.make("CartPole-v1")
    rng = np.random.default_rng(seed)
    qa = rng.uniform(-1.0, 1.0, (steps,) + quad.action_space.shape).astype(np.float32)
    ca = rng.integers(0, 2, steps)
    _steps_per_s(quad, qa[:200])  # warm-up (numba dispatch, gust cache)
    _steps_per_s(cart, ca[:200])
    q, c = [], []
    for _ in range(repeats):
        q.append(_steps_per_s(quad, qa))
        c.append(_steps_per_s(cart, ca))
    quad.close()
    cart.close()
    ratio = _median(np.divide(q, c))
    return {"name": "single env steps/s vs CartPole-v1 (gym.make defaults)", "value": _median(q),
            "unit": "steps/s", "baseline": _median(c), "ratio": ratio, "target": 0.5,
            "ok": ratio >= 0.5}


def vector_env_row(repeats: int = 5, num_envs: int = 1024, seed: int = 0,
                   horizon: float | None = None) -> dict:
    from quad_att_env.env import QuadAttitudeVectorEnv

    kw = {} if horizon is None else {"horizon": horizon}
    venv = QuadAttitudeVectorEnv(num_envs=num_envs, **kw)
    task = venv.task
    sim = task.simulator
    rng = np.random.default_rng(seed)
    centre = task.space.to_symmetric(task.paper_gains())
    a = np.clip(centre + rng.uniform(-0.1, 0.1, (num_envs, centre.size)), -1.0, 1.0)
    a = a.astype(np.float32)
    gains = task.space.from_symmetric(a.astype(np.float64))
    steps = venv.max_episode_steps
    n_kernel = sim.config.n_steps
    # warm-up: compile and touch every path once
    venv.reset(seed=seed)
    venv.step(a)
    sim.run_batch(gains[:2], [1, 2])
    tv, tb = [], []
    for r in range(repeats):
        t0 = time.perf_counter()
        _, infos = venv.reset(seed=seed + r * num_envs)
        for _ in range(steps):
            venv.step(a)
        tv.append((time.perf_counter() - t0) / (num_envs * steps))
        seeds = [int(s) for s in infos["gust_seed"]]
        t0 = time.perf_counter()
        st = sim.run_batch(gains, seeds)
        tb.append((time.perf_counter() - t0) / (num_envs * steps))
        assert st.k.max() == n_kernel or np.any(st.status == K.DIVERGED)
    venv.close()
    ratio = _median(np.divide(tv, tb))
    return {"name": f"vector env, {num_envs} envs: cost per env step vs batch kernel "
                    "(ratio = env / kernel, target <= 1.3)",
            "value": _median(tv), "unit": "s/env step", "baseline": _median(tb), "ratio": ratio,
            "target": 1.3, "ok": ratio <= 1.3}


_MEMORY_PROBE = r"""
import json, resource, sys, time
import numpy as np
import gymnasium as gym
import quad_att_env  # noqa: F401

def rss():  # current resident set size in bytes (Linux)
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize()

n = int(sys.argv[1])
gym.make_vec("QuadAttitude-v0", num_envs=8, vectorization_mode="vector_entry_point").reset(seed=0)
gym.make_vec("CartPole-v1", num_envs=8, vectorization_mode="vector_entry_point").reset(seed=0)
r0 = rss()
t0 = time.perf_counter()
venv = gym.make_vec("QuadAttitude-v0", num_envs=n, vectorization_mode="vector_entry_point")
venv.reset(seed=0)
t_make = time.perf_counter() - t0
r1 = rss()
steps = venv.unwrapped._s.n
if n <= 4096:  # the earlier layout: one table per env (beyond that: its size, computed)
    old = np.ones((n, steps, 3, 3))
    r2 = rss()
    del old
else:
    r2 = r1 + n * steps * 9 * 8
t0 = time.perf_counter()
cart = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
cart.reset(seed=0)
t_cart = time.perf_counter() - t0
print(json.dumps({"new": r1 - r0, "old": r2 - r1, "make_s": t_make, "cart_s": t_cart}))
"""


def _probe(num_envs: int) -> dict:
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _MEMORY_PROBE, str(num_envs)], check=True,
                         capture_output=True, text=True, timeout=600).stdout
    return json.loads(out.strip().splitlines()[-1])


def vector_memory_rows(repeats: int = 3, sizes=(1024, 16384)) -> list[dict]:
    """Resident memory per vector env and creation time (fresh processes; medians)."""
    rows = []
    for n in sizes:
        runs = [_probe(n) for _ in range(repeats)]
        new = _median([r["new"] for r in runs]) / 2**20
        old = _median([r["old"] for r in runs]) / 2**20
        rows.append({"name": f"vector env, {n} envs: resident memory of make + reset "
                             "(baseline: the earlier one-table-per-env gust layout)",
                     "value": new, "unit": "MB", "baseline": old, "ratio": old / max(new, 1e-9),
                     "target": 1024.0 if n == 16384 else None,
                     "ok": new < 1024.0 if n == 16384 else None})
        if n == 1024:
            mk = _median([r["make_s"] for r in runs])
            cart = _median([r["cart_s"] for r in runs])
            rows.append({"name": "vector env, 1024 envs: make + reset time (baseline: "
                                 "CartPole-v1 native vector env, same process)",
                         "value": mk, "unit": "s", "baseline": cart, "ratio": mk / cart,
                         "target": 1.0, "ok": mk < 1.0})
    return rows


def env_rows(repeats: int = 5, *, steps: int = 20000, num_envs: int = 1024,
             horizon: float | None = None, memory_sizes=(1024, 16384)) -> list[dict]:
    """Every env row (see the module docstring); ``horizon`` shortens the vector run,
    ``memory_sizes`` are the vector env sizes whose memory is probed."""
    return [single_env_row(repeats, steps), vector_env_row(repeats, num_envs, horizon=horizon),
            *vector_memory_rows(max(1, min(repeats, 3)), memory_sizes)]


if __name__ == "__main__":  # pragma: no cover
    for row in env_rows():
        print(row)
