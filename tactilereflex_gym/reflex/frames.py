"""Validation of tactile frames handed to the reflex core (bad input raises, naming the problem)."""

from __future__ import annotations

import numpy as np

ERR_NOT_ARRAY = "{side} tactile frame must be a numpy array, got {kind}"
ERR_NOT_FINITE = "{side} tactile frame contains NaN or inf values: pass uint8 grey levels 0-255"
ERR_DTYPE = "{side} tactile frame has dtype {dtype}: expected uint8 grey levels (convert with .astype(np.uint8))"
ERR_SHAPE = "{side} tactile frame has shape {shape}: expected a 2-D grayscale image (H, W); convert colour with cv2.cvtColor"
ERR_MISMATCH = "left and right tactile frames differ in shape: {left} vs {right}; both sensors must have one resolution"
ERR_TOO_SMALL = "{side} tactile frame {shape} is too small: need at least {min_side} pixels per side"
ERR_REF_MISMATCH = "tactile frames {shape} differ from the reference shape {ref}: call set_reference() with frames of this size"

MIN_SIDE = 8


def check_frame(frame: object, side: str) -> np.ndarray:
    """Return ``frame`` as a C-contiguous uint8 (H, W) array, or raise ``ValueError``/``TypeError``."""
    if not isinstance(frame, np.ndarray):
        raise TypeError(ERR_NOT_ARRAY.format(side=side, kind=type(frame).__name__))
    if frame.dtype.kind in "fc" and not np.all(np.isfinite(frame)):
        raise ValueError(ERR_NOT_FINITE.format(side=side))
    if frame.dtype != np.uint8:
        raise ValueError(ERR_DTYPE.format(side=side, dtype=frame.dtype))
    if frame.ndim != 2:
        raise ValueError(ERR_SHAPE.format(side=side, shape=frame.shape))
    if min(frame.shape) < MIN_SIDE:
        raise ValueError(ERR_TOO_SMALL.format(side=side, shape=frame.shape, min_side=MIN_SIDE))
    return np.ascontiguousarray(frame)


def check_pair(left: object, right: object) -> tuple[np.ndarray, np.ndarray]:
    """Validate a (left, right) pair: each a uint8 (H, W) image, both of one shape."""
    lf, rf = check_frame(left, "left"), check_frame(right, "right")
    if lf.shape != rf.shape:
        raise ValueError(ERR_MISMATCH.format(left=lf.shape, right=rf.shape))
    return lf, rf
