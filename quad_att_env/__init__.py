"""quad_att_env: the Ding & Li (2020) quadrotor attitude loop as a fast, verified benchmark.

Public API::

    task = quad_att_env.make_task("paper-step")        # or "paper-cosine", with overrides
    costs = task.evaluate(gains)                        # gains (B, 12) -> costs (B,)
    result = task.simulate(quad_att_env.paper_gains("nftsmc-leso"))
    env = gymnasium.make("QuadAttitude-v0")             # after `import quad_att_env`
"""
from ._version import __version__
from .gusts import GUST_LAWS, GustSpec
from .params import CONTROLLERS, PAPER_PARAMS, QuadParams, gain_layout, paper_gains
from .references import REFERENCES
from .sim import EpisodeResult, SimConfig, Simulator
from .space import Space
from .tasks import Task, available_tasks, make_task

__all__ = [
    "__version__", "CONTROLLERS", "GUST_LAWS", "REFERENCES", "PAPER_PARAMS", "EpisodeResult",
    "GustSpec",
    "QuadParams", "SimConfig", "Simulator", "Space", "Task", "available_tasks", "gain_layout",
    "make_task", "paper_gains",
]


def _register() -> None:
    from gymnasium.envs.registration import register, registry

    # One id. No fixed max_episode_steps: the env truncates itself at its horizon (horizon /
    # control_period steps, whatever gym.make is given) and reports that length in its spec.
    # The failure rule is the env's default, the bounded ITSE price of a loss of control
    # (docs/model.md #26); the earlier 1e9 rank penalty is gym.make(..., failure="rank").
    # No other version is registered: Gymnasium warns on v0 as soon as a v1 exists.
    if "QuadAttitude-v0" not in registry:
        register(
            id="QuadAttitude-v0",
            entry_point="quad_att_env.env:QuadAttitudeEnv",
            vector_entry_point="quad_att_env.env:QuadAttitudeVectorEnv",
        )


_register()
