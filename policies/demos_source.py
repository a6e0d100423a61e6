"""Read an env's shipped demonstration (``PourEnv.demo_trajectory()``) as a :class:`JointTrajectory`."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from tactilereflex_gym.contract import EFFORT_MAX, STROKE_MAX_M

from .trajectory import JointTrajectory

ERR_NO_DEMO = (
    "{env} has no demo_trajectory(): the residual action mode, TrajectoryPolicy on the shipped demo "
    "and record_demos need an env that ships one (TactileReflex/Pour-v0 does)"
)
ERR_DEMO_FORMAT = "cannot read the env's demo trajectory: {reason}"

_INTENT_OPEN = ("open", "release", "idle")


def _field(obj: Any, *names: str) -> Any:
    for n in names:
        if isinstance(obj, Mapping) and n in obj:
            return obj[n]
        if hasattr(obj, n):
            return getattr(obj, n)
    return None


def as_joint_trajectory(demo: Any, nominal_effort: float = 1200.0) -> JointTrajectory:
    """Convert what an env ships as its demonstration into a :class:`JointTrajectory`.

    Accepts a JointTrajectory, or any mapping/object with times (``t``/``times``), joint targets
    (``q``/``qpos``/``joint_targets``) and gripper commands as ``stroke`` + ``effort`` arrays, a
    ``gripper`` (N, 2) array, or string ``intent``/``gripper_intent`` labels (``"open"`` -> fully open,
    effort 0; anything else, e.g. ``"grasp"``/``"hold"`` -> closed at ``nominal_effort``).
    """
    if isinstance(demo, JointTrajectory):
        return demo
    t = _field(demo, "t", "times", "time")
    q = _field(demo, "q", "qpos", "joint_targets", "joints")
    if t is None or q is None:
        raise ValueError(ERR_DEMO_FORMAT.format(reason=f"no times/joint targets in {type(demo).__name__}"))
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    stroke, effort = _field(demo, "stroke", "stroke_m"), _field(demo, "effort", "effort_counts")
    grip = _field(demo, "gripper")
    intents = _field(demo, "intent", "intents", "gripper_intent", "gripper_intents")
    if stroke is None and grip is not None and np.ndim(grip) == 2:
        g = np.asarray(grip, dtype=np.float64)
        stroke, effort = g[:, 0], g[:, 1]
    elif stroke is None and intents is not None:
        labels = [str(x).lower() for x in intents]
        is_open = np.array([lab in _INTENT_OPEN for lab in labels])
        stroke = np.where(is_open, STROKE_MAX_M, 0.0)
        effort = np.where(is_open, 0.0, nominal_effort)
    if stroke is None or effort is None:
        raise ValueError(ERR_DEMO_FORMAT.format(reason="no gripper commands or intents"))
    meta = dict(_field(demo, "meta") or {})
    meta.setdefault("source", "env.demo_trajectory")
    return JointTrajectory(
        t - t[0],
        np.asarray(q, dtype=np.float64),
        np.clip(np.asarray(stroke, dtype=np.float64), 0.0, STROKE_MAX_M),
        np.clip(np.asarray(effort, dtype=np.float64), 0.0, EFFORT_MAX),
        meta=meta,
    )


def control_hz_of(env: gym.Env, default: float = 12.0) -> float:
    """The env's control rate: ``control_hz`` if declared, else ``1 / control_dt``, else ``default``."""
    base = env.unwrapped
    hz = getattr(base, "control_hz", None)
    if hz is None and getattr(base, "control_dt", None):
        hz = 1.0 / float(base.control_dt)
    return float(hz) if hz else float(default)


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
