"""High-level policies: trajectory replay, scripted pour, teleoperation, SB3 models, behaviour cloning.

Every policy has ``reset(seed=None)`` and ``act(obs, info=None) -> np.ndarray`` returning the env's
``Box(8)`` action ``[arm 6, stroke m, effort counts]``; put ``wrappers.TactileReflexWrapper`` beneath
the env and the reflex rewrites the gripper part. See docs/learning.md.
"""

from .actions import ActionMapping, NormalizedActionWrapper
from .observations import PolicyObservation, PolicyObservationWrapper
from .sb3_policy import SB3Policy
from .trajectory import JointTrajectory, TrajectoryPolicy, TrajectoryRecorder

__all__ = [
    "ActionMapping",
    "JointTrajectory",
    "NormalizedActionWrapper",
    "PolicyObservation",
    "PolicyObservationWrapper",
    "SB3Policy",
    "TrajectoryPolicy",
    "TrajectoryRecorder",
]
