"""Fault codes of the grasp supervisor: why a cycle fell back to the fail-safe.

A cycle reports every code that applies, joined with ``+`` (``SupervisorStep.fault``); the wrapper
logs them as ``info["reflex"]["fault"]`` and the telemetry CSV as the ``fault`` column.
"""

FAULT_COMMAND = "invalid_gripper_command"
"""The policy's stroke or effort is NaN, inf or outside the gripper's ranges: the last command is held."""
FAULT_MISSING = "missing_frames"
"""No frame pair (None, the camera read raised, a frame is None)."""
FAULT_GARBAGE = "garbage_frames"
"""Frames that are not uint8 (H, W) images, or a reading the reflex must not act on (implausible
image, non-finite proxy value)."""
FAULT_MISMATCH = "mismatched_frames"
"""Left and right frames, or frames and the reference, differ in shape."""
FAULT_FROZEN = "frozen_frames"
"""The same bit-identical frame pair ``stale_limit`` more times in a row: a stuck camera."""
FAULT_PROXIES = "proxy_error"
"""The tactile proxies raised on the frames."""
FAULT_GRIPPER_STATE = "bad_gripper_state"
"""The measured gripper state is not two finite numbers (dead link)."""
FAULT_REFLEX_OUTPUT = "reflex_output_not_finite"
"""The cycle produced a non-finite command: the last command is held."""
FAULT_REFLEX = "reflex_core_fault"
"""The controller held its last command (``ReflexCommand.fault``); should not happen behind the
supervisor's own sensing checks."""
