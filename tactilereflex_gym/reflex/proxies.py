"""The three image-level tactile proxies of paper Sec. III-A, per sensor, with EMA and aggregation.

Per sensor s: dI = |I_t - I_ref| (eq. 1), contact mask dI > tau then morphological opening,
support U_t, tactile weight W = dI^gamma on U_t (eq. 2), F_n_raw = sum(W) / (H W) (eq. 3),
centre of pressure C = sum(W u) / sum(W) in pixels (eq. 4), S_y_raw = median over U_t of |v_y|
(eq. 5, backend in :mod:`flow`). EMA on F_n and S_y (table ``tab:raw_ema``), element-wise max
over sensors, and the mean C_y of both sensors only with dual contact (eq. 4b).
"""

from __future__ import annotations

import math
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from typing import Any

import cv2
import numpy as np

from tactilereflex_gym.reflex.flow import make_backend
from tactilereflex_gym.reflex.frame_noise import noise_threshold, noisy_rows, row_noise_level
from tactilereflex_gym.reflex.frames import ERR_REF_MISMATCH, check_pair
from tactilereflex_gym.reflex.params import RESOLUTION_NOTE, ReflexParams

WARN_RESOLUTION = (
    "tactile frames are {w}x{h} but these reflex parameters were calibrated on {cw}x{ch} frames: the "
    "pixel thresholds (theta_s, theta_c, n_min) do not transfer; calibrate at {w}x{h} "
    "(tactilereflex calibrate --resolution {w}x{h}) or render {cw}x{ch} frames"
)
ERR_NO_REFERENCE = (
    "TactileProxies.update() called before a no-contact reference exists: call "
    "set_reference(left, right) with frames of the open gripper first"
)

# sampling stride of the frame-wide statistics (brightness offset, uniform-frame check): a
# 60x80 grid at 640x480 estimates a median to well under a grey level at a fraction of the cost
_GRID = 8
# a frame whose sampled grey levels span fewer than this many levels (P2..P98) carries no
# image (camera dropout, lens cap, saturated exposure)
_MIN_SPREAD = 2.0
# fewest background grid samples for a brightness-offset estimate
_MIN_BACKGROUND = 25


def _ema(prev: float | None, raw: float, alpha: float) -> float | None:
    """One EMA step. A non-finite ``raw`` leaves the EMA as it was: that cycle's reading is
    invalid, and one NaN must not stay in the average for the rest of the grasp."""
    if not math.isfinite(raw):
        return prev
    return raw if prev is None else alpha * raw + (1 - alpha) * prev


def _max_or_nan(a: float, b: float) -> float:
    """max(a, b), NaN when either is NaN (Python's max silently drops a NaN in second position)."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    return max(a, b)


def _roughness(frame: np.ndarray) -> float:
    """Mean |horizontal neighbour difference| on every 8th row: a gel image is smooth, garbage
    (corrupted transfer, random noise) is not."""
    rows = frame[::_GRID].astype(np.int16)
    return float(np.abs(np.diff(rows, axis=1)).mean())


@dataclass(frozen=True)
class SensorReading:
    """Proxies of one sensor in one cycle (image quantities in full-resolution pixels)."""

    fn_raw: float
    """Contact intensity sum(W)/(H W), dimensionless."""
    cop: tuple[float, float] | None
    """Centre of pressure (x, y) in pixels; None when not in contact."""
    sy_raw: float
    """Median |v_y| over the support, px/frame; 0 without contact or previous frame."""
    support: int
    """Pixel count of the contact support U_t."""
    in_contact: bool
    """support >= n_min."""
    fn_ema: float
    sy_ema: float
    valid: bool = True
    """False when the frame is implausible (uniform image, rough or noisy rows (see
    :mod:`~tactilereflex_gym.reflex.frame_noise`), support over max_support_fraction) or a proxy
    is not finite."""
    brightness_offset: float = 0.0
    """Global grey-level offset of I - I_ref that was cancelled."""

    @property
    def cop_y(self) -> float | None:
        return None if self.cop is None else self.cop[1]


@dataclass(frozen=True)
class ProxyReading:
    """Both sensors' proxies and the aggregates the controller uses."""

    left: SensorReading
    right: SensorReading
    fn_ema_max: float
    sy_ema_max: float
    cop_y_mean: float | None
    """Mean C_y of both sensors; None without dual contact."""
    dual_contact: bool

    @property
    def valid(self) -> bool:
        """Both frames plausible; the controller does nothing that tightens on an invalid reading."""
        return self.left.valid and self.right.valid

    def to_dict(self) -> dict[str, Any]:
        """Flat JSON-able dict (``left_fn_raw``, ``right_cop_y``, ..., aggregates)."""
        out: dict[str, Any] = {}
        for side, r in (("left", self.left), ("right", self.right)):
            d = asdict(r)
            cop = d.pop("cop")
            d["cop_x"], d["cop_y"] = (None, None) if cop is None else (float(cop[0]), float(cop[1]))
            out.update({f"{side}_{k}": v for k, v in d.items()})
        out.update(
            fn_ema_max=self.fn_ema_max,
            sy_ema_max=self.sy_ema_max,
            cop_y_mean=self.cop_y_mean,
            dual_contact=self.dual_contact,
            valid=self.valid,
        )
        return out


