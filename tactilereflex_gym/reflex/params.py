"""Every parameter of TactileReflex in one dataclass (paper Sec. III, Table V).

Units: stroke positions in metres (Piper stroke 0-0.07 m), effort in Piper effort counts
(0-5000, 0.001 N*m), image quantities in pixels / grey levels of the full-resolution frame.

The ``soft`` and ``hard`` presets carry the paper's Table V values, which were measured on the
real MC-Tac sensors. The simulated sensor has its own noise statistics: run
``tactilereflex calibrate`` and load the parameters file it writes rather than relying on a preset
in simulation.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from tactilereflex_gym.contract import EFFORT_MAX, STROKE_MAX_M

FLOW_BACKENDS = ("farneback_roi", "farneback_full", "dis")

ERR_UNKNOWN_PRESET = "unknown preset {name!r}: choose one of {choices}"
ERR_UNKNOWN_FIELD = "unknown parameter(s) {names} in {source}; known parameters: {known}"
ERR_NOT_FINITE = "parameter {name}={value!r} must be a finite number"
ERR_INVALID = "invalid reflex parameters: {reason}"
_INT_FIELDS = (
    "n_min", "morph_kernel", "flow_roi_margin", "flow_max_pixels", "flow_tile", "flow_downscale",
    "farneback_levels", "farneback_winsize", "farneback_iterations", "farneback_poly_n",
)
ERR_FILE_FORMAT = "cannot read reflex parameters from {path}: {reason}"


RESOLUTION_NOTE = "tactile_resolution"
"""``ReflexParams.notes`` key: [width, height] of the frames the pixel thresholds were calibrated on."""

PAPER_TABLE_V: dict[str, dict[str, float]] = {
    "soft": {"theta_s": 0.20, "theta_q": 0.12, "theta_c": -10.0, "f_lim": 45.0, "f_stop": 1.3},
    "hard": {"theta_s": 0.20, "theta_q": 0.10, "theta_c": -3.5, "f_lim": 100.0, "f_stop": 5.5},
}
"""The paper's Table V (``tab:thresholds``) per cup: thresholds calibrated on its real MC-Tac sensors."""
PAPER_TABLE_V_RESOLUTION = (640, 480)
"""[width, height] of the MC-Tac frames the Table V pixel thresholds belong to."""
PRESETS = tuple(PAPER_TABLE_V)
"""Names accepted by :meth:`ReflexParams.preset` (and as a ``params`` spec)."""


