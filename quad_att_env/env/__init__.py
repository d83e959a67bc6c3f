"""Gymnasium environments over the compiled closed loop: gain scheduling or direct torque control.

:class:`QuadAttitudeEnv` is one episode of a :class:`~quad_att_env.tasks.Task`;
:class:`QuadAttitudeVectorEnv` steps N of them in one kernel call. Neither re-implements any
dynamics: both drive the task's :class:`~quad_att_env.sim.Simulator` state with the same
compiled kernel as ``task.evaluate``, so a constant ``gains`` action returns exactly minus the
task cost of that gain vector for the episode's gust seed.

Modules: :mod:`.layout` (constants and named offsets), :mod:`.compiled` (numba step helpers),
:mod:`.setup` (task, spaces and checks shared by both envs), :mod:`.single`, :mod:`.vector`.
"""
from .layout import ACTION_MODES, OBS_DIM, OBS_NAMES, SEED_HIGH
from .single import QuadAttitudeEnv
from .vector import QuadAttitudeVectorEnv

__all__ = ["ACTION_MODES", "OBS_DIM", "OBS_NAMES", "SEED_HIGH", "QuadAttitudeEnv",
           "QuadAttitudeVectorEnv"]
