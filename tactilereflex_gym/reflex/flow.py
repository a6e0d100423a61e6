"""Shear proxy backends: S_y = median over the contact support of |v_y| (paper eq. (5)).

Every backend returns S_y in full-resolution pixels per frame, whatever resolution the flow is
computed at, so thresholds keep their meaning; each backend still needs its own calibration of
``theta_s`` / ``theta_q`` because their noise floors differ slightly (see docs/reflex.md).

- ``farneback_full``: the paper's definition, Farneback on the whole frame (reference, slow).
- ``farneback_roi`` (default): the same Farneback, at full resolution, only where it is needed.
  A contact whose ROI (bounding box of the support plus ``flow_roi_margin``) fits in
  ``flow_max_pixels`` is processed as one crop; a larger one is sampled by ``flow_tile``-sized
  tiles spread over the support (a Fibonacci lattice over its bounding box), each with the margin,
  packed side by side into one mosaic and processed by one Farneback call. With a margin of at
  least 12 px the flow inside a crop or tile equals the full-frame flow pixel for pixel (measured
  for the standard parameters), so S_y differs from ``farneback_full`` only by the median being
  taken over a spatial sample of the support instead of all of it; the cost is bounded by the
  pixel budget whatever the contact size. ``flow_downscale > 1`` instead runs Farneback on the
  ROI downscaled (faster, but it blurs static gel structure and reads S_y higher).
- ``dis``: OpenCV's DIS optical flow on the ROI.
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


def _fibonacci_cells(occupied: np.ndarray, k: int) -> list[tuple[int, int]]:
    """k distinct occupied cells (row, col) nearest to a Fibonacci lattice over the cell grid."""
    rows, cols = np.nonzero(occupied)
    if rows.size <= k:
        return list(zip(rows.tolist(), cols.tolist(), strict=True))
    ny, nx = occupied.shape
    golden = (np.sqrt(5.0) - 1.0) / 2.0
    t = np.arange(k) + 0.5
    targets = np.stack([(t / k) * ny, np.mod(t * golden, 1.0) * nx], axis=1) - 0.5
    cells = np.stack([rows, cols], axis=1).astype(float)
    chosen: list[int] = []
    free = np.ones(rows.size, bool)
    for ty, tx in targets:
        d = (cells[:, 0] - ty) ** 2 + (cells[:, 1] - tx) ** 2
        d[~free] = np.inf
        i = int(np.argmin(d))
        free[i] = False
        chosen.append(i)
    return [(int(rows[i]), int(cols[i])) for i in sorted(chosen)]


class FarnebackBackend(_RoiBackend):
    """Farneback flow, on the contact ROI / tiles (``roi=True``) or on the full frame (paper reference)."""

    def __init__(self, params: ReflexParams, roi: bool = True) -> None:
        super().__init__(params.flow_roi_margin, params.flow_downscale if roi else 1)
        self.roi = roi
        self.max_pixels = params.flow_max_pixels
        self.tile = params.flow_tile
        self.last_sampled_pixels = 0
        """Support pixels the last median was taken over (diagnostics)."""
        self.last_tiles: list[tuple[int, int]] = []
        """Top-left corners of the tiles sampled in the last call ([] for a single crop)."""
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
        if not self.roi:
            self.last_sampled_pixels = int(cv2.countNonZero(mask))
            return _median_abs_vy(self._flow_y(prev, cur), mask, 1.0)
        if self.downscale > 1:
            return super().shear(prev, cur, mask)
        x0, y0, x1, y1 = _roi(mask, self.margin, 1)
        if (x1 - x0) * (y1 - y0) <= self.max_pixels:
            m = mask[y0:y1, x0:x1]
            self.last_tiles = []
            self.last_sampled_pixels = int(cv2.countNonZero(m))
            vy = self._flow_y(np.ascontiguousarray(prev[y0:y1, x0:x1]), np.ascontiguousarray(cur[y0:y1, x0:x1]))
            return _median_abs_vy(vy, m, 1.0)
        return self._tiled(prev, cur, mask)

    def _tiled(self, prev: np.ndarray, cur: np.ndarray, mask: np.ndarray) -> float:
        t, mg = self.tile, self.margin
        h, w = mask.shape
        bx, by, bw, bh = cv2.boundingRect(mask)
        nx, ny = -(-bw // t), -(-bh // t)
        # occupancy of each t x t cell of the support's bounding box in one resize
        box = np.zeros((ny * t, nx * t), np.uint8)
        sub = mask[by : by + ny * t, bx : bx + nx * t]
        box[: sub.shape[0], : sub.shape[1]] = sub
        occ = cv2.resize(box, (nx, ny), interpolation=cv2.INTER_AREA)
        # every cell touching the support is a candidate, so that edge cells are sampled as often
        # as they occur: each tile then contributes its support pixels, and the sample keeps the
        # population's centre/edge mix (the edges of a contact are where the flow is noisiest)
        occupied = occ > 0
        slot = t + 2 * mg
        k = max(1, self.max_pixels // (slot * slot))
        cells = _fibonacci_cells(occupied, k)
        mos_p = np.empty((slot, slot * len(cells)), np.uint8)
        mos_c = np.empty_like(mos_p)
        origins = []
        for n, (r, c) in enumerate(cells):
            cx = min(max(bx + c * t, 0), w - t)
            cy = min(max(by + r * t, 0), h - t)
            origins.append((cx, cy))
            wx0, wy0, wx1, wy1 = cx - mg, cy - mg, cx + t + mg, cy + t + mg
            cx0, cy0, cx1, cy1 = max(wx0, 0), max(wy0, 0), min(wx1, w), min(wy1, h)
            pads = (cy0 - wy0, wy1 - cy1, cx0 - wx0, wx1 - cx1)
            for src, dst in ((prev, mos_p), (cur, mos_c)):
                win = src[cy0:cy1, cx0:cx1]
                if any(pads):
                    win = cv2.copyMakeBorder(win, *pads, cv2.BORDER_REPLICATE)
                dst[:, n * slot : (n + 1) * slot] = win
        vy = self._flow_y(mos_p, mos_c)
        vals = []
        for n, (cx, cy) in enumerate(origins):
            inner = vy[mg : mg + t, n * slot + mg : n * slot + mg + t]
            vals.append(inner[mask[cy : cy + t, cx : cx + t] > 0])
        sel = np.concatenate(vals) if vals else np.empty(0, np.float32)
        self.last_tiles = origins
        self.last_sampled_pixels = int(sel.size)
        return float(np.median(np.abs(sel))) if sel.size else 0.0


class DisBackend(_RoiBackend):
    """DIS optical flow (one instance per sensor: the OpenCV object keeps state, not thread-safe)."""

    def __init__(self, params: ReflexParams) -> None:
        super().__init__(params.flow_roi_margin, params.flow_downscale)
        if params.dis_preset not in _DIS_PRESETS:
            raise ValueError(ERR_UNKNOWN_DIS_PRESET.format(name=params.dis_preset))
        self._preset = params.dis_preset
        self._dis = cv2.DISOpticalFlow_create(_DIS_PRESETS[params.dis_preset])

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_dis"] = None  # OpenCV objects do not pickle; the flow keeps no state between calls
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._dis = cv2.DISOpticalFlow_create(_DIS_PRESETS[self._preset])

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
