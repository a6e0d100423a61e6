"""Trial-to-trial grasp geometry: where the cup stands under the gripper and how its wall meets each pad.

A real grasp is never the nominal one. The cup is put on its support block by hand, so the grip
closes a millimetre or two off its axis and off the nominal height; a disposable cup's wall is a
cone (it is moulded to stack), fluted and out of round after stacking, so the wall under each pad
leans by the cup's draft plus a local slope that depends on where on the circumference the pad
lands; and the gripper's roll against gravity is only as good as the arm's joint zero. Together
these set how much of each gel the wall touches, hence the left/right asymmetry of the contact and
the spread of the static F_n across trials (the paper, Exp. 1: "F_n exhibits strong L/R asymmetry
(up to 10x) reflecting contact geometry"). Each draw comes from the env's seeded generator at reset.
Physical basis of each magnitude: docs/simulator.md, "Grasp geometry".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tactilereflex_gym.sim.cup import CupSpec

PLACEMENT_LATERAL_M = 0.002
"""Half-range (m) of the cup's placement off the grip centre, along the closing axis and along the
approach axis: a cup put down by hand on a 70 mm support block, without a fixture."""
PLACEMENT_HEIGHT_M = 0.002
"""Half-range (m) of the grasp height about the nominal one (the block's top and the cup's
seating on it); the gel stays on the wall below the rim."""
GRIPPER_ROLL_RAD = math.radians(1.0)
"""Half-range of the gripper's roll about its approach axis against gravity (rad): the Piper's
joint zeros are set by hand, a degree is their repeatability across power cycles. A roll tilts the
wall towards one pad and away from the other, so it adds to one side's wall slope and subtracts
from the other's."""

ERR_BAD_GEOMETRY = "invalid GraspGeometry: {reason}"


@dataclass(frozen=True)
class GraspGeometry:
    """One trial's grasp geometry (SI units, world frame at the home pose)."""

    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Cup placement relative to the nominal one: x along the approach axis, y along the closing
    axis (towards the left pad), z up (a higher cup is grasped lower on its wall)."""
    wall_tilt_rad: tuple[float, float] = (0.0, 0.0)
    """Slope of the wall under the (left, right) pad against the pad's plane, rad; positive leans
    the wall's top away from the cup axis (a cone wider at the rim)."""

    def __post_init__(self) -> None:
        off = np.asarray(self.offset_m, float)
        tilt = np.asarray(self.wall_tilt_rad, float)
        if off.shape != (3,) or not np.isfinite(off).all() or np.abs(off).max() > 0.01:
            raise ValueError(ERR_BAD_GEOMETRY.format(reason=f"offset_m={self.offset_m!r} must be 3 finite metres, each |x| <= 0.01"))
        if tilt.shape != (2,) or not np.isfinite(tilt).all() or np.abs(tilt).max() > math.radians(15):
            raise ValueError(ERR_BAD_GEOMETRY.format(reason=f"wall_tilt_rad={self.wall_tilt_rad!r} must be 2 finite angles within 15 deg"))

    @classmethod
    def nominal(cls, spec: CupSpec) -> GraspGeometry:
        """The cup on its axis, at the nominal height, each wall leaning by the cup's draft."""
        draft = math.radians(spec.wall_draft_deg)
        return cls((0.0, 0.0, 0.0), (draft, draft))

    @classmethod
    def draw(cls, spec: CupSpec, rng: np.random.Generator) -> GraspGeometry:
        """A trial's geometry: uniform placement and roll, Gaussian local wall slope per pad."""
        ox, oy = rng.uniform(-PLACEMENT_LATERAL_M, PLACEMENT_LATERAL_M, 2)
        oz = rng.uniform(-PLACEMENT_HEIGHT_M, PLACEMENT_HEIGHT_M)
        roll = rng.uniform(-GRIPPER_ROLL_RAD, GRIPPER_ROLL_RAD)
        local = rng.normal(0.0, math.radians(spec.wall_waviness_deg), 2)
        draft = math.radians(spec.wall_draft_deg)
        cap = math.radians(15)
        tilt = (float(np.clip(draft + roll + local[0], -cap, cap)), float(np.clip(draft - roll + local[1], -cap, cap)))
        return cls((float(ox), float(oy), float(oz)), tilt)