class SensorPipeline:
    """One sensor's stage of :class:`TactileProxies`: reference image, previous frame, EMAs, its own
    flow backend. The calibration uses its :meth:`difference` so that tau thresholds exactly the dI
    the proxies compute."""

    def __init__(self, params: ReflexParams) -> None:
        self.p = params
        self.backend = make_backend(params)
        self.kernel = np.ones((params.morph_kernel, params.morph_kernel), np.uint8)
        # W = dI^gamma through a 256-entry table: dI is uint8, so this is exact and far cheaper
        # than a per-pixel power
        self.lut = (np.arange(256, dtype=np.float64) ** params.gamma).astype(np.float32)
        self.ref_f: np.ndarray | None = None
        self.ref_u8: np.ndarray | None = None
        self.ref_rough = 1.0
        self.noise_limit = math.inf
        self.reset()

    def reset(self) -> None:
        self.prev: np.ndarray | None = None
        self.prev_mask: np.ndarray | None = None
        self.offset = 0.0
        self.fn_ema: float | None = None
        self.sy_ema: float | None = None

    def set_reference(self, frame: np.ndarray) -> None:
        self.ref_f = frame.astype(np.float32)
        self.ref_u8 = frame.copy()
        self.ref_rough = max(_roughness(frame), 1.0)
        # the reference is a no-contact frame: its row noise level is this camera's own
        self.noise_limit = noise_threshold(row_noise_level(frame))

    def refresh_reference(self, frame: np.ndarray) -> None:
        assert self.ref_f is not None
        cv2.accumulateWeighted(frame, self.ref_f, self.p.ref_alpha)
        self.ref_u8 = cv2.convertScaleAbs(self.ref_f)  # rounds and saturates to uint8

    def difference(self, frame: np.ndarray) -> tuple[np.ndarray, float, bool]:
        """dI (uint8), the cancelled brightness offset, and whether the frame carries an image."""
        assert self.ref_u8 is not None
        grid = frame[::_GRID, ::_GRID]
        lo, hi = np.percentile(grid, (2, 98))
        plausible = (bool(hi - lo >= _MIN_SPREAD) and _roughness(frame) <= self.p.max_roughness_ratio * self.ref_rough
                     and noisy_rows(frame, self.noise_limit) == 0)
        if not self.p.brightness_compensation:
            return cv2.absdiff(frame, self.ref_u8), 0.0, plausible
        # the global shift is the median of I - I_ref over the grid pixels that were not in
        # contact on the previous frame: contact must not pull the estimate up (that would lower
        # dI and F_n, i.e. weaken force protection). With under 10 % of the gel free of contact
        # the whole grid is used (the estimate is then biased towards the contact level).
        signed = grid.astype(np.int16) - self.ref_u8[::_GRID, ::_GRID]
        background = signed
        if self.prev_mask is not None:
            background = signed[self.prev_mask[::_GRID, ::_GRID] == 0]
        if background.size < max(_MIN_BACKGROUND, grid.size // 10):
            background = signed
        self.offset = float(np.median(background))
        offset = self.offset
        diff = cv2.subtract(frame, self.ref_u8, dtype=cv2.CV_16S)
        return cv2.convertScaleAbs(diff, alpha=1.0, beta=-offset), offset, plausible

    def process(self, frame: np.ndarray) -> tuple[SensorReading, np.ndarray]:
        p = self.p
        d_i, offset, plausible = self.difference(frame)
        _, mask = cv2.threshold(d_i, p.tau, 255, cv2.THRESH_BINARY)
        if p.morph_kernel > 1:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self.kernel)
        support = int(cv2.countNonZero(mask))
        weight = cv2.LUT(cv2.bitwise_and(d_i, mask), self.lut)
        m = cv2.moments(weight)
        h, w = frame.shape
        fn_raw = float(m["m00"]) / (h * w)
        in_contact = support >= p.n_min
        cop = (m["m10"] / m["m00"], m["m01"] / m["m00"]) if in_contact and m["m00"] > 0 else None
        sy_raw = 0.0
        if in_contact and self.prev is not None:
            sy_raw = float(self.backend.shear(self.prev, frame, mask))
        valid = (plausible and support <= p.max_support_fraction * h * w and math.isfinite(sy_raw)
                 and math.isfinite(fn_raw))
        self.fn_ema = _ema(self.fn_ema, fn_raw, p.alpha)
        self.sy_ema = _ema(self.sy_ema, sy_raw, p.alpha)
        self.prev = frame
        # grown by the opening kernel so the contact's faint rim stays out of the background sample
        self.prev_mask = cv2.dilate(mask, self.kernel) if p.brightness_compensation else None
        reading = SensorReading(
            fn_raw=fn_raw,
            cop=cop,
            sy_raw=sy_raw,
            support=support,
            in_contact=in_contact,
            fn_ema=math.nan if self.fn_ema is None else self.fn_ema,
            sy_ema=math.nan if self.sy_ema is None else self.sy_ema,
            valid=valid,
            brightness_offset=offset,
        )
        return reading, mask


