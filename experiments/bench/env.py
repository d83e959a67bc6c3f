"""The ``env`` rows of ``quadatt bench``: the Gymnasium envs against their baselines.

Rows (:func:`env_cases`; timed by :func:`experiments.bench.timer.measure`, each env and its
baseline interleaved):

* single-env steps per second, ``gym.make("QuadAttitude-v0")`` defaults (wrappers included),
  random valid actions generated beforehand, resets included as they occur; baseline:
  Gymnasium's ``CartPole-v1`` measured the same way. Target: ratio >= 0.6.
* seconds per env step of ``QuadAttitudeVectorEnv`` with ``num_envs`` envs (one reset plus one
  full episode each, constant per-env gains near Table 2); baseline: the batch kernel on the
  same episodes (same gains, same gust seeds: ``Simulator.reset_batch``, then ``Simulator.run``),
  divided by ``num_envs * steps_per_episode``. Target: ratio (env / kernel) <= 1.3. Both sides
  include their gust-table generation. The two episodes are timed in turn in pieces of
  :data:`PIECE` env steps (:class:`~experiments.bench.timer.Interleaved`): a whole episode
  takes about a second, as long as the shared machine's slow phases, and whole episodes in
  turn gave a ratio that moved with them (1.25-1.45 on one tree).
* the same with the model options on (:data:`OPTIONS`: ``motor_tau=0.005``,
  ``sensor_noise=0.0087``, ``gust="dryden"``, ``randomize=(0.2, 0.1)``,
  ``torque_limit="paper"``; continuous law, gains mode; docs/model.md #7, #28, #30-32). Each
  call starts from cold realization caches (:meth:`Simulator.forget_scenarios`, untimed), so
  both sides generate every seed's Dryden nodes, noise table and plant row, as fresh seeds
  of a training run would (the env's noise cache holds fewer tables than 1024 envs need; the
  batch would otherwise reuse its last bank). Target: ratio <= 1.3. Not in ``--quick``.
* the plain row with every action value changing at every step (a policy's actions: each
  value moves by 1e-3 every other step), so every gain is mapped again at every step (a power
  per value on a log axis); the batch keeps the first actions' gains. No target: it prices
  the map. Not in ``--quick``.
* resident memory a fresh process gains by making and resetting
  ``gym.make_vec("QuadAttitude-v0", num_envs=N)`` (N = 1024 and 16384; target: 16384 envs under
  1 GB); baseline, in the same process: the gust tables of the earlier layout (one (steps, 3, 3)
  float64 table per env, allocated and filled; for more than 4096 envs their size is computed
  rather than allocated), i.e. what the nodes replace. Medians over fresh processes.
* seconds to make and reset 1024 envs (target < 1 s); baseline:
  ``gym.make_vec("CartPole-v1", 1024, vectorization_mode="vector_entry_point")`` made and reset
  in the same process.
"""
from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from quad_att_env import kernel

from .timer import Case, Interleaved, Static, Timed, measure

SINGLE_TARGET = 0.6  # single env steps/s over CartPole's
VECTOR_TARGET = 1.3  # vector env cost per env step over the batch kernel's
MEMORY_LIMIT_MB = 1024.0  # 16384 envs
MAKE_LIMIT_S = 1.0  # 1024 envs
#: env steps per piece of the vector env rows: an episode (1000 steps, about a second) and
#: its batch run are timed in turn in pieces of so many steps (:class:`~.timer.Interleaved`)
PIECE = 100


def _run_actions(env, actions) -> None:
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()


def single_env_case(steps: int = 20000, seed: int = 0) -> Case:
    def setup():
        import quad_att_env  # noqa: F401  (registration)

        quad = gym.make("QuadAttitude-v0")
        cart = gym.make("CartPole-v1")
        rng = np.random.default_rng(seed)
        qa = rng.uniform(-1.0, 1.0, (steps,) + quad.action_space.shape).astype(np.float32)
        ca = rng.integers(0, 2, steps)
        return (Timed(lambda: _run_actions(quad, qa), per=steps,
                      before=lambda: quad.reset(seed=0)),
                Timed(lambda: _run_actions(cart, ca), per=steps,
                      before=lambda: cart.reset(seed=0)))
    return Case("single_env", "single env steps/s vs CartPole-v1 (gym.make defaults)",
                "steps/s", setup, target=SINGLE_TARGET)


#: The model options of the ``vector_env_options`` row (docs/model.md #7 torque limit, #28
#: actuator lag, #30 sensor noise, #31 Dryden turbulence, #32 randomized plant), continuous law.
OPTIONS = dict(motor_tau=0.005, sensor_noise=0.0087, gust="dryden", randomize=(0.2, 0.1),
               torque_limit="paper")


def _in_pieces(venv, acts, gains, seeds, seed: int, fresh: bool):
    """The ``fn`` of a vector env row's :class:`~.timer.Interleaved`: one env episode (reset
    with ``seed``, then step ``i`` takes ``acts[i % 2]``) and one batch episode of the same
    gust ``seeds`` and ``gains``, timed in turn in pieces of :data:`PIECE` env steps (the
    batch's piece: PIECE control periods, one ``Simulator.run`` call). ``fresh``: every
    seed's realizations are generated afresh on each side (untimed
    ``Simulator.forget_scenarios`` before each reset)."""
    sim = venv.task.simulator
    steps = venv.max_episode_steps
    hold = round(venv.control_period / sim.config.dt)  # kernel steps per env step
    clock = time.perf_counter

    def episodes() -> tuple[float, float]:
        if fresh:
            sim.forget_scenarios()
        t0 = clock()
        venv.reset(seed=seed)
        env_s = clock() - t0
        if fresh:
            sim.forget_scenarios()
        t0 = clock()
        st = sim.reset_batch(gains, seeds)
        batch_s = clock() - t0
        for i0 in range(0, steps, PIECE):
            t0 = clock()
            for i in range(i0, min(i0 + PIECE, steps)):
                venv.step(acts[i & 1])
            env_s += clock() - t0
            t0 = clock()
            sim.run(st, PIECE * hold, sim.icfg)
            batch_s += clock() - t0
        assert st.k.max() == sim.config.n_steps or np.any(
            (st.status == kernel.DIVERGED) | (st.status == kernel.LOST))
        return env_s, batch_s
    return episodes


