"""Parameters of the simulated camera-based tactile sensor (one dataclass, documented units).

Lengths in metres on the gel surface unless the name says ``_px`` (full-resolution image pixels);
brightness in grey levels (0-255); forces in newtons; torques in N*m.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

ERR_CONFIG = "invalid TactileConfig: {reason}"
ERR_CONFIG_TYPE = "TactileConfig.{name}={value!r} must be a finite number"

# Fields scaled by one factor U(1 - r, 1 + r) each at reset() when ``randomize = r > 0``, drawn for
# each sensor unit on its own: the physical and optical properties that differ between hand-made
# gels, cameras and LEDs.
RANDOMIZED_FIELDS = (
    "indent_gain_m",
    "gel_shear_compliance_m3_per_n",
    "pressure_tilt_m",
    "depth_gain_grey_per_mm",
    "depth_saturation_grey",
    "shading_gain_grey",
    "texture_contrast_grey",
    "background_grey",
    "speckle_contrast_grey",
    "noise_std_grey",
    "gain_flicker_std",
    "jitter_std_m",
)


@dataclass
class TactileConfig:
    """Everything that shapes the simulated tactile images.

    The defaults are tuned (sensor model only, never the reflex thresholds) so that the paper's
    proxies behave as on the real MC-Tac sensors; see ``docs/tactile.md``.
    """

    # --- camera ---
    width: int = 640
    """Image width in pixels (paper: 640)."""
    height: int = 480
    """Image height in pixels (paper: 480)."""
    frame_rate_hz: float | None = None
    """Camera frame rate; ``None`` = one frame per env control step. Informational for the envs."""
    ray_grid: tuple[int, int] | None = None
    """Ray-cast grid (columns, rows) per pad; ``None`` = (min(80, width/4), min(60, height/4)).
    Each count is lowered to a divisor of the image size."""
    ray_origin_depth_m: float = 0.02
    """Distance of the ray origin (pinhole) behind the gel surface, m."""
    ray_cutoff_m: float = 0.01
    """Object surface further than this from the gel is ignored, m."""

    # --- gel mechanics ---
    indent_gain_m: float = 0.00025
    """Gel indentation at 1 N normal force, m: delta = indent_gain_m * Fn**indent_exponent."""
    indent_exponent: float = 2.0 / 3.0
    """Exponent of the force-indentation law: Hertz contact of a curved indenter on an elastic
    layer, delta ~ F**(2/3) (so the contact radius a ~ sqrt(R delta) ~ F**(1/3))."""
    max_indent_m: float = 0.003
    """Indentation cap (gel thickness), m."""
    gel_shear_compliance_m3_per_n: float = 1.0e-8
    """Gel thickness over its shear modulus, t / G (m^3/N). A change dF_t of the tangential load over a
    contact of area A shears the gel surface by dF_t t / (G A) (a thin bonded layer), at most
    Mindlin's half-space value dF_t (2 - nu) / (8 G a) with a = sqrt(A / pi) and nu = 0.5 (the layer
    is no more compliant than an unbounded gel); a change dT of the torque about the gel normal
    twists it by dT t / (G J), J the contact's polar moment, at most Mindlin's 3 dT / (16 G a^3).
    The contact is that of the frame the load changes in, so a light grip shears and twists
    further per newton than a firm one, and area that joins later carries none of the earlier load
    (Mindlin-Deresiewicz). t = 3 mm (max_indent_m), G = 0.3 MPa (a Shore ~A15 silicone, E ~ 0.9
    MPa): 1e-8; 0.18 / 0.15 / 0.12 mm/N and 16 / 8 / 5 rad/(N*m) at the ~36 / 58 / 82 mm^2 of a
    1.2 / 2.5 / 5 N hold on the soft cup. 0 disables both."""
    partial_slip: bool = True
    """Mindlin-Deresiewicz partial slip: a load step that brings a contact closer to its friction
    limit (the soft-finger limit surface of mu F_n and the contact's torsional lever,
    ``TactileSensorModel.friction_use``) shears and twists the gel by the secant compliance of the
    first-loading curve, up to 1.5x the stuck compliance for a step from zero to the limit and
    without bound for small steps near it; steps away from it are elastic.
    MuJoCo's point contacts stick or slide as a whole; a gel contact slips from its edge inwards
    first, and this is the displacement that slip annulus adds (False: the stuck compliance only)."""
    shear_hysteresis_n: float = 0.06
    """Play (backlash) width of the gel's shear response to tangential load, N: load changes smaller
    than this do not move the gel. Models interface micro-adhesion, and keeps the solver's arbitrary
    redistribution of friction in statically indeterminate holds (pads + support) out of the image."""
    twist_hysteresis_nm: float = 0.0006
    """Play width of the gel's response to torque about its normal, N*m."""
    shear_relaxation_s: float = 0.15
    """Viscoelastic time constant of the gel's shear: the displacement follows the (play-filtered)
    load with this first-order lag in simulated time, s (0 = instantaneous)."""
    pressure_tilt_m: float = 0.003
    """Lever of the tangential load on the gel's pressure distribution, m: a tangential load F_t
    tilts the pressure so that its centre moves by pressure_tilt_m * F_t / F_n along F_t (moment
    balance of a load applied at the gel surface and reacted at its base: the lever is the gel
    thickness, 3 mm = max_indent_m; this moves the centre of pressure when the held weight changes)."""
    shear_spread_m: float = 0.003
    """Gaussian spread of the shear displacement field around the contact, m."""

    # --- optics ---
    background_grey: float = 110.0
    """Mean brightness of the unloaded gel, grey levels."""
    vignette: float = 0.25
    """Fractional brightness loss at the image corners (0 = none)."""
    speckle_contrast_grey: float = 6.0
    """Std of the gel's fixed speckle pattern, grey levels."""
    speckle_size_m: float = 0.0003
    """Feature size of the gel speckle, m."""
    marker_spacing_m: float = 0.0
    """Pitch of printed marker dots on the gel, m (0 = no markers)."""
    marker_radius_m: float = 0.0003
    """Radius of a marker dot, m."""
    marker_contrast_grey: float = -40.0
    """Brightness of a marker dot relative to the gel, grey levels (negative = dark)."""
    depth_gain_grey_per_mm: float = 300.0
    """Brightness increase per millimetre of local indentation at small depth, grey levels/mm."""
    depth_saturation_grey: float = 50.0
    """Largest brightness change of the pressed gel, grey levels (0 = linear, no saturation).
    The reflective layer's response to indentation is bounded: once the membrane conforms to the
    object its shading and occlusion stop changing, so brightness = S * (1 - exp(-g * depth / S))
    with g = depth_gain_grey_per_mm (slope g at small depth, asymptote S)."""
    shading_gain_grey: float = 20.0
    """Directional-light shading per unit surface slope, grey levels."""
    light_angle_rad: float = math.pi / 4
    """In-plane direction the light comes from (0 = +x image axis), rad."""
    texture_contrast_grey: float = 12.0
    """Std of the object-surface texture imprinted where the gel is pressed, grey levels."""
    texture_size_m: float = 0.0004
    """Feature size of the object-surface texture, m."""
    texture_full_depth_m: float = 0.0002
    """Indentation at which the texture is fully imprinted, m."""

    # --- noise ---
    noise_std_grey: float = 2.0
    """Per-pixel temporal Gaussian noise, grey levels."""
    gain_flicker_std: float = 0.003
    """Per-frame relative gain flicker (exposure/LED ripple)."""
    exposure_spread: float = 0.1
    """Half-range of each camera's exposure, drawn per sensor and episode as U(1 - r, 1 + r): a
    UVC camera's auto exposure settles on a different exposure x gain step each time it starts,
    and the LED's output drifts by a few percent as it warms up, so the two sensors' brightness
    scale (and with it every contact intensity dI) differs between them and between sessions."""
    jitter_std_m: float = 1.5e-6
    """Per-frame micro-vibration of the held object against the gel (arm/finger vibration), m.
    The main source of the S_y noise floor of a static hold (0.04 px at 640x480)."""

    # --- per-episode randomisation ---
    randomize: float = 0.0
    """Relative spread r: each of RANDOMIZED_FIELDS is scaled by U(1-r, 1+r) at reset, for each of the two
    sensors on its own (0 = off: both units identical)."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first impossible setting."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(ERR_CONFIG_TYPE.format(name=f.name, value=v))

        def bad(reason: str) -> None:
            raise ValueError(ERR_CONFIG.format(reason=reason))

        if int(self.width) != self.width or int(self.height) != self.height:
            bad(f"width={self.width} and height={self.height} must be whole pixels")
        if self.width < 16 or self.height < 12:
            bad(f"image {self.width}x{self.height} is too small; use at least 16x12 pixels")
        if self.ray_grid is not None and (len(self.ray_grid) != 2 or min(self.ray_grid) < 4):
            bad(f"ray_grid={self.ray_grid} must be (columns, rows), each >= 4")
        if self.frame_rate_hz is not None and not self.frame_rate_hz > 0:
            bad(f"frame_rate_hz={self.frame_rate_hz} must be > 0 or None")
        for name in ("ray_origin_depth_m", "ray_cutoff_m", "indent_gain_m", "indent_exponent",
                     "max_indent_m", "shear_spread_m", "speckle_size_m", "texture_size_m",
                     "texture_full_depth_m", "marker_radius_m"):
            if not getattr(self, name) > 0:
                bad(f"{name}={getattr(self, name)} must be > 0")
        for name in ("gel_shear_compliance_m3_per_n", "speckle_contrast_grey",
                     "shear_hysteresis_n", "twist_hysteresis_nm", "shear_relaxation_s", "pressure_tilt_m",
                     "depth_gain_grey_per_mm", "depth_saturation_grey", "shading_gain_grey", "texture_contrast_grey",
                     "noise_std_grey", "gain_flicker_std", "jitter_std_m", "marker_spacing_m",
                     "exposure_spread"):
            if getattr(self, name) < 0:
                bad(f"{name}={getattr(self, name)} must be >= 0")
        if not 0 < self.background_grey < 255:
            bad(f"background_grey={self.background_grey} must be within (0, 255)")
        if not 0 <= self.vignette < 1:
            bad(f"vignette={self.vignette} must be in [0, 1)")
        if not self.exposure_spread < 0.5:
            bad(f"exposure_spread={self.exposure_spread} must be below 0.5")
        if not 0 <= self.randomize < 1:
            bad(f"randomize={self.randomize} must be in [0, 1)")

    def grid(self) -> tuple[int, int]:
        """The requested ray grid (columns, rows), resolving the ``None`` default."""
        if self.ray_grid is not None:
            return int(self.ray_grid[0]), int(self.ray_grid[1])
        return max(4, min(80, int(self.width) // 4)), max(4, min(60, int(self.height) // 4))

    def randomized(self, rng: np.random.Generator) -> TactileConfig:
        """A copy with RANDOMIZED_FIELDS scaled by U(1-r, 1+r), r = ``randomize`` (self if r == 0)."""
        if self.randomize == 0:
            return self
        r = self.randomize
        changes = {name: getattr(self, name) * float(rng.uniform(1 - r, 1 + r)) for name in RANDOMIZED_FIELDS}
        changes["background_grey"] = min(changes["background_grey"], 200.0)
        return dataclasses.replace(self, **changes)