class TactileProxies:
    """Turns (left, right) tactile frames into a :class:`ProxyReading` per cycle.

    ``I_ref`` is set by :meth:`set_reference` and afterwards refreshed (rate ``ref_alpha``) only on
    cycles where neither sensor is in contact, so a held object is never absorbed into it.
    """

    def __init__(self, params: ReflexParams | None = None) -> None:
        self.params = params if params is not None else ReflexParams()
        self._sensors = (SensorPipeline(self.params), SensorPipeline(self.params))
        # one worker: the right sensor runs there while the calling thread does the left one
        self._pool = ThreadPoolExecutor(max_workers=1) if self.params.parallel_sensors else None
        self._warned_resolution = False
        self._shape: tuple[int, int] | None = None
        self.last_masks: tuple[np.ndarray, np.ndarray] | None = None
        """Contact masks of the last update (uint8, 255 = support), for display and calibration."""

    def __getstate__(self) -> dict:
        # the worker thread cannot be pickled or deep-copied (vector envs, checkpoints): recreate it
        state = self.__dict__.copy()
        state["_pool"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self.params.parallel_sensors:
            self._pool = ThreadPoolExecutor(max_workers=1)

    @property
    def has_reference(self) -> bool:
        return self._shape is not None

    def set_reference(self, left: np.ndarray, right: np.ndarray) -> None:
        """Take the no-contact reference I_ref from one frame of each sensor (open gripper)."""
        lf, rf = check_pair(left, right)
        calibrated = self.params.notes.get(RESOLUTION_NOTE)
        if calibrated and tuple(calibrated) != (lf.shape[1], lf.shape[0]) and not self._warned_resolution:
            # theta_s, theta_c and n_min are in pixels of the calibration frames: at another size
            # slip and release fire at the wrong speeds (and F_n's contact gate changes)
            warnings.warn(WARN_RESOLUTION.format(w=lf.shape[1], h=lf.shape[0], cw=calibrated[0], ch=calibrated[1]),
                          stacklevel=2)
            self._warned_resolution = True  # once per instance, not every episode
        for s, f in zip(self._sensors, (lf, rf), strict=True):
            s.set_reference(f)
            s.reset()
        self._shape = lf.shape

    def reset(self) -> None:
        """Forget the EMA state and previous frames (a new episode); the reference is kept."""
        for s in self._sensors:
            s.reset()

    def close(self) -> None:
        """Stop the worker threads (also done at interpreter exit)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def update(self, left: np.ndarray, right: np.ndarray, refresh_reference: bool = True) -> ProxyReading:
        """Proxies of one cycle. ``refresh_reference=False`` freezes I_ref (e.g. while holding)."""
        if self._shape is None:
            raise RuntimeError(ERR_NO_REFERENCE)
        lf, rf = check_pair(left, right)
        if lf.shape != self._shape:
            raise ValueError(ERR_REF_MISMATCH.format(shape=lf.shape, ref=self._shape))
        sl, sr = self._sensors
        if self._pool is not None:
            fut = self._pool.submit(sr.process, rf)
            (rl, ml), (rr, mr) = sl.process(lf), fut.result()
        else:
            (rl, ml), (rr, mr) = sl.process(lf), sr.process(rf)
        self.last_masks = (ml, mr)
        if refresh_reference and not rl.in_contact and not rr.in_contact and rl.valid and rr.valid:
            sl.refresh_reference(lf)
            sr.refresh_reference(rf)
        dual = rl.in_contact and rr.in_contact
        cop_y_mean = 0.5 * (rl.cop[1] + rr.cop[1]) if dual and rl.cop and rr.cop else None
        return ProxyReading(
            left=rl,
            right=rr,
            fn_ema_max=_max_or_nan(rl.fn_ema, rr.fn_ema),
            sy_ema_max=_max_or_nan(rl.sy_ema, rr.sy_ema),
            cop_y_mean=cop_y_mean,
            dual_contact=dual,
        )