def vector_env_case(num_envs: int = 1024, seed: int = 0, horizon: float | None = None,
                    options: dict | None = None, changing: bool = False) -> Case:
    """The ``vector_env`` row (``options`` None) or the ``vector_env_options`` row (the task's
    overrides ``options``, e.g. :data:`OPTIONS`; every seed's realizations are generated
    afresh on both sides of each call, as fresh seeds would be, see the module docstring);
    ``changing``: the ``vector_env_changing`` row (every action value changes every step)."""
    overrides = {**(options or {}), **({} if horizon is None else {"horizon": horizon})}

    def setup():
        from quad_att_env.env import QuadAttitudeVectorEnv

        venv = QuadAttitudeVectorEnv(num_envs=num_envs, **overrides)
        task = venv.task
        rng = np.random.default_rng(seed)
        centre = task.space.to_symmetric(task.paper_gains())
        a = np.clip(centre + rng.uniform(-0.1, 0.1, (num_envs, centre.size)), -1.0, 1.0)
        a = a.astype(np.float32)
        gains = task.space.from_symmetric(a.astype(np.float64))
        # changing: every other step each value moves by 1e-3 (a policy's actions), so every
        # gain is mapped again at every step; the batch keeps the gains of ``a``
        other = np.clip(a - np.float32(1e-3) * np.sign(a + 0.5), -1.0, 1.0).astype(np.float32)
        acts = (a, other) if changing else (a, a)
        _, infos = venv.reset(seed=seed)
        seeds = [int(s) for s in infos["gust_seed"]]
        return Interleaved(_in_pieces(venv, acts, gains, seeds, seed, fresh=bool(options)),
                           per=num_envs * venv.max_episode_steps)
    what = (f"vector env, {num_envs} envs" if not options else
            f"vector env, {num_envs} envs, options "
            + ", ".join(f"{k}={v!r}" for k, v in options.items()))
    if changing:
        return Case("vector_env_changing", f"{what}, every action value changing every step "
                    "(every gain mapped again): cost per env step vs batch kernel (ratio = "
                    "env / kernel)", "s/env step", setup, kind="cost", quick=False)
    return Case("vector_env_options" if options else "vector_env",
                f"{what}: cost per env step vs batch kernel "
                f"(ratio = env / kernel, target <= {VECTOR_TARGET:g})", "s/env step", setup,
                kind="cost", target=VECTOR_TARGET, quick=not options)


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


def memory_cases(sizes=(1024, 16384), probes: int = 3) -> list[Case]:
    """Resident memory per vector env size and the make time of 1024 envs (fresh processes;
    medians over ``probes`` of them)."""
    runs: dict[int, list[dict]] = {}

    def probe(n):
        if n not in runs:
            runs[n] = [_probe(n) for _ in range(probes)]
        return runs[n]

    def median(n, key):
        return float(np.median([r[key] for r in probe(n)]))

    def memory(n):
        new, old = median(n, "new") / 2**20, median(n, "old") / 2**20
        return Static(new, old, old / max(new, 1e-9))

    def make():
        mk, cart = median(1024, "make_s"), median(1024, "cart_s")
        return Static(mk, cart, mk / cart)

    cases = [Case(f"memory_{n}", f"vector env, {n} envs: resident memory of make + reset "
                  "(baseline: the earlier one-table-per-env gust layout)", "MB",
                  lambda n=n: memory(n), kind="static",
                  limit=MEMORY_LIMIT_MB if n == 16384 else None) for n in sizes]
    if 1024 in sizes:
        cases.append(Case("make_1024", "vector env, 1024 envs: make + reset time (baseline: "
                          "CartPole-v1 native vector env, same process)", "s", make,
                          kind="static", limit=MAKE_LIMIT_S))
    return cases


def env_cases(*, steps: int = 20000, num_envs: int = 1024, horizon: float | None = None,
              memory_sizes=(1024, 16384), probes: int = 3) -> list[Case]:
    """Every env row (see the module docstring); ``horizon`` shortens the vector run,
    ``memory_sizes`` are the vector env sizes whose memory is probed."""
    return [single_env_case(steps), vector_env_case(num_envs, horizon=horizon),
            vector_env_case(num_envs, horizon=horizon, options=OPTIONS),
            vector_env_case(num_envs, horizon=horizon, changing=True),
            *memory_cases(memory_sizes, probes)]


def env_rows(repeats: int = 5, *, steps: int = 20000, num_envs: int = 1024,
             horizon: float | None = None, memory_sizes=(1024, 16384)) -> list[dict]:
    """:func:`env_cases` measured on their own (rows as ``quadatt bench`` prints them)."""
    cases = env_cases(steps=steps, num_envs=num_envs, horizon=horizon,
                      memory_sizes=memory_sizes, probes=max(1, min(repeats, 3)))
    return measure(cases, repeats, say=lambda *a: None)


if __name__ == "__main__":  # pragma: no cover
    for row in env_rows():
        print(row)
