"""Read an env's shipped demonstration (``PourEnv.demo_trajectory()``) as a :class:`JointTrajectory`."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from .trajectory import ERR_DEMO_FORMAT, JointTrajectory, as_joint_trajectory

__all__ = ["ERR_DEMO_FORMAT", "ERR_NO_DEMO", "as_joint_trajectory", "demo_trajectory_of", "mujoco_model_data"]

ERR_NO_DEMO = (
    "{env} has no demo_trajectory(): the residual action mode, TrajectoryPolicy on the shipped demo "
    "and record_demos need an env that ships one (TactileReflex/Pour-v0 does)"
)

def mujoco_model_data(env: gym.Env) -> tuple[Any, Any]:
    """``(MjModel, MjData)`` of a MuJoCo env (``env.model``/``env.data`` or ``env.world.model``/``.data``)."""
    base = env.unwrapped
    for holder in (base, getattr(base, "world", None)):
        model, data = getattr(holder, "model", None), getattr(holder, "data", None)
        if model is not None and data is not None:
            return model, data
    return None, None


def demo_trajectory_of(env: gym.Env, **kwargs: Any) -> JointTrajectory:
    """``env.unwrapped.demo_trajectory(**kwargs)`` converted by :func:`as_joint_trajectory`."""
    fn = getattr(env.unwrapped, "demo_trajectory", None)
    if not callable(fn):
        raise AttributeError(ERR_NO_DEMO.format(env=env.unwrapped))
    return as_joint_trajectory(fn(**kwargs))
