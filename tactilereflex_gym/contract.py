"""The gripper/tactile contract shared by the MuJoCo and the real-robot envs.

An env that the :class:`tactilereflex_gym.wrappers.TactileReflexWrapper` can sit on declares, on its unwrapped
instance:

* ``gripper_tactile_contract``: a :class:`GripperTactileContract` saying where the gripper
  command sits in the flat ``Box`` action and where the tactile images sit in the observation;
* ``tactile_frames() -> (left, right)``: the latest full-resolution grayscale uint8 frames
  (H, W), image y axis along gravity when the gripper is upright;
* ``gripper_state() -> (stroke_m, effort_counts)``: the latest measured gripper opening and effort.

Actions are ``[arm command (arm_dim values), stroke position (m), effort (counts)]``.

Every env also states its control rate: ``control_hz``, or ``control_dt`` in seconds (read with
:func:`control_hz_of`), and reports ``info["is_success"]``: True or False when it knows whether the
task succeeded, None when it cannot know (a real-robot episode nobody labelled). Read it with
:func:`episode_success` and aggregate with :func:`success_rate`, which keep unknown apart from failure.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

STROKE_MAX_M = 0.07
"""Widest opening of the Piper gripper (m)."""
EFFORT_MAX = 5000.0
"""Largest Piper gripper effort (counts of 0.001 N*m)."""
DEFAULT_CONTROL_HZ = 12.0
"""The paper's control rate (~12 Hz), the default of every env here."""
PIPER_JOINT_LIMITS_RAD = (
    (-2.6179, 2.6179),
    (0.0, 3.14),
    (-2.967, 0.0),
    (-1.745, 1.745),
    (-1.22, 1.22),
    (-2.09439, 2.09439),
)
"""Joint limits of the Piper (piper_sdk's C_PiperParamManager / JointCtrl docs), radians: the sim arm
and the real env share them, so both have the same action space."""
PIPER_HOME_QPOS = (0.0, 1.2394968704395724, -0.1293113420836361, 0.0, -1.0229189975418538, 0.0)
"""Where both envs reset the arm (rad, piper_sdk's joint zero of firmware S-V1.6-3 and later,
``dh_is_offset = 1``): the grip centre 0.30 m in front of the base and 0.20 m above it (flange at
(185, 0, 200) mm), approach axis horizontal along base x, the sensors' image y along gravity, the
gripper open. It is the sim's inverse kinematics for that grip pose (``sim.scene.solve_home_qpos``,
which a test checks against these numbers), so a policy trained in simulation starts on the robot
where it started in training."""

ERR_CONTROL_HZ = "control_hz={value!r} must be a finite number > 0"
ERR_NO_CONTRACT = (
    "{env} does not declare the gripper/tactile contract: it needs a `gripper_tactile_contract` "
    "attribute (tactilereflex_gym.contract.GripperTactileContract) and the methods {missing}. "
    "See tactilereflex_gym/contract.py."
)


@dataclass(frozen=True)
class GripperTactileContract:
    arm_dim: int = 6
    """Number of arm command values at the start of the action."""
    stroke_index: int = 6
    """Index of the gripper stroke position (m) in the action."""
    effort_index: int = 7
    """Index of the gripper effort (counts) in the action."""
    stroke_range: tuple[float, float] = (0.0, STROKE_MAX_M)
    effort_range: tuple[float, float] = (0.0, EFFORT_MAX)
    tactile_key: str = "tactile"
    """Observation key of the (2, h, w) uint8 tactile images given to the policy."""
    gripper_key: str = "gripper"
    """Observation key of the measured (stroke m, effort counts)."""


@runtime_checkable
class SupportsGripperTactile(Protocol):
    gripper_tactile_contract: GripperTactileContract

    def tactile_frames(self) -> tuple[np.ndarray, np.ndarray]: ...

    def gripper_state(self) -> tuple[float, float]: ...


def missing_contract_parts(env: object) -> list[str]:
    """Names of the contract members ``env`` lacks (empty when it complies)."""
    missing = []
    if not isinstance(getattr(env, "gripper_tactile_contract", None), GripperTactileContract):
        missing.append("gripper_tactile_contract")
    for name in ("tactile_frames", "gripper_state"):
        if not callable(getattr(env, name, None)):
            missing.append(f"{name}()")
    return missing


def check_control_hz(hz: Any) -> float:
    """``hz`` as a float; ``ValueError`` (:data:`ERR_CONTROL_HZ`) unless it is a finite number > 0."""
    if isinstance(hz, bool) or not isinstance(hz, numbers.Real) or not math.isfinite(hz) or hz <= 0:
        raise ValueError(ERR_CONTROL_HZ.format(value=hz))
    return float(hz)


def control_hz_of(env: Any, default: float | None = DEFAULT_CONTROL_HZ) -> float | None:
    """The control rate of ``env`` (its unwrapped instance): ``control_hz``, else ``1 / control_dt``,
    else ``default`` (None lets the caller say that the env declares no rate)."""
    base = getattr(env, "unwrapped", env)
    hz = getattr(base, "control_hz", None)
    dt = getattr(base, "control_dt", None)
    if hz is None and isinstance(dt, numbers.Real) and not isinstance(dt, bool) and dt > 0:
        hz = 1.0 / dt
    if hz is None:
        return None if default is None else float(default)
    return check_control_hz(hz)



def episode_success(info: dict[str, Any]) -> bool | None:
    """``info["is_success"]`` as a bool, or None when the env does not know (or does not say)."""
    value = info.get("is_success")
    return None if value is None else bool(value)


def success_rate(outcomes: Iterable[bool | None]) -> float:
    """Share of successes among the episodes whose outcome is known; NaN when none is known."""
    known = [bool(v) for v in outcomes if v is not None]
    return sum(known) / len(known) if known else math.nan