@dataclass
class ReflexParams:
    """All tunable and calibrated quantities of the reflex.

    Thresholds (``tau``, ``theta_s``, ``theta_q``, ``theta_c``, ``f_lim``, ``f_stop``) are outputs of
    the noise-statistics calibration (:func:`tactilereflex_gym.reflex.calibrate_thresholds`).
    """

    # --- image processing (Sec. III-A) ---
    tau: float = 6.0
    """Noise floor on |I_t - I_ref| in grey levels (P98 of static pixel noise)."""
    n_min: int = 200
    """Minimum contact-support pixel count for a sensor to be 'in contact'."""
    morph_kernel: int = 5
    """Side of the square structuring element of the morphological opening (pixels, odd)."""
    gamma: float = 1.5
    """Sensitivity exponent of the tactile weight W = dI^gamma."""
    alpha: float = 0.3
    """EMA coefficient of the smoothed channels (release and protect)."""
    ref_alpha: float = 0.1
    """Rate at which I_ref follows the image during no-contact frames (1 = replace)."""

    # --- shear / optical flow ---
    flow_backend: str = "farneback_roi"
    """One of FLOW_BACKENDS. Each backend needs its own calibration of theta_s / theta_q."""
    flow_roi_margin: int = 12
    """Pixels of context around the ROI / each tile (>= 12 reproduces full-frame Farneback inside)."""
    flow_max_pixels: int = 32768
    """Pixel budget of one Farneback call in ``farneback_roi``; larger contacts are sampled by tiles."""
    flow_tile: int = 32
    """Side of the sampling tiles of ``farneback_roi`` (pixels of support used per tile)."""
    flow_downscale: int = 1
    """Integer downscale of the ROI before flow (S_y is rescaled to full-resolution pixels).

    Ignored by ``farneback_full``. It blurs static gel structure and reads S_y high on fine
    textures (see docs/reflex.md), so it is off by default."""
    farneback_levels: int = 1
    """Farneback pyramid levels. 1 level / 2 iterations give the S_y of OpenCV's standard
    0.5/3/15/3/5/1.2 settings within 0.3% up to 6 px/frame (measured), at about 60% of the cost."""
    farneback_winsize: int = 15
    farneback_iterations: int = 2
    farneback_poly_n: int = 5
    farneback_poly_sigma: float = 1.2
    dis_preset: str = "ultrafast"
    """DIS preset for the ``dis`` backend: ultrafast, fast or medium."""
    parallel_sensors: bool = True
    """Process the two sensors in two threads (OpenCV releases the GIL)."""
    brightness_compensation: bool = True
    """Subtract the frame-wide median of I - I_ref before |.|, cancelling global brightness shifts."""
    max_support_fraction: float = 1.0
    """A support covering more of the frame than this marks the frame implausible (1 = never).

    Off by default: a hard squeeze legitimately lights up the whole gel, and an invalid frame
    blocks force protection too."""
    max_roughness_ratio: float = 4.0
    """A frame whose pixel-to-pixel roughness exceeds this multiple of the reference's is garbage
    (corrupted transfer, noise) and is marked implausible (fails closed)."""

    # --- thresholds (Sec. III-C) ---
    theta_s: float = 0.20
    """Slip threshold on raw per-sensor S_y (pixels/frame)."""
    theta_q: float = 0.12
    """Quiet-shear threshold on EMA max S_y (pixels/frame)."""
    theta_c: float = -10.0
    """CoP-decrease threshold on dC_y (pixels, negative)."""
    f_lim: float = 45.0
    """Force-protect limit on EMA max F_n (dimensionless proxy)."""
    f_stop: float = 1.3
    """Grasp-stop threshold on min(F_n_raw L, R) during CLOSING."""

    # --- image-independent ceiling of the improved controller (reflex/robust.py; not used by A-D) ---
    e_lim: float | None = None
    """Effort ceiling (counts): P99.9 of the gripper's measured effort over the calibration's
    static-hold frames, the effort twin of ``f_lim``. None: not calibrated (the robust controller
    refuses to run without it)."""
    squeeze_lim: float | None = None
    """Squeeze ceiling (m): P99.9 of (stroke at the closing stop - measured stroke) over the
    calibration's static-hold frames. None: not calibrated."""

    # --- controller (Sec. III-B, Algorithm 1) ---
    e_init: float = 1200.0
    e_max: float = EFFORT_MAX
    de_slip: float = 300.0
    de_prot: float = 400.0
    de_rel: float = 200.0
    dp_slip: float = 0.0005
    dp_prot: float = 0.0005
    dp_rel: float = 0.00025
    dp_max: float = 0.004
    """Maximum total anti-slip stroke reduction below p_hold (m)."""
    p_min: float = 0.0
    p_open: float = STROKE_MAX_M
    """Stroke commanded in IDLE when the policy asks to open (m)."""
    close_step: float = 0.002
    """Stroke decrease per cycle during CLOSING (m)."""
    alpha_bg: float = 0.02
    alpha_rel: float = 0.3

    # --- provenance (free text, not used by the controller) ---
    source: str = "default"
    notes: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in _INT_FIELDS:  # numpy integers (e.g. from a calibration) become plain ints
            v = getattr(self, name)
            if isinstance(v, numbers.Integral) and not isinstance(v, bool):
                setattr(self, name, int(v))
        self.validate()

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        """Raise ``ValueError`` naming the first impossible setting."""
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or f.name in ("source", "notes", "flow_backend", "dis_preset"):
                continue
            if isinstance(v, (int, float)) and not math.isfinite(v):
                raise ValueError(ERR_NOT_FINITE.format(name=f.name, value=v))

        def bad(reason: str) -> None:
            raise ValueError(ERR_INVALID.format(reason=reason))

        for name in _INT_FIELDS:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int):
                bad(f"{name}={v!r} must be an integer")
        for name in ("parallel_sensors", "brightness_compensation"):
            if not isinstance(getattr(self, name), bool):
                bad(f"{name}={getattr(self, name)!r} must be true or false")
        if self.flow_backend not in FLOW_BACKENDS:
            bad(f"flow_backend={self.flow_backend!r}, expected one of {FLOW_BACKENDS}")
        if not 0.0 < self.alpha <= 1.0:
            bad(f"alpha={self.alpha} must be in (0, 1]")
        for name in ("alpha_bg", "alpha_rel", "ref_alpha"):
            if not 0.0 < getattr(self, name) <= 1.0:
                bad(f"{name}={getattr(self, name)} must be in (0, 1]")
        if self.gamma <= 0:
            bad(f"gamma={self.gamma} must be > 0")
        if self.tau < 0:
            bad(f"tau={self.tau} must be >= 0 grey levels")
        if self.n_min < 1:
            bad(f"n_min={self.n_min} must be >= 1 pixel")
        if self.morph_kernel < 1 or self.morph_kernel % 2 == 0:
            bad(f"morph_kernel={self.morph_kernel} must be a positive odd number of pixels")
        if self.flow_downscale < 1:
            bad(f"flow_downscale={self.flow_downscale} must be >= 1")
        if self.flow_roi_margin < 0:
            bad(f"flow_roi_margin={self.flow_roi_margin} must be >= 0")
        if self.flow_tile < 8:
            bad(f"flow_tile={self.flow_tile} must be >= 8 pixels")
        if self.flow_max_pixels < (self.flow_tile + 2 * self.flow_roi_margin) ** 2:
            bad(
                f"flow_max_pixels={self.flow_max_pixels} must hold at least one tile with its margin "
                f"({(self.flow_tile + 2 * self.flow_roi_margin) ** 2} pixels)"
            )
        if self.dis_preset not in ("ultrafast", "fast", "medium"):
            bad(f"dis_preset={self.dis_preset!r}, expected one of ultrafast, fast, medium")
        if self.farneback_levels < 1 or self.farneback_iterations < 1:
            bad("farneback_levels and farneback_iterations must be >= 1")
        if self.farneback_winsize < 3 or self.farneback_poly_n not in (5, 7) or self.farneback_poly_sigma <= 0:
            bad("need farneback_winsize >= 3, farneback_poly_n in (5, 7), farneback_poly_sigma > 0")
        if self.max_roughness_ratio <= 1.0:
            bad(f"max_roughness_ratio={self.max_roughness_ratio} must be > 1")
        if not 0.0 < self.max_support_fraction <= 1.0:
            bad(f"max_support_fraction={self.max_support_fraction} must be in (0, 1]")
        if self.theta_s <= 0 or self.theta_q <= 0:
            bad(f"theta_s={self.theta_s} and theta_q={self.theta_q} must be > 0")
        if self.theta_c >= 0:
            bad(f"theta_c={self.theta_c} must be < 0 (a CoP decrease, pixels)")
        if self.f_lim <= 0 or self.f_stop <= 0:
            bad(f"f_lim={self.f_lim} and f_stop={self.f_stop} must be > 0")
        for name in ("e_lim", "squeeze_lim"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0):
                bad(f"{name}={v!r} must be None (not calibrated) or a finite number > 0")
        if self.f_stop >= self.f_lim:
            bad(f"f_stop={self.f_stop} must be below f_lim={self.f_lim}")
        if not 0 <= self.e_init <= self.e_max <= EFFORT_MAX:
            bad(f"need 0 <= e_init ({self.e_init}) <= e_max ({self.e_max}) <= {EFFORT_MAX:g} effort counts")
        if self.de_prot <= self.de_slip:
            bad(
                f"de_prot={self.de_prot} must exceed de_slip={self.de_slip} so that protect "
                "co-triggering with anti-slip always lowers effort"
            )
        for name in ("de_slip", "de_prot", "de_rel", "dp_slip", "dp_prot", "dp_rel", "dp_max", "close_step"):
            if getattr(self, name) <= 0:
                bad(f"{name}={getattr(self, name)} must be > 0")
        if not 0.0 <= self.p_min < self.p_open <= STROKE_MAX_M:
            bad(f"need 0 <= p_min ({self.p_min}) < p_open ({self.p_open}) <= {STROKE_MAX_M:g} m")

    # ------------------------------------------------------------------ presets / io
    @classmethod
    def preset(cls, name: str) -> ReflexParams:
        """Paper Table V values for the ``soft`` or ``hard`` cup (real MC-Tac sensor scale)."""
        if name not in PAPER_TABLE_V:
            raise ValueError(ERR_UNKNOWN_PRESET.format(name=name, choices=sorted(PAPER_TABLE_V)))
        return cls(gamma=1.5, alpha=0.3, source=f"paper Table V ({name})",
                   notes={RESOLUTION_NOTE: list(PAPER_TABLE_V_RESOLUTION)}, **PAPER_TABLE_V[name])

    def replace(self, **changes: Any) -> ReflexParams:
        """A validated copy with ``changes`` applied."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "dict") -> ReflexParams:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(ERR_UNKNOWN_FIELD.format(names=unknown, source=source, known=sorted(known)))
        return cls(**data)

    def save(self, path: str | Path) -> Path:
        """Write JSON (``.json``) or YAML (``.yaml``/``.yml``, needs PyYAML)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        data = self.to_dict()
        if path.suffix in (".yaml", ".yml"):
            yaml = _import_yaml(path)
            path.write_text(yaml.safe_dump(data, sort_keys=False))
        else:
            # repr-exact floats: json writes the shortest round-tripping representation
            path.write_text(json.dumps(data, indent=2) + "\n")
        return path

    @classmethod
    def load(cls, path: str | Path) -> ReflexParams:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(
                ERR_FILE_FORMAT.format(path=path, reason="no such file (run `tactilereflex calibrate` to make one)")
            )
        text = path.read_text()
        try:
            if path.suffix in (".yaml", ".yml"):
                data = _import_yaml(path).safe_load(text)
            else:
                data = json.loads(text)
        except Exception as exc:  # noqa: BLE001 - re-raised with the file named
            raise ValueError(ERR_FILE_FORMAT.format(path=path, reason=exc)) from exc
        if not isinstance(data, dict):
            raise ValueError(ERR_FILE_FORMAT.format(path=path, reason="top level must be a mapping"))
        return cls.from_dict(data, source=str(path))

    @classmethod
    def resolve(cls, spec: ReflexParams | str | Path | None) -> ReflexParams:
        """Accept a ReflexParams, a preset name, or a path to a parameters file."""
        if spec is None:
            return cls()
        if isinstance(spec, ReflexParams):
            return spec
        if isinstance(spec, str) and spec in PAPER_TABLE_V:
            return cls.preset(spec)
        return cls.load(spec)


def _import_yaml(path: Path):
    try:
        import yaml
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(f"{path}: YAML needs PyYAML (`pip install pyyaml`), or save as .json") from exc
    return yaml
