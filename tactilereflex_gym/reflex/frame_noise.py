"""Noise and torn-frame check, shared by the reflex proxies and the tactile camera watchdog.

A bad cable or a USB transfer error gives frames of noise, or frames whose tail after the error is
garbage ("torn"), not only black or saturated ones. Optical flow on such rows reads as shear, i.e.
slip, i.e. more squeeze, so they must be caught before the reflex or the robot acts on them.

**Statistic.** For every ``ROW_STEP``-th row, the median of ``|I(x+1, y) - I(x, y)|`` over the row
(grey levels); a frame's level is the largest of these row medians. A camera image is smooth at the
pixel scale (optics, gel), so on a live sensor a row's median difference is the camera's own pixel
noise (about 0.95 sigma) whatever touches the gel: contact shading, edges and texture change a
minority of a row's differences and the median ignores them. A row of random bytes has a median of
:data:`RANDOM_BYTES_LEVEL` = 75 grey levels (the median of ``|U1 - U2|`` for independent uniform
bytes, computed exactly below), and a torn frame has such rows.

**Threshold.** From the camera's own level on no-contact frames (the reference capture, taken like
the paper's noise-floor thresholds): ``sqrt(max(level, 1) * RANDOM_BYTES_LEVEL)``, the geometric
middle between that camera and random bytes, so a frame is flagged when a row is as many times
noisier than the camera as random bytes are noisier than the threshold (camera level 3: threshold
15, a factor of 5 either way). The floor of 1 grey level is the quantisation step: a camera whose
median difference rounds to 0 still has about one level of noise. A frame is noise when more than
half of the differences of any sampled row exceed the threshold.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

ROW_STEP = 2
"""Every second row: a torn or noisy band of two rows or more is always sampled."""


def _random_bytes_level() -> float:
    # |U1 - U2| for independent uniform bytes: P(0) = 256 / 256^2, P(k) = 2 (256 - k) / 256^2
    p = np.array([256.0] + [2.0 * (256 - k) for k in range(1, 256)]) / 256.0**2
    return float(np.searchsorted(np.cumsum(p), 0.5))


RANDOM_BYTES_LEVEL = _random_bytes_level()
"""Median |horizontal neighbour difference| of a row of random bytes (75 grey levels)."""


def _row_differences(frame: np.ndarray) -> np.ndarray:
    rows = np.ascontiguousarray(frame[::ROW_STEP])
    return cv2.absdiff(rows[:, 1:], rows[:, :-1])


def row_noise_level(frame: np.ndarray) -> float:
    """Largest row median of |horizontal neighbour difference| over the sampled rows (grey levels)."""
    if frame.ndim != 2 or frame.shape[1] < 2:
        return math.nan
    return float(np.median(_row_differences(frame), axis=1).max())


def noise_threshold(camera_level: float) -> float:
    """The level above which a row is noise, for a camera whose no-contact level is ``camera_level``."""
    return math.sqrt(max(float(camera_level), 1.0) * RANDOM_BYTES_LEVEL)


def noisy_rows(frame: np.ndarray, threshold: float) -> int:
    """How many sampled rows have more than half of their differences above ``threshold``."""
    d = _row_differences(frame)
    if not threshold < math.inf:
        return 0 if threshold == math.inf else d.shape[0]  # no limit yet; a NaN limit fails closed
    # for uint8 input OpenCV compares against floor(threshold), the same as "> threshold" for integers
    _, over = cv2.threshold(d, threshold, 1, cv2.THRESH_BINARY)
    return int(np.count_nonzero(over.sum(axis=1, dtype=np.int32) * 2 > d.shape[1]))
