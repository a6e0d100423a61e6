"""Noise-statistics calibration of the reflex thresholds (paper Sec. III-C, Phase 1).

Two steps, because tau is needed before any contact support exists:

1. :func:`estimate_noise_floor` on no-contact frames: ``tau = P98(|I - I_ref|)`` and a minimum
   contact support ``n_min`` from the noise masks.
2. :func:`calibrate_thresholds` on a :class:`CalibrationRecording` made with ``TactileProxies``
   running at that tau / n_min (static hold, liftoff, pushes, press-releases, closings):

   ============  =====================================================================
   theta_q       P95 of raw S_y over static-hold frames (both sensors, in contact)
   f_lim         P99.9 of max(F_n_raw L, R) over static-hold frames
   theta_s       in the gap P99.9(static S_y) <= theta_s <= weakest slip peak, at
                 ``slip_placement`` of the gap (0.5: equal margin to noise and to slip)
   theta_c       in the gap weakest load-decrease dip <= theta_c <= P0.1(static dC_y), at
                 ``release_placement`` of the gap measured from the dips (0.1: at the weak
                 end of the release cluster, like the paper's -10 px / -3.5 px). A dip is the
                 most negative dC_y (background CoP tracking only) on the frames of the
                 release window where R3 could fire (dual contact, EMA S_y < theta_q)
   f_stop        weakest contact-onset level min(F_n_raw L, R) over closings, which must
                 exceed P99.9 of the same signal on no-contact frames
   e_lim         P99.9 of the measured gripper effort over static-hold frames (only when the
                 recording carries the gripper state; the robust controller's ceiling)
   squeeze_lim   P99.9 of (measured stroke at the closing stop - measured stroke) over
                 static-hold frames (same condition)
   ============  =====================================================================

Every threshold records its rule, percentile and sample counts (:class:`Derivation`); theta_s is
also validated on a held-out split (TPR over slip events, FPR over non-slip frames).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from tactilereflex_gym.reflex.frames import check_frame
from tactilereflex_gym.reflex.params import RESOLUTION_NOTE, ReflexParams
from tactilereflex_gym.reflex.proxies import ProxyReading, SensorPipeline

ERR_NO_NOISE_FRAMES = "estimate_noise_floor needs at least one no-contact frame, got none"
ERR_NOISE_SHAPE = "noise frame {index} has shape {shape} but the reference has {ref}: record both at one resolution"
ERR_RECORDING_LENGTH = "recording field {name!r} has {got} rows, expected {n} (one per frame)"
ERR_RECORDING_WIDTH = "recording field {name!r} must have shape (N, 2) (left, right), got {shape}"
ERR_NO_STATIC = (
    "the recording has {n} in-contact 'static' frames: at least {need} are needed for P99.9 "
    "(record the static hold for longer)"
)
ERR_NO_SLIP = "the recording has no labelled slip event (slip_true): run liftoff/push trials so theta_s can be placed"
ERR_SLIP_OVERLAP = (
    "noise and slip overlap: P99.9 of static-hold S_y is {noise:.4f} px/frame but the weakest slip "
    "peak is {weakest:.4f}, so no theta_s satisfies P99.9(noise) <= theta_s <= weakest slip. "
    "Reduce sensor noise, record clearer slips, or try another flow backend"
)
ERR_COP_OVERLAP = (
    "static-hold CoP noise and load-decrease events overlap: P0.1 of static dC_y is {noise:.3f} px but "
    "the weakest release dip is {weakest:.3f} px, so no theta_c separates them. Record stronger load "
    "decreases or a steadier static hold"
)
ERR_ONSET_NOISE = (
    "contact onset is not above the no-contact noise: weakest onset min(F_n L, R) = {onset:.4g} but "
    "P99.9 of no-contact frames is {noise:.4g}; raise tau or n_min and record again"
)
ERR_BACKEND_MISMATCH = (
    "the recording was made with flow backend {rec!r} but base uses {base!r}: each backend has its own "
    "noise floor, so calibrate with the backend you will run"
)
ERR_PLACEMENT = "{name}={value!r} must be in [0, 1) (fraction of the noise/event gap)"
ERR_FLIM_ORDER = "derived f_stop={f_stop:.4g} is not below f_lim={f_lim:.4g}: the closing stop would exceed the protect limit"

WARN_FEW_SAMPLES = "{name}: P{q} from only {n} samples is close to the sample extreme; record longer"
WARN_KEPT = "{name}: {why}; kept the base value {value!r}"

MIN_STATIC = 100
"""Fewest in-contact static frames accepted (P99.9 from fewer is just the maximum)."""


class CopOverlapError(ValueError):
    """theta_c alone cannot be placed: the load-decrease dips overlap the static-hold CoP noise
    (:data:`ERR_COP_OVERLAP`). The other thresholds may still be derivable without the releases."""


# ---------------------------------------------------------------------- noise floor
@dataclass(frozen=True)
class NoiseFloor:
    """Result of :func:`estimate_noise_floor`."""

    tau: float
    """P98 of dI over all pixels of the no-contact frames (grey levels, integer-valued)."""
    n_min: int
    """Smallest support no noise mask reached: max(kernel area, largest noise support + 1)."""
    percentile: float
    n_frames: int
    n_pixels: int
    max_noise_support: int
    histogram: np.ndarray = field(repr=False)
    """Counts of dI = 0..255 over all noise pixels (for the report)."""


def _as_frames(frames: np.ndarray | Sequence[np.ndarray]) -> list[np.ndarray]:
    if isinstance(frames, np.ndarray) and frames.ndim == 2:
        return [frames]
    return list(frames)


def estimate_noise_floor(
    noise_frames: np.ndarray | Sequence[np.ndarray],
    reference: np.ndarray,
    params: ReflexParams | None = None,
    percentile: float = 98.0,
) -> NoiseFloor:
    """tau = P``percentile`` of dI on no-contact frames of one sensor, and n_min from their masks.

    ``dI`` is computed exactly as :class:`TactileProxies` does (same brightness compensation), so
    the percentile applies to the quantity that is thresholded. The percentile is read from the
    exact histogram of the integer dI: the smallest level with at least ``percentile`` % of the
    noise pixels at or below it, so at most (100 - percentile) % of noise pixels exceed tau.
    Call once per sensor and take the larger tau (and n_min) for both.
    """
    params = params if params is not None else ReflexParams()
    ref = check_frame(reference, "reference")
    frames = _as_frames(noise_frames)
    if not frames:
        raise ValueError(ERR_NO_NOISE_FRAMES)
    sensor = SensorPipeline(params)
    sensor.set_reference(ref)
    hist = np.zeros(256, np.int64)
    d_frames = []
    for i, f in enumerate(frames):
        f = check_frame(f, f"noise frame {i}")
        if f.shape != ref.shape:
            raise ValueError(ERR_NOISE_SHAPE.format(index=i, shape=f.shape, ref=ref.shape))
        d_i, _, _ = sensor.difference(f)
        hist += np.bincount(d_i.ravel(), minlength=256)
        d_frames.append(d_i)
    cdf = np.cumsum(hist) / hist.sum()
    tau = float(np.searchsorted(cdf, percentile / 100.0 - 1e-12))
    # the supports that noise alone produces at this tau, after the same opening
    kernel = np.ones((params.morph_kernel, params.morph_kernel), np.uint8)
    max_support = 0
    for d_i in d_frames:
        _, mask = cv2.threshold(d_i, tau, 255, cv2.THRESH_BINARY)
        if params.morph_kernel > 1:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        max_support = max(max_support, int(cv2.countNonZero(mask)))
    n_min = max(params.morph_kernel**2, max_support + 1)
    return NoiseFloor(
        tau=tau,
        n_min=int(n_min),
        percentile=percentile,
        n_frames=len(frames),
        n_pixels=int(hist.sum()),
        max_noise_support=max_support,
        histogram=hist,
    )


# ---------------------------------------------------------------------- recording
@dataclass
class CalibrationRecording:
    """Per-frame proxy values of a calibration protocol (N frames), recorded with TactileProxies.

    ``cop_y_mean`` is NaN without dual contact. ``event`` labels: "static", "liftoff", "push",
    "press", "release", "closing", "none" ... ("release" = load-decrease event, "closing" = the
    gripper closing onto the object). ``slip_true`` is the ground-truth slip label.
    """

    fn_raw: np.ndarray
    sy_raw: np.ndarray
    support: np.ndarray
    cop_y_mean: np.ndarray
    event: np.ndarray
    slip_true: np.ndarray
    tau: float
    n_min: int
    flow_backend: str
    episode: np.ndarray | None = None
    """Episode id per frame (CoP tracking restarts at each change); zeros when None."""
    noise: list[NoiseFloor] = field(default_factory=list)
    """The noise floor estimates (one per sensor) the recording was made with, for the report."""
    frame_shape: tuple[int, int] | None = None
    """(height, width) of the tactile frames: the pixel thresholds hold at this size only."""
    gripper: np.ndarray | None = None
    """(N, 2) measured (stroke m, effort counts) per frame, or None when the protocol did not record
    it (then e_lim / squeeze_lim stay uncalibrated)."""

    def __post_init__(self) -> None:
        self.fn_raw = np.asarray(self.fn_raw, float)
        self.sy_raw = np.asarray(self.sy_raw, float)
        self.support = np.asarray(self.support, np.int64)
        self.cop_y_mean = np.asarray(self.cop_y_mean, float)
        self.event = np.asarray(self.event, dtype=object).astype(str)
        self.slip_true = np.asarray(self.slip_true, bool)
        n = len(self.fn_raw)
        self.episode = np.zeros(n, np.int64) if self.episode is None else np.asarray(self.episode, np.int64)
        for name in ("fn_raw", "sy_raw", "support"):
            a = getattr(self, name)
            if a.ndim != 2 or a.shape[1] != 2:
                raise ValueError(ERR_RECORDING_WIDTH.format(name=name, shape=a.shape))
        if self.gripper is not None:
            self.gripper = np.asarray(self.gripper, float)
            if self.gripper.ndim != 2 or self.gripper.shape[1] != 2:
                raise ValueError(ERR_RECORDING_WIDTH.format(name="gripper", shape=self.gripper.shape))
        for name in ("sy_raw", "support", "cop_y_mean", "event", "slip_true", "episode", "gripper"):
            if getattr(self, name) is None:
                continue
            got = len(getattr(self, name))
            if got != n:
                raise ValueError(ERR_RECORDING_LENGTH.format(name=name, got=got, n=n))

    def __len__(self) -> int:
        return len(self.fn_raw)

    @property
    def in_contact(self) -> np.ndarray:
        """(N, 2) bool, support >= n_min."""
        return self.support >= self.n_min

    @classmethod
    def from_readings(
        cls,
        readings: Iterable[ProxyReading],
        events: Iterable[str],
        slip_true: Iterable[bool],
        params: ReflexParams,
        episode: Iterable[int] | None = None,
        noise: list[NoiseFloor] | None = None,
        frame_shape: tuple[int, int] | None = None,
        gripper: Iterable[tuple[float, float]] | None = None,
    ) -> CalibrationRecording:
        """Build from the ProxyReadings of a run (``params`` = those the proxies ran with);
        ``gripper``: the measured (stroke, effort) of each frame, when recorded."""
        rs = list(readings)
        return cls(
            fn_raw=[(r.left.fn_raw, r.right.fn_raw) for r in rs],
            sy_raw=[(r.left.sy_raw, r.right.sy_raw) for r in rs],
            support=[(r.left.support, r.right.support) for r in rs],
            cop_y_mean=[math.nan if r.cop_y_mean is None else r.cop_y_mean for r in rs],
            event=list(events),
            slip_true=list(slip_true),
            tau=params.tau,
            n_min=params.n_min,
            flow_backend=params.flow_backend,
            episode=None if episode is None else list(episode),
            noise=list(noise or []),
            frame_shape=None if frame_shape is None else (int(frame_shape[0]), int(frame_shape[1])),
            gripper=None if gripper is None else [tuple(g) for g in gripper],
        )

    def save(self, path: str | Path) -> Path:
        """Write an ``.npz`` (noise histograms included)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        extra = {f"noise{i}_{k}": np.asarray(getattr(nf, k)) for i, nf in enumerate(self.noise)
                 for k in ("tau", "n_min", "percentile", "n_frames", "n_pixels", "max_noise_support", "histogram")}
        if self.frame_shape is not None:
            extra["frame_shape"] = np.asarray(self.frame_shape, np.int64)
        if self.gripper is not None:
            extra["gripper"] = self.gripper
        np.savez_compressed(
            path, fn_raw=self.fn_raw, sy_raw=self.sy_raw, support=self.support, cop_y_mean=self.cop_y_mean,
            event=self.event.astype("U"), slip_true=self.slip_true, episode=self.episode,
            meta=np.array([self.tau, self.n_min]), flow_backend=np.array(self.flow_backend), **extra,
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> CalibrationRecording:
        with np.load(Path(path)) as z:
            noise = []
            i = 0
            while f"noise{i}_tau" in z:
                g = {k: z[f"noise{i}_{k}"] for k in ("tau", "n_min", "percentile", "n_frames", "n_pixels",
                                                       "max_noise_support", "histogram")}
                noise.append(NoiseFloor(tau=float(g["tau"]), n_min=int(g["n_min"]), percentile=float(g["percentile"]),
                                        n_frames=int(g["n_frames"]), n_pixels=int(g["n_pixels"]),
                                        max_noise_support=int(g["max_noise_support"]), histogram=g["histogram"]))
                i += 1
            return cls(
                fn_raw=z["fn_raw"], sy_raw=z["sy_raw"], support=z["support"], cop_y_mean=z["cop_y_mean"],
                event=z["event"], slip_true=z["slip_true"], episode=z["episode"], tau=float(z["meta"][0]),
                n_min=int(z["meta"][1]), flow_backend=str(z["flow_backend"]), noise=noise,
                frame_shape=tuple(int(v) for v in z["frame_shape"]) if "frame_shape" in z else None,
                gripper=z["gripper"] if "gripper" in z else None,
            )


# ---------------------------------------------------------------------- result types
@dataclass(frozen=True)
class Derivation:
    """How one threshold was obtained."""

    name: str
    value: float
    rule: str
    percentile: float | None = None
    n_samples: int = 0
    n_events: int = 0
    derived: bool = True
    """False when the recording lacked the events and the base value was kept."""
    details: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SlipValidation:
    """TPR over slip events and FPR over non-slip in-contact frames for one theta_s."""

    theta_s: float
    tpr: float | None
    fpr: float | None
    n_events: int
    n_frames: int
    detected: int
    false_alarms: int


@dataclass
class CalibrationResult:
    """New parameters plus everything needed to audit them."""

    params: ReflexParams
    derivations: dict[str, Derivation]
    heldout: SlipValidation
    """theta_s derived on the fit split only, evaluated on the held-out split."""
    insample: SlipValidation
    """Final theta_s on all labelled frames (TPR is 1 by construction of the rule)."""
    heldout_static: SlipValidation | None = None
    """As ``heldout``, with the FPR over the held-out static-hold frames only: the paper's FPR is over
    its static holds (Exp. 1), where ``heldout`` also counts the quiet gaps after pushes and presses."""
    samples: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    noise: list[NoiseFloor] = field(repr=False, default_factory=list)


# ---------------------------------------------------------------------- helpers
def percentile(values: np.ndarray, q: float, name: str = "value") -> float:
    """np.percentile (linear interpolation) with a warning when too few samples support P``q``."""
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        raise ValueError(f"{name}: no finite samples for P{q}")
    tail = min(q, 100 - q) / 100.0
    if tail > 0 and values.size * tail < 1.0:
        warnings.warn(WARN_FEW_SAMPLES.format(name=name, q=q, n=values.size), stacklevel=3)
    return float(np.percentile(values, q))


def contiguous_runs(flag: np.ndarray, episode: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of the contiguous True runs of ``flag`` that do not cross an episode change."""
    runs = []
    start = None
    for i, f in enumerate(flag):
        new_ep = i > 0 and episode[i] != episode[i - 1]
        if start is not None and (not f or new_ep):
            runs.append((start, i))
            start = None
        if f and start is None:
            start = i
    if start is not None:
        runs.append((start, len(flag)))
    return runs


def _sy_contact(rec: CalibrationRecording) -> np.ndarray:
    """(N, 2) S_y with NaN on sensors out of contact (the slip gate of eq. (8))."""
    return np.where(rec.in_contact, rec.sy_raw, np.nan)


def _frame_sy_max(rec: CalibrationRecording) -> np.ndarray:
    s = _sy_contact(rec)
    out = np.full(len(rec), np.nan)
    any_c = rec.in_contact.any(axis=1)
    out[any_c] = np.nanmax(s[any_c], axis=1)
    return out


def slip_events(rec: CalibrationRecording, peak_window: int = 1) -> list[tuple[int, int, float]]:
    """(start, end, peak S_y) per labelled slip run; the window extends ``peak_window`` frames past
    the run because S_y at frame t measures the motion between t-1 and t."""
    sy = _frame_sy_max(rec)
    out = []
    for a, b in contiguous_runs(rec.slip_true, rec.episode):
        end = min(len(rec), b + peak_window)
        while end > b and rec.episode[end - 1] != rec.episode[a]:
            end -= 1
        win = sy[a:end]
        peak = float(np.nanmax(win)) if np.isfinite(win).any() else math.nan
        out.append((a, end, peak))
    return out


def ema_max(sy_raw: np.ndarray, alpha: float, episode: np.ndarray) -> np.ndarray:
    """max over sensors of the EMA of raw S_y, as TactileProxies computes it (restarts per episode)."""
    out = np.empty(len(sy_raw))
    ema = None
    for i, v in enumerate(sy_raw):
        if ema is None or (i > 0 and episode[i] != episode[i - 1]):
            ema = v.astype(float).copy()
        else:
            ema = alpha * v + (1 - alpha) * ema
        out[i] = ema.max()
    return out


def release_dips(rec: CalibrationRecording, dcy: np.ndarray, quiet: np.ndarray) -> tuple[np.ndarray, int]:
    """The deepest ``dcy`` of each press-release on the frames where ``quiet`` (R3 could act), over
    the release and the unlabelled frames after it; and how many releases were never quiet."""
    dips, loud = [], 0
    for a, b in contiguous_runs(rec.event == "release", rec.episode):
        end = b
        while end < len(rec) and rec.event[end] == "none" and rec.episode[end] == rec.episode[a]:
            end += 1
        win = dcy[a:end][quiet[a:end]]
        if np.isfinite(win).any():
            dips.append(float(np.nanmin(win)))
        else:
            loud += 1
    return np.asarray(dips), loud


def background_dcy(rec: CalibrationRecording, alpha_bg: float) -> np.ndarray:
    """dC_y as the controller sees it with background tracking only (release not yet calibrated).

    The CoP reference starts at the first dual-contact holding frame of each episode and follows
    C_y_hat at ``alpha_bg`` on every later one; closing frames are not holding frames."""
    dcy = np.full(len(rec), np.nan)
    ref = None
    for i in range(len(rec)):
        if i > 0 and rec.episode[i] != rec.episode[i - 1]:
            ref = None
        cy = rec.cop_y_mean[i]
        if rec.event[i] == "closing" or not np.isfinite(cy):
            continue
        if ref is None:
            ref = cy
            continue
        ref = (1 - alpha_bg) * ref + alpha_bg * cy
        dcy[i] = cy - ref
    return dcy


def _split_masks(rec: CalibrationRecording, events: list[tuple[int, int, float]], block: int):
    """Fit / held-out split: slip events alternate; other frames alternate in blocks of ``block``."""
    idx = np.arange(len(rec))
    fit_frames = (idx // block) % 2 == 0
    fit_events = [e for k, e in enumerate(events) if k % 2 == 0]
    test_events = [e for k, e in enumerate(events) if k % 2 == 1]
    return fit_frames, fit_events, test_events


QUIET_EVENTS = ("static", "none")
"""Labels of the frames FPR counts: a held object with no deliberate disturbance (the paper's
FPR is over static frames); alarms during press/release are counted apart."""


def _nonslip_mask(rec: CalibrationRecording, events: list[tuple[int, int, float]]) -> np.ndarray:
    m = rec.in_contact.any(axis=1) & np.isin(rec.event, QUIET_EVENTS)
    for a, b, _ in events:
        m[a:b] = False
    return m


def validate_theta_s(rec: CalibrationRecording, theta_s: float, events, frame_mask: np.ndarray) -> SlipValidation:
    """TPR = detected slip events / events; FPR = alarms (S_y >= theta_s on an in-contact sensor)
    over the quiet non-slip frames selected by ``frame_mask``."""
    detected = sum(1 for *_, peak in events if np.isfinite(peak) and peak >= theta_s)
    sy = _frame_sy_max(rec)[frame_mask]
    alarms = int(np.sum(sy >= theta_s))
    return SlipValidation(
        theta_s=theta_s,
        tpr=detected / len(events) if events else None,
        fpr=alarms / sy.size if sy.size else None,
        n_events=len(events),
        n_frames=int(sy.size),
        detected=detected,
        false_alarms=alarms,
    )


def _place(lo: float, hi: float, placement: float) -> float:
    return lo + placement * (hi - lo)


def _theta_s(static_sy: np.ndarray, peaks: list[float], placement: float) -> tuple[float, float, float]:
    noise = percentile(static_sy, 99.9, "theta_s noise ceiling")
    weakest = float(np.nanmin(peaks))
    if not noise <= weakest:
        raise ValueError(ERR_SLIP_OVERLAP.format(noise=noise, weakest=weakest))
    return _place(noise, weakest, placement), noise, weakest


# ---------------------------------------------------------------------- main entry
def calibrate_thresholds(
    recording: CalibrationRecording,
    base: ReflexParams | None = None,
    slip_placement: float = 0.5,
    release_placement: float = 0.1,
    peak_window: int = 1,
    split_block: int = 50,
) -> CalibrationResult:
    """Derive theta_q, f_lim, theta_s, theta_c and f_stop from ``recording`` (see module doc).

    ``base`` supplies everything not calibrated here (gains, gamma, alpha, ...); tau, n_min and
    the flow backend are those the recording was made with. Raises ``ValueError`` with an
    ``ERR_*`` text when the data cannot support a threshold (no static hold, no slip, overlap).
    """
    rec = recording
    for name, v in (("slip_placement", slip_placement), ("release_placement", release_placement)):
        if not 0.0 <= v < 1.0:
            raise ValueError(ERR_PLACEMENT.format(name=name, value=v))
    if base is not None and base.flow_backend != rec.flow_backend:
        raise ValueError(ERR_BACKEND_MISMATCH.format(rec=rec.flow_backend, base=base.flow_backend))
    base = base if base is not None else ReflexParams(flow_backend=rec.flow_backend)
    contact = rec.in_contact
    static = (rec.event == "static") & contact.all(axis=1) & ~rec.slip_true
    if static.sum() < MIN_STATIC:
        raise ValueError(ERR_NO_STATIC.format(n=int(static.sum()), need=MIN_STATIC))
    der: dict[str, Derivation] = {}
    samples: dict[str, np.ndarray] = {}

    # --- theta_q, f_lim: percentiles of the static hold
    static_sy = rec.sy_raw[static].ravel()
    samples["static_sy"] = static_sy
    theta_q = percentile(static_sy, 95.0, "theta_q")
    der["theta_q"] = Derivation("theta_q", theta_q, "P95 of raw S_y over static-hold frames (both sensors)",
                                95.0, static_sy.size)
    static_fn = rec.fn_raw[static].max(axis=1)
    samples["static_fn"] = static_fn
    f_lim = percentile(static_fn, 99.9, "f_lim")
    der["f_lim"] = Derivation("f_lim", f_lim, "P99.9 of max(F_n_raw L, R) over static-hold frames", 99.9,
                              static_fn.size)

    # --- theta_s: conservative gap rule, validated on a held-out split
    events = slip_events(rec, peak_window)
    events = [e for e in events if np.isfinite(e[2])]
    if not events:
        raise ValueError(ERR_NO_SLIP)
    peaks = [e[2] for e in events]
    samples["slip_peaks"] = np.asarray(peaks)
    theta_s, sy_noise, weakest = _theta_s(static_sy, peaks, slip_placement)
    der["theta_s"] = Derivation(
        "theta_s", theta_s,
        f"P99.9(static S_y) <= theta_s <= weakest slip peak, at {slip_placement:g} of the gap",
        99.9, static_sy.size, len(events),
        details={"noise_p99_9": sy_noise, "weakest_slip": weakest, "strongest_slip": float(max(peaks)),
                 "separation_min_over_p95": weakest / theta_q if theta_q > 0 else math.inf},
    )
    nonslip = _nonslip_mask(rec, events)
    fit_frames, fit_events, test_events = _split_masks(rec, events, split_block)
    fit_static = rec.sy_raw[static & fit_frames].ravel()
    if fit_events and fit_static.size >= MIN_STATIC // 2:
        theta_fit, *_ = _theta_s(fit_static, [e[2] for e in fit_events], slip_placement)
    else:
        theta_fit = theta_s
    heldout_quiet = nonslip & ~fit_frames
    heldout = validate_theta_s(rec, theta_fit, test_events, heldout_quiet)
    heldout_static = validate_theta_s(rec, theta_fit, test_events, heldout_quiet & (rec.event == "static"))
    insample = validate_theta_s(rec, theta_s, events, nonslip)
    # disturbances labelled non-slip (press, release, ...) move the gel too; report, not score
    busy = _nonslip_mask(rec, events) | rec.slip_true
    busy = rec.in_contact.any(axis=1) & (rec.event != "closing") & ~busy
    for a, b, _ in events:
        busy[a:b] = False
    der["theta_s"].details["alarms_in_other_events"] = int(np.sum(_frame_sy_max(rec)[busy] >= theta_s))
    der["theta_s"].details["frames_in_other_events"] = int(busy.sum())

    # --- theta_c: load-decrease dips of dC_y against the static-hold CoP noise. A dip counts
    # only on frames where R3 could act (dual contact, EMA shear below theta_q): during the
    # release motion itself the shear gate is closed, and the dip the controller can use is the
    # one left once the gel has settled, in the event window (the release and the unlabelled
    # frames after it, up to the next event).
    dcy = background_dcy(rec, base.alpha_bg)
    static_dcy = dcy[static & np.isfinite(dcy)]
    samples["static_dcy"] = static_dcy
    dips, n_loud = release_dips(rec, dcy, ema_max(rec.sy_raw, base.alpha, rec.episode) < theta_q)
    n_release = len(dips) + n_loud
    samples["release_dips"] = dips
    dips = dips.tolist()
    theta_c = base.theta_c
    if dips and static_dcy.size:
        noise_c = min(percentile(static_dcy, 0.1, "theta_c noise"), 0.0)
        weakest_dip = max(dips)
        if not weakest_dip < noise_c:
            raise CopOverlapError(ERR_COP_OVERLAP.format(noise=noise_c, weakest=weakest_dip))
        theta_c = _place(weakest_dip, noise_c, release_placement)
        der["theta_c"] = Derivation(
            "theta_c", theta_c,
            f"weakest load-decrease dip <= theta_c <= P0.1(static dC_y), at {release_placement:g} of the gap "
            "from the dips (weak end of the release cluster)",
            0.1, static_dcy.size, len(dips),
            details={"noise_p0_1": noise_c, "weakest_dip": weakest_dip, "strongest_dip": min(dips),
                     "release_events": n_release, "events_never_quiet": n_loud},
        )
    else:
        why = "no 'release' (load-decrease) event with dual contact and quiet shear"
        warnings.warn(WARN_KEPT.format(name="theta_c", why=why, value=theta_c), stacklevel=2)
        der["theta_c"] = Derivation("theta_c", theta_c, f"not derived: {why}", derived=False)

    # --- f_stop: weakest dual-contact onset during closing, above no-contact noise
    fn_min = rec.fn_raw.min(axis=1)
    onsets = []
    for a, b in contiguous_runs(rec.event == "closing", rec.episode):
        dual = np.flatnonzero(contact[a:b].all(axis=1))
        if dual.size:
            onsets.append(float(fn_min[a + dual[0]]))
    no_contact = ~contact.any(axis=1)
    samples["onset_fn"] = np.asarray(onsets)
    samples["nocontact_fn"] = fn_min[no_contact]
    f_stop = base.f_stop
    if onsets:
        noise_fn = percentile(fn_min[no_contact], 99.9, "f_stop noise") if no_contact.any() else 0.0
        f_stop = min(onsets)
        if not f_stop > noise_fn:
            raise ValueError(ERR_ONSET_NOISE.format(onset=f_stop, noise=noise_fn))
        der["f_stop"] = Derivation(
            "f_stop", f_stop, "weakest dual-contact onset min(F_n_raw L, R) over closings (> P99.9 no-contact)",
            99.9, int(no_contact.sum()), len(onsets),
            details={"noise_p99_9": noise_fn, "strongest_onset": max(onsets)},
        )
    else:
        why = "no 'closing' run reached dual contact"
        warnings.warn(WARN_KEPT.format(name="f_stop", why=why, value=f_stop), stacklevel=2)
        der["f_stop"] = Derivation("f_stop", f_stop, f"not derived: {why}", derived=False)
    if not f_stop < f_lim:
        raise ValueError(ERR_FLIM_ORDER.format(f_stop=f_stop, f_lim=f_lim))

    ceilings = _grip_ceilings(rec, static, f_stop, der, samples)

    der["tau"] = Derivation("tau", rec.tau, "P98 of |I - I_ref| over no-contact frames (estimate_noise_floor)",
                            98.0, sum(n.n_pixels for n in rec.noise), derived=bool(rec.noise))
    der["n_min"] = Derivation("n_min", rec.n_min, "max(kernel area, largest noise-only support + 1)",
                              None, sum(n.n_frames for n in rec.noise), derived=bool(rec.noise))
    params = base.replace(
        tau=rec.tau, n_min=rec.n_min, flow_backend=rec.flow_backend, theta_q=theta_q, theta_s=theta_s,
        f_lim=f_lim, theta_c=theta_c, f_stop=f_stop, **ceilings,
        source=f"noise-statistics calibration ({len(rec)} frames, backend {rec.flow_backend})",
        notes={"calibration": {k: {"value": d.value, "rule": d.rule, "derived": d.derived} for k, d in der.items()}},
    )
    if rec.frame_shape is not None:
        params.notes[RESOLUTION_NOTE] = [rec.frame_shape[1], rec.frame_shape[0]]
    return CalibrationResult(params=params, derivations=der, heldout=heldout, insample=insample,
                             heldout_static=heldout_static, samples=samples, noise=list(rec.noise))


def closing_stop_strokes(rec: CalibrationRecording, f_stop: float) -> np.ndarray:
    """Per frame, the measured stroke at its episode's closing stop (the first frame of a
    'closing' run with min(F_n_raw L, R) >= ``f_stop``, where Algorithm 1 sets p_hold); NaN for
    frames before any stop or without a gripper recording."""
    out = np.full(len(rec), np.nan)
    if rec.gripper is None:
        return out
    fn_min = rec.fn_raw.min(axis=1)
    for a, b in contiguous_runs(rec.event == "closing", rec.episode):
        hit = np.flatnonzero(fn_min[a:b] >= f_stop)
        if not hit.size:
            continue
        i = a + int(hit[0])
        end = b
        while end < len(rec) and rec.episode[end] == rec.episode[i] and rec.event[end] != "closing":
            end += 1
        out[i:end] = rec.gripper[i, 0]
    return out


def _grip_ceilings(rec: CalibrationRecording, static: np.ndarray, f_stop: float,
                   der: dict[str, Derivation], samples: dict[str, np.ndarray]) -> dict[str, float | None]:
    """e_lim and squeeze_lim from the static hold's measured gripper state (None without one)."""
    if rec.gripper is None:  # no entry: the ceiling is simply not calibrated (params None)
        return {}
    effort = np.abs(rec.gripper[static, 1])
    samples["static_effort"] = effort
    e_lim = percentile(effort, 99.9, "e_lim")
    der["e_lim"] = Derivation("e_lim", e_lim, "P99.9 of the measured effort over static-hold frames", 99.9,
                              effort.size)
    squeeze = (closing_stop_strokes(rec, f_stop) - rec.gripper[:, 0])[static]
    squeeze = squeeze[np.isfinite(squeeze)]
    samples["static_squeeze"] = squeeze
    out: dict[str, float | None] = {"e_lim": e_lim if e_lim > 0 else None}
    if squeeze.size:
        sq = percentile(squeeze, 99.9, "squeeze_lim")
        der["squeeze_lim"] = Derivation("squeeze_lim", sq, "P99.9 of (stroke at the closing stop - measured "
                                        "stroke) over static-hold frames", 99.9, squeeze.size)
        out["squeeze_lim"] = sq if sq > 0 else None
    return out
