"""RL baselines (stable-baselines3 PPO, SAC, TD3) framed as one-step bandits, ask/tell.

The bandit: ``n_envs`` parallel one-step episodes (a native SB3 ``VecEnv``); observation a
constant ``[0.0]``; action in ``[-1, 1]^d`` is the point, mapped to the cube by
``u = (clip(a, -1, 1) + 1) / 2``; every episode is one step. One vector step of the agent is one
ask of ``n_envs`` rows (default 8), so the objective is called with batches, and the hand-off
and random-state swaps below are paid once per batch.

Reward. The raw ``-cost`` spans 1e-3..2e9 on the task (good gains to diverged ones): a value
net cannot fit it, and PPO's clipped total gradient norm is then spent on the value loss. The
reward is ``-(log(max(c, 1e-300)) - m) / s``: minus the log cost standardised by the mean ``m``
and standard deviation ``s`` of the log costs of the first ask (``s = 1`` if that batch is
flat), frozen afterwards so that rewards in SAC/TD3's replay buffer stay comparable. The log makes
one decade of cost one unit of reward whatever the units (costs are assumed > 0; the task's
are); with uniform first points ``s`` is ~0.3-1, so rewards start O(1) and grow by ~2-3 per
decade of improvement.

Inverted control. SB3 runs its own loop, so ``model.learn`` runs in a worker thread
(:class:`optimizers._inverted.InvertedLoop`, shared with the plug-in adapters) and the env's
``step_wait`` hands the actions to ``ask()`` through a queue and blocks until ``tell()``
supplies the rewards. ``tell`` then waits until the worker has produced the next actions, so the
worker only ever runs while the caller is blocked inside ``ask``/``tell`` (this makes runs
deterministic and lets us swap global random state, below).

Threads: the last ``tell`` of the budget, ``close()``, leaving a ``with`` block or garbage
collection send a private stop message; ``step_wait`` raises a private exception that
``learn()`` propagates and the worker catches; the worker is joined. No thread outlives the
optimizer (tested with ``threading.active_count()``); the worker is a normal (non-daemon)
thread, and live workers are also stopped at interpreter shutdown.

Global random state. SB3 seeds and draws from Python's ``random``, numpy's global generator
(e.g. replay-buffer sampling, action noise) and torch's global generator. We give SB3 its own
copies: around every stretch of worker execution the caller's ``random``/``numpy``/``torch``
global states are saved, the optimizer's are installed, and afterwards the caller's are
restored (and torch's intra-op thread count is set to 1 meanwhile): an
:class:`optimizers._sandbox.RNGSandbox`. So the caller's global
generators are unchanged by a run, and same seed -> same asks whatever the caller draws. The
SB3 seed is drawn from ``self.rng``. The swap costs ~0.2 ms (numpy's ``get_state`` /
``set_state`` dominate), once per batch.

Save/restore: these optimizers cannot be pickled (a live thread); use
``optimizers.replay(factory, log)`` (same seed, logged costs fed back, asks checked equal).

Hyper-parameters, for a bandit of a few hundred to a few thousand evaluations (2000 on the
task). All: nets ``(32, 32)`` (the "state" is constant: the nets only map a constant to an
action distribution and a scalar value), ``lr = 1e-3``, ``gamma = 0``. PPO: rollout
``n_steps = 32`` evaluations (4 vector steps of 8; SB3's default 2048 would exceed the budget),
minibatch 16, 4 epochs -> ~60 policy updates per 2000 evaluations; ``log_std_init = -1`` (std
0.37 in action units, so the first rollouts do not pile on the faces of the cube). SAC/TD3:
``learning_starts = min(100, budget // 10)`` uniform points, then one gradient step per
evaluation (``train_freq = 1`` vector step of 8, ``gradient_steps = 8``), minibatch 64. Fewer
steps are cheaper but learn less: on 4 x the 12-D shifted sphere at budget 2000 (median of 5
seeds) SAC reached 0.67 / 0.24 / 0.017 and TD3 0.67 / 0.31 / 0.039 with 2 / 4 / 8 steps per
vector step (random search 1.16), so the gradient steps are the learning and stay; what was
cut is the per-point overhead around them (batched asks). SAC's entropy
coefficient starts at 0.05 (SB3's 1.0 keeps the policy near maximum entropy -- random search --
for the whole budget, since ``log alpha`` moves ~``lr`` per step); TD3 exploration noise std 0.1.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass

import numpy as np

from ._inverted import InvertedLoop
from ._sandbox import RNGSandbox
from .base import Optimizer, check_int, check_range

__all__ = ["RLParams", "SB3Bandit", "make_bandit_env", "make_bandit_vec_env", "log_reward"]

_EXTRA_MSG = ("stable-baselines3 is needed for the RL optimizers: "
              "pip install 'quad-att-env[rl]'")


def make_bandit_env(dim: int, step_fn):
    """One-step bandit env; ``step_fn(action) -> reward`` (blocks in the RL optimizers)."""
    import gymnasium as gym  # noqa: PLC0415
    from gymnasium import spaces  # noqa: PLC0415

    class BanditEnv(gym.Env):
        """Constant observation [0.0]; action in [-1, 1]^d is the point; reward = -cost;
        one step per episode."""

        metadata = {"render_modes": []}

        def __init__(self):
            self.observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)
            self.action_space = spaces.Box(-1.0, 1.0, (dim,), np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return np.zeros(1, np.float32), {}

        def step(self, action):
            reward = step_fn(np.asarray(action, dtype=float))
            return np.zeros(1, np.float32), float(reward), True, False, {}

    return BanditEnv()


def make_bandit_vec_env(dim: int, n_envs: int, step_fn):
    """``n_envs`` one-step bandits as one SB3 ``VecEnv``; ``step_fn(actions (n, d)) -> rewards
    (n,)`` (blocks in the RL optimizers)."""
    from gymnasium import spaces  # noqa: PLC0415
    from stable_baselines3.common.vec_env import VecEnv  # noqa: PLC0415

    obs = np.zeros((n_envs, 1), np.float32)

    class BanditVecEnv(VecEnv):
        """Constant observation [0.0]; actions in [-1, 1]^d are the points; one step per
        episode (every step is done, the terminal observation is the constant)."""

        render_mode = None

        def __init__(self):
            super().__init__(n_envs, spaces.Box(0.0, 1.0, (1,), np.float32),
                             spaces.Box(-1.0, 1.0, (dim,), np.float32))
            self._actions = None

        def reset(self):
            return obs.copy()

        def step_async(self, actions):
            self._actions = np.asarray(actions, dtype=float)

        def step_wait(self):
            rewards = np.asarray(step_fn(self._actions), dtype=np.float32)
            infos = [{"terminal_observation": obs[0].copy(), "TimeLimit.truncated": False}
                     for _ in range(n_envs)]
            return obs.copy(), rewards, np.ones(n_envs, bool), infos

        def close(self):
            pass

        def get_attr(self, attr_name, indices=None):
            return [getattr(self, attr_name)] * len(self._get_indices(indices))

        def set_attr(self, attr_name, value, indices=None):
            setattr(self, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [None] * len(self._get_indices(indices))

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._get_indices(indices))

        def _get_indices(self, indices):
            if indices is None:
                return range(n_envs)
            return [indices] if isinstance(indices, int) else list(indices)

    return BanditVecEnv()


def log_reward(costs, m: float, s: float) -> np.ndarray:
    """Reward ``-(log(max(c, 1e-300)) - m) / s`` (see the module docstring)."""
    return -(np.log(np.maximum(np.asarray(costs, dtype=float), 1e-300)) - m) / s


@dataclass(frozen=True)
class RLParams:
    algo: str = "ppo"             # "ppo" | "sac" | "td3"
    hidden: tuple = (32, 32)      # MLP hidden sizes (policy and value/critic)
    learning_rate: float = 1e-3
    n_envs: int = 8               # bandits per vector step = rows per ask
    n_steps: int = 32             # PPO rollout length, evaluations (a multiple of n_envs)
    batch_size: int = 0           # 0 -> PPO 16, SAC/TD3 64
    n_epochs: int = 4             # PPO epochs per rollout
    log_std_init: float = -1.0    # PPO initial log std (action units)
    learning_starts: int = -1     # SAC/TD3; -1 -> min(100, budget // 10)
    gradient_steps: int = 0       # SAC/TD3 gradient steps per vector step; 0 -> n_envs (one
                                  # per evaluation)
    ent_coef_init: float = 0.05   # SAC initial entropy coefficient (auto-tuned from there)
    action_noise: float = 0.1     # TD3 Gaussian exploration noise std (action units)
    reward: str = "log"           # "log" (standardised -log cost) | "raw" (-cost, for comparison)

    def __post_init__(self):
        if self.algo not in ("ppo", "sac", "td3"):
            raise ValueError(f"algo must be 'ppo', 'sac' or 'td3', got {self.algo!r}")
        if not (isinstance(self.hidden, tuple) and self.hidden
                and all(isinstance(h, int) and h >= 1 for h in self.hidden)):
            raise ValueError(f"hidden must be a non-empty tuple of ints >= 1, got {self.hidden!r}")
        check_range("learning_rate", self.learning_rate, 0, None, lo_open=True)
        for k, lo in (("n_envs", 1), ("n_steps", 2), ("batch_size", 0), ("n_epochs", 1),
                      ("learning_starts", -1), ("gradient_steps", 0)):
            check_int(k, getattr(self, k), lo)
        check_range("log_std_init", self.log_std_init, -20, 2)
        check_range("ent_coef_init", self.ent_coef_init, 0, None, lo_open=True)
        check_range("action_noise", self.action_noise, 0, None)
        if self.reward not in ("log", "raw"):
            raise ValueError(f"reward must be 'log' or 'raw', got {self.reward!r}")


class SB3Bandit(Optimizer):
    """A stable-baselines3 agent on the one-step bandit; see the module docstring."""

    picklable = False

    def __init__(self, dim, budget, seed=None, **params):
        p = RLParams(**params)
        super().__init__(dim, budget, seed)
        if importlib.util.find_spec("stable_baselines3") is None:
            raise ImportError(_EXTRA_MSG)
        self.params = p
        self.sb3_seed = int(self.rng.integers(1, 2**31 - 1))
        self._sandbox = RNGSandbox(self.sb3_seed, torch=True, torch_threads=1)
        self._loop: InvertedLoop | None = None
        self.model = None
        self.reward_m: float | None = None      # log-cost standardisation, set at first tell
        self.reward_s = 1.0

    @property
    def batch_size(self):
        return self.params.n_envs

    def __getstate__(self):
        raise TypeError(f"{type(self).__name__} cannot be pickled (it drives a live SB3 thread); "
                        "save the evaluation log and use optimizers.replay(factory, log)")

    # -------------------------------------------------------------------- worker
    def _build_model(self, step_fn):
        import stable_baselines3 as sb3  # noqa: PLC0415

        p = self.params
        n = p.n_envs
        env = make_bandit_vec_env(self.dim, n, step_fn)
        net = list(p.hidden)
        common = dict(learning_rate=p.learning_rate, seed=self.sb3_seed, device="cpu",
                      verbose=0)
        if p.algo == "ppo":
            # rollout in vector steps of n evaluations, at least 2 evaluations
            steps = max(1, min(p.n_steps, max(2, self.budget)) // n)
            if steps * n < 2:
                steps = 2
            bs = min(p.batch_size or 16, steps * n)
            if (steps * n) % bs:
                bs = steps * n          # SB3 warns when the rollout is not a multiple of bs
            model = sb3.PPO("MlpPolicy", env, n_steps=steps, batch_size=bs,
                            n_epochs=p.n_epochs, gamma=0.0, gae_lambda=1.0,
                            policy_kwargs=dict(net_arch=dict(pi=net, vf=net),
                                               log_std_init=p.log_std_init), **common)
            total = self.budget + 2 * steps * n + 1
        else:
            starts = p.learning_starts if p.learning_starts >= 0 else min(100, self.budget // 10)
            kw = dict(buffer_size=self.budget + n + 1, learning_starts=starts,
                      batch_size=p.batch_size or 64, train_freq=1,
                      gradient_steps=p.gradient_steps or n, gamma=0.0,
                      policy_kwargs=dict(net_arch=net), **common)
            if p.algo == "sac":
                model = sb3.SAC("MlpPolicy", env, ent_coef=f"auto_{p.ent_coef_init!r}", **kw)
            else:
                from stable_baselines3.common.noise import NormalActionNoise  # noqa: PLC0415

                noise = NormalActionNoise(np.zeros(self.dim), np.full(self.dim, p.action_noise))
                model = sb3.TD3("MlpPolicy", env, action_noise=noise, **kw)
            total = self.budget + 2 * n + 1
        return model, total

    def _start(self):
        # the worker holds the loop and the model, never self: a dropped optimizer is still
        # collected (and its __del__ stops the worker)
        run = {}
        self._loop = loop = InvertedLoop(
            lambda step: run["model"].learn(total_timesteps=run["total"]),
            name=f"sb3-{self.params.algo}", sandbox=self._sandbox)
        with self._sandbox:          # the model draws its initial weights from the globals
            self.model, run["total"] = self._build_model(loop._step)
        run["model"] = self.model

    def _wait_action(self) -> np.ndarray:
        a = self._loop.request()
        if a is None:
            raise RuntimeError(f"SB3 {self.params.algo} learn() ended before the budget "
                               f"({self.n_evals}/{self.budget} evaluations)") from self._loop.error
        return a

    # -------------------------------------------------------------------- ask / tell
    def _ask(self):
        if self._loop is None:
            self._start()
        a = self._wait_action()
        return (np.clip(a, -1.0, 1.0) + 1.0).reshape(-1, self.dim) / 2.0

    def _tell(self, U, costs):
        # ---- last evaluation: stop the worker instead of sending the rewards -------------
        if self.n_evals >= self.budget:
            self.close()
            return
        # ---- reward: -log cost standardised on the first batch (module docstring) --------
        if self.params.reward == "raw":
            rewards = -costs
        else:
            if self.reward_m is None:
                logs = np.log(np.maximum(costs, 1e-300))
                self.reward_m = float(logs.mean())
                sd = float(logs.std())
                self.reward_s = sd if sd > 0.0 else 1.0
            rewards = log_reward(costs, self.reward_m, self.reward_s)
        # ---- let the worker run to its next actions --------------------------------------
        self._loop.reply(rewards)

    def tell(self, U, costs) -> None:
        super().tell(U, costs)
        if self.n_evals >= self.budget:   # also after a truncated last batch (no _tell)
            self.close()

    def close(self) -> None:
        """Stop and join the SB3 worker thread (idempotent)."""
        if self._loop is not None:
            self._loop.close()
        if not self._stop_reason:
            self._stop_reason = "budget" if self.n_evals >= self.budget else "closed"

    def __del__(self):
        try:
            if getattr(self, "_loop", None) is not None:
                self.close()
        except Exception:  # noqa: BLE001 - never raise from __del__
            pass
