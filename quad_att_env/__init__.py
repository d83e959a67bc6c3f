"""quad_att_env: the Ding & Li (2020) quadrotor attitude loop as a fast, verified benchmark.

Public API::

    task = quad_att_env.make_task("paper-step")        # or "paper-cosine", with overrides
    costs = task.evaluate(gains)                        # gains (B, 12) -> costs (B,)
    result = task.simulate(quad_att_env.paper_gains("nftsmc-leso"))
    env = gymnasium.make("QuadAttitude-v1")             # after `import quad_att_env`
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

    # No fixed max_episode_steps: the env truncates itself at its horizon (horizon /
    # control_period steps, whatever gym.make is given) and reports that length in its spec.
    # v1: the loss-of-control rule and the bounded ITSE penalty (the defaults, docs/model.md
    # #26); v0: the 1e9 rank penalty and no loss rule, kept for reproducibility.
    for env_id, kwargs in (("QuadAttitude-v0", {"failure": "rank"}),
                           ("QuadAttitude-v1", {"failure": "bounded"})):
        if env_id in registry:
            continue
        register(
            id=env_id,
            entry_point="quad_att_env.env:QuadAttitudeEnv",
            vector_entry_point="quad_att_env.env:QuadAttitudeVectorEnv",
            kwargs=kwargs,
        )


_register()
