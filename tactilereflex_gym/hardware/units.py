"""The one place where env units (m, rad, effort counts) become the SDK's integers and back.

SDK integers: stroke in 0.001 mm, joint angles in 0.001 deg, effort in 0.001 N*m (0-5000).
Every command is clipped to the configured limits; the caller gets told what was clipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

STROKE_COUNTS_PER_M = 1_000_000  # 0.001 mm
JOINT_COUNTS_PER_RAD = 180_000.0 / math.pi  # 0.001 deg
EFFORT_SDK_MAX = 5000


ERR_NONFINITE = "{what} contains NaN or inf ({value!r}); refusing to command it (the gripper holds instead)"


@dataclass(frozen=True)
class Clipped:
    """What a conversion had to clip (True = the requested value was outside the limits)."""

    arm: tuple[bool, ...] = ()
    stroke: bool = False
    effort: bool = False

    @property
    def any(self) -> bool:
        return bool(any(self.arm) or self.stroke or self.effort)

    def to_dict(self) -> dict:
        return {"arm": list(self.arm), "stroke": self.stroke, "effort": self.effort, "any": self.any}


def stroke_to_sdk(stroke_m: float) -> int:
    return int(round(float(stroke_m) * STROKE_COUNTS_PER_M))


def stroke_from_sdk(counts: int) -> float:
    return float(counts) / STROKE_COUNTS_PER_M


def joint_to_sdk(q_rad: float) -> int:
    return int(round(float(q_rad) * JOINT_COUNTS_PER_RAD))


def joint_from_sdk(counts: int) -> float:
    return float(counts) / JOINT_COUNTS_PER_RAD


def effort_to_sdk(effort: float) -> int:
    """Effort counts as the SDK's int (it raises on floats and on values outside 0-5000)."""
    return int(min(max(round(float(effort)), 0), EFFORT_SDK_MAX))


def clip_gripper(
    stroke_m: float, effort: float, stroke_range: tuple[float, float], effort_range: tuple[float, float]
) -> tuple[float, float, bool, bool]:
    """Clip a gripper command; returns (stroke, effort, stroke_clipped, effort_clipped)."""
    if not (math.isfinite(stroke_m) and math.isfinite(effort)):
        raise ValueError(ERR_NONFINITE.format(what="gripper command", value=(stroke_m, effort)))
    s = min(max(stroke_m, stroke_range[0]), stroke_range[1])
    e = min(max(effort, effort_range[0]), effort_range[1])
    return s, e, s != stroke_m, e != effort


def clip_joints(
    q: np.ndarray, limits: np.ndarray, current: np.ndarray | None = None, max_step: float | None = None
) -> tuple[np.ndarray, tuple[bool, ...]]:
    """Clip joint targets to ``limits`` (6, 2) and, when given, to ``max_step`` rad from ``current``."""
    q = np.asarray(q, dtype=float)
    if not np.all(np.isfinite(q)):
        raise ValueError(ERR_NONFINITE.format(what="arm command", value=q.tolist()))
    out = np.clip(q, limits[:, 0], limits[:, 1])
    if current is not None and max_step is not None:
        out = np.clip(out, current - max_step, current + max_step)
    return out, tuple(bool(c) for c in np.abs(out - q) > 1e-12)
