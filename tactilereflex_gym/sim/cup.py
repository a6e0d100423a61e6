"""Cup models: geometry, mass, pad friction and the compliant wall under each finger.

A lumped cup: one rigid body (bottom + visual shell) and, under each finger, a wall patch that
moves radially on two slide joints in series:

* an elastic joint (stiffness ``wall_stiffness``): the wall's bending compliance, recovers fully;
* a plastic joint (stiff, MuJoCo 4 ``springyield`` ideal plasticity, viscous ``creep_damping``):
  below ``yield_force`` it barely moves; above it the wall flows at (F - F_y) / c and the flow
  stays (``mjData.plastic``). This is a Bingham viscoplastic element: brief peaks above yield
  leave little set, sustained over-squeeze leaves a permanent dent, as with a thin PP cup.

Physical basis of each default is in docs/simulator.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

CUP_TYPES = ("soft", "hard")
ERR_UNKNOWN_CUP = "unknown cup type {cup!r}: choose one of {choices} or pass a CupSpec"
ERR_BAD_SPEC = "invalid cup parameter {name}={value!r}: {reason}"


@dataclass(frozen=True)
class CupSpec:
    """Every physical parameter of a cup (SI units)."""

    kind: str = "soft"
    radius: float = 0.028
    """Inner radius (m); the liquid model treats the cup as a cylinder."""
    height: float = 0.055
    """Inner height from bottom to lip (m)."""
    mass: float = 0.004
    """Empty cup mass (kg): the paper's disposable cup is 3.5-5 g."""
    friction: float = 0.8
    """Pad-cup sliding friction coefficient (silicone gel on polypropylene)."""
    torsional_friction: float = 0.0008
    """Torsional friction length (m) of each of the two contact points: (2/3) mu w for the ~1.5 mm
    half-width of the contact strip the straight wall presses into the gel."""
    wall_stiffness: float = 3000.0
    """Elastic radial stiffness of the wall under one pad (N/m)."""
    yield_force: float = 3.2
    """Wall force above which the wall flows plastically (N); <= 0 disables plasticity."""
    creep_damping: float = 8000.0
    """Viscosity of the plastic flow (N*s/m): set rate = (F - F_y) / creep_damping."""
    plastic_stiffness: float = 40000.0
    """Stiffness of the plastic element below yield (N/m); large so the elastic part dominates."""
    deform_threshold_mm: float = 1.0
    """Permanent set (mm, largest of both walls) counted as irreversible deformation."""
    grasp_height: float = 0.045
    """Height of the pad centres above the cup's inner bottom at the nominal grasp (m): just under
    the rim, where one holds a disposable cup."""
    wall_draft_deg: float = 6.0
    """Half-angle of the cup's cone (deg): the wall leans outward towards the rim. A disposable
    cup is moulded to stack: 70-75 mm across the rim, 50-55 mm across the base, 80-90 mm tall,
    about 6-7 deg. (The liquid model keeps a cylinder of the mean radius.)"""
    wall_waviness_deg: float = 1.5
    """Standard deviation (deg) of the local wall slope under a pad about the draft: flutes and
    the out-of-roundness a thin cup takes from stacking, different wherever the pad lands."""

    def __post_init__(self) -> None:
        checks = [
            ("radius", 0.01 <= self.radius <= 0.06, "must be 0.01-0.06 m (the Piper opens 0.07 m)"),
            ("height", 0.02 <= self.height <= 0.2, "must be 0.02-0.2 m"),
            ("mass", 0.001 <= self.mass <= 0.5, "must be 1 g-0.5 kg"),
            ("friction", 0.05 <= self.friction <= 3.0, "must be 0.05-3"),
            ("torsional_friction", 0.0 <= self.torsional_friction <= 0.02, "must be 0-0.02 m"),
            ("wall_stiffness", 50.0 <= self.wall_stiffness <= 1e6, "must be 50-1e6 N/m"),
            ("creep_damping", self.creep_damping > 0, "must be > 0 N*s/m"),
            ("plastic_stiffness", self.plastic_stiffness > 0, "must be > 0 N/m"),
            ("deform_threshold_mm", self.deform_threshold_mm > 0, "must be > 0 mm"),
            ("grasp_height", 0.005 < self.grasp_height < self.height, "must lie between bottom and lip"),
            ("wall_draft_deg", 0.0 <= self.wall_draft_deg <= 10.0, "must be 0-10 deg"),
            ("wall_waviness_deg", 0.0 <= self.wall_waviness_deg <= 5.0, "must be 0-5 deg"),
        ]
        for name, ok, reason in checks:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
                raise ValueError(ERR_BAD_SPEC.format(name=name, value=value, reason=reason))

    @property
    def capacity_ml(self) -> float:
        return math.pi * self.radius**2 * self.height * 1e6

    @property
    def plastic(self) -> bool:
        return self.yield_force > 0

    def randomized(self, rng: np.random.Generator, scale: float = 1.0) -> CupSpec:
        """A copy with mass, friction, wall stiffness and yield drawn around the nominal values."""
        lo_hi = RANDOM_RANGES
        kw = {}
        for name, rel in lo_hi.items():
            nominal = getattr(self, name)
            if name == "yield_force" and not self.plastic:
                continue
            kw[name] = float(nominal * (1.0 + scale * rng.uniform(-rel, rel)))
        return dataclasses.replace(self, **kw)


RANDOM_RANGES = {
    "mass": 0.12,  # 3.5-4.5 g around 4 g
    "friction": 0.1,
    "torsional_friction": 0.1,
    "wall_stiffness": 0.15,
    "yield_force": 0.1,
}
"""Relative half-ranges of the per-episode randomisation (``randomize=True``)."""

SOFT_CUP = CupSpec()
HARD_CUP = CupSpec(
    kind="hard",
    radius=0.026,
    height=0.06,
    mass=0.030,
    friction=0.6,
    torsional_friction=0.0006,
    wall_stiffness=60000.0,
    yield_force=0.0,
    grasp_height=0.048,
    # an injection-moulded measuring cup: a shallow draft for demoulding, a true wall
    wall_draft_deg=3.0,
    wall_waviness_deg=0.5,
)


def cup_spec(cup: str | CupSpec) -> CupSpec:
    """Resolve ``"soft"``/``"hard"`` or pass a :class:`CupSpec` through."""
    if isinstance(cup, CupSpec):
        return cup
    if cup == "soft":
        return SOFT_CUP
    if cup == "hard":
        return HARD_CUP
    raise ValueError(ERR_UNKNOWN_CUP.format(cup=cup, choices=CUP_TYPES))
