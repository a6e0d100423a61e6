"""High-level policies: trajectory replay, scripted pour, teleoperation, SB3 models, behaviour cloning.

Every policy has ``reset(seed=None)`` and ``act(obs, info=None) -> np.ndarray`` returning the env's
``Box(8)`` action ``[arm 6, stroke m, effort counts]``; put ``tactilereflex_gym.wrappers.TactileReflexWrapper`` beneath
the env and the reflex rewrites the gripper part. See docs/learning.md.
"""

from typing import Any

from .actions import ActionMapping, NormalizedActionWrapper
from .observations import PolicyObservation, PolicyObservationWrapper
from .sb3_policy import SB3Policy
from .scripted_pour import ScriptedPourPolicy, TiltProfile
from .teleop import KeyboardTeleop, SixDofTeleop, TeleopCommand
from .trajectory import JointTrajectory, TrajectoryPolicy, TrajectoryRecorder

__all__ = [
    "ActionMapping",
    "BCPolicy",
    "JointTrajectory",
    "KeyboardTeleop",
    "NormalizedActionWrapper",
    "PolicyObservation",
    "PolicyObservationWrapper",
    "SB3Policy",
    "ScriptedPourPolicy",
    "SixDofTeleop",
    "TeleopCommand",
    "TiltProfile",
    "TrajectoryPolicy",
    "TrajectoryRecorder",
]


def __getattr__(name: str) -> Any:
    # BCPolicy pulls in torch: import it only when asked for.
    if name == "BCPolicy":
        from .bc import BCPolicy

        return BCPolicy
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
