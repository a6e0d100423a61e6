"""Shear proxy backends: S_y = median over the contact support of |v_y| (paper eq. (5)).

Every backend returns S_y in full-resolution pixels per frame, whatever resolution the flow is
computed at, so thresholds keep their meaning; each backend still needs its own calibration of
``theta_s`` / ``theta_q`` because their noise floors differ slightly (see docs/reflex.md).

- ``farneback_full``: the paper's definition, Farneback on the whole frame (reference, slow).
- ``farneback_roi``: Farneback on the bounding box of the contact support plus a margin,
  optionally downscaled (``flow_downscale``); the margin keeps the border effects of the crop
  away from the contact pixels.
- ``dis``: OpenCV's DIS optical flow on the same ROI.
"""

from __future__ import annotations

from typing import Protocol

import cv2
import numpy as np

from tactilereflex_gym.reflex.params import FLOW_BACKENDS, ReflexParams

ERR_UNKNOWN_BACKEND = "unknown flow backend {name!r}: choose one of " + ", ".join(FLOW_BACKENDS)
ERR_UNKNOWN_DIS_PRESET = "unknown dis_preset {name!r}: choose one of ultrafast, fast, medium"

_DIS_PRESETS = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}


class ShearBackend(Protocol):
    """Computes S_y between two consecutive frames of one sensor."""

    def shear(self, prev: np.ndarray, cur: np.ndarray, mask: np.ndarray) -> float:
        """Median |v_y| (full-resolution px/frame) over ``mask`` (uint8, nonzero = support)."""
        ...


def _roi(mask: np.ndarray, margin: int, step: int) -> tuple[int, int, int, int]:
    """Bounding box of the support grown by ``margin``, clipped to the image, sides multiple of step."""
    x, y, w, h = cv2.boundingRect(mask)
    rows, cols = mask.shape
    x0, y0 = max(0, x - margin), max(0, y - margin)
    x1, y1 = min(cols, x + w + margin), min(rows, y + h + margin)
    # round the sides down to a multiple of the downscale so that low-res pixel i covers
    # full-res pixels [step*i, step*(i+1)) exactly
    x1 = x0 + max(step, (x1 - x0) // step * step)
    y1 = y0 + max(step, (y1 - y0) // step * step)
    return x0, y0, min(x1, cols), min(y1, rows)


def _median_abs_vy(vy: np.ndarray, mask: np.ndarray, scale: float) -> float:
    sel = vy[mask > 0]
    if sel.size == 0:
        return 0.0
    return float(np.median(np.abs(sel))) * scale


class _RoiBackend:
    """Shared ROI / downscale handling; subclasses provide ``_flow_y`` on the (scaled) crop."""

    def __init__(self, margin: int, downscale: int) -> None:
        self.margin = margin
        self.downscale = downscale

    def _flow_y(self, prev: np.ndarray, cur: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def shear(self, prev: np.ndarray, cur: np.ndarray, mask: np.ndarray) -> float:
        d = self.downscale
        x0, y0, x1, y1 = _roi(mask, self.margin, d)
        p, c, m = prev[y0:y1, x0:x1], cur[y0:y1, x0:x1], mask[y0:y1, x0:x1]
        if d > 1:
            size = ((x1 - x0) // d, (y1 - y0) // d)
            if min(size) < 1:
                return 0.0
            p = cv2.resize(p, size, interpolation=cv2.INTER_AREA)
            c = cv2.resize(c, size, interpolation=cv2.INTER_AREA)
            # pixel centre of each low-res cell, so the support is sampled where the flow is
            m = m[d // 2 :: d, d // 2 :: d][: size[1], : size[0]]
        vy = self._flow_y(np.ascontiguousarray(p), np.ascontiguousarray(c))
        return _median_abs_vy(vy, m, float(d))


class FarnebackBackend(_RoiBackend):
    """Farneback flow, on the contact ROI (``roi=True``) or on the full frame (paper reference)."""

    def __init__(self, params: ReflexParams, roi: bool = True) -> None:
        super().__init__(params.flow_roi_margin, params.flow_downscale if roi else 1)
        self.roi = roi
        self.args = (
            0.5,
            params.farneback_levels,
            params.farneback_winsize,
            params.farneback_iterations,
            params.farneback_poly_n,
            params.farneback_poly_sigma,
            0,
        )

    def _flow_y(self, prev: np.ndarray, cur: np.ndarray) -> np.ndarray:
        return cv2.calcOpticalFlowFarneback(prev, cur, None, *self.args)[..., 1]

    def shear(self, prev: np.ndarray, cur: np.ndarray, mask: np.ndarray) -> float:
        if self.roi:
            return super().shear(prev, cur, mask)
        return _median_abs_vy(self._flow_y(prev, cur), mask, 1.0)


class DisBackend(_RoiBackend):
    """DIS optical flow (one instance per sensor: the OpenCV object keeps state, not thread-safe)."""

    def __init__(self, params: ReflexParams) -> None:
        super().__init__(params.flow_roi_margin, params.flow_downscale)
        if params.dis_preset not in _DIS_PRESETS:
            raise ValueError(ERR_UNKNOWN_DIS_PRESET.format(name=params.dis_preset))
        self._dis = cv2.DISOpticalFlow_create(_DIS_PRESETS[params.dis_preset])

    def _flow_y(self, prev: np.ndarray, cur: np.ndarray) -> np.ndarray:
        return self._dis.calc(prev, cur, None)[..., 1]


def make_backend(params: ReflexParams) -> ShearBackend:
    """The backend named by ``params.flow_backend`` (a new instance: use one per sensor)."""
    name = params.flow_backend
    if name == "farneback_roi":
        return FarnebackBackend(params, roi=True)
    if name == "farneback_full":
        return FarnebackBackend(params, roi=False)
    if name == "dis":
        return DisBackend(params)
    raise ValueError(ERR_UNKNOWN_BACKEND.format(name=name))
