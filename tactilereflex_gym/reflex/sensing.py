"""What the grasp supervisor accepts as usable sensing: frame-pair and gripper-state checks that
return a fault code instead of raising (the supervisor then fails safe), and stale-frame detection.

:mod:`tactilereflex_gym.reflex.frames` is the raising counterpart for callers that want bad input
to stop them.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from tactilereflex_gym.reflex.faults import FAULT_GARBAGE, FAULT_GRIPPER_STATE, FAULT_MISMATCH, FAULT_MISSING

logger = logging.getLogger(__name__)

ERR_SENSING = "unusable sensing: {fault} ({detail})"

Frames = tuple[np.ndarray, np.ndarray]
_NAN = float("nan")


class SensingError(RuntimeError):
    """Sensing the supervisor cannot start from (no tactile reference, no gripper state)."""

    def __init__(self, fault: str, detail: str) -> None:
        super().__init__(ERR_SENSING.format(fault=fault, detail=detail))
        self.fault = fault
        self.detail = detail


def check_frames(frames: Any, ref_shape: tuple[int, int] | None = None) -> tuple[Frames | None, str, str]:
    """``(frames, fault code, detail)``: the pair and ``""`` when usable, else None and why."""
    if frames is None or not isinstance(frames, (tuple, list)) or len(frames) != 2:
        return None, FAULT_MISSING, f"got {type(frames).__name__}, expected a (left, right) pair"
    left, right = frames
    for side, img in (("left", left), ("right", right)):
        if img is None:
            return None, FAULT_MISSING, f"{side} frame is None"
        if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim != 2 or img.size == 0:
            desc = f"{type(img).__name__} {getattr(img, 'dtype', '')} {getattr(img, 'shape', '')}"
            return None, FAULT_GARBAGE, f"{side} frame is {desc}, expected uint8 (H, W)"
    if left.shape != right.shape:
        return None, FAULT_MISMATCH, f"left {left.shape} vs right {right.shape}"
    if ref_shape is not None and left.shape != ref_shape:
        return None, FAULT_MISMATCH, f"frames {left.shape} vs reference {ref_shape}"
    return (left, right), "", ""


def check_gripper_state(measured: Any) -> tuple[tuple[float, float], str]:
    """``((stroke, effort), fault code)``; the code is ``""`` for two finite numbers."""
    try:
        p, e = (float(v) for v in measured)
    except (TypeError, ValueError):
        return (_NAN, _NAN), FAULT_GRIPPER_STATE
    if not (math.isfinite(p) and math.isfinite(e)):
        return (p, e), FAULT_GRIPPER_STATE
    return (p, e), ""


class StaleFrames:
    """Counts bit-identical consecutive frame pairs; ``limit`` repeats in a row mean a frozen camera.

    ``limit=None`` counts but never reports (noise-free simulated sensors repeat legitimately).
    """

    def __init__(self, limit: int | None) -> None:
        self.limit = limit
        self.reset(None)

    def reset(self, frames: Frames | None) -> None:
        """Start over; ``frames`` (e.g. the reference pair) is what the next pair is compared with."""
        self.repeats = 0
        self._prev = frames

    def forget(self) -> None:
        """Drop the previous pair (it was not kept) without resetting the count."""
        self._prev = None

    def stale(self, frames: Frames) -> bool:
        """Whether ``frames`` completes ``limit`` or more repeats of one pair."""
        prev = self._prev
        same = prev is not None and np.array_equal(prev[0], frames[0]) and np.array_equal(prev[1], frames[1])
        self.repeats = self.repeats + 1 if same else 0
        if not same:
            # a camera driver may reuse its buffers: keep our own copy to compare with
            self._prev = (frames[0].copy(), frames[1].copy())
        if self.limit is not None and self.repeats >= self.limit:
            if self.repeats == self.limit:
                logger.warning("tactile frames unchanged for %d cycles: camera frozen, failing safe", self.repeats)
            return True
        return False
