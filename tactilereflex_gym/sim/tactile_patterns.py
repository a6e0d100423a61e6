"""Seeded image patterns of the tactile camera model: object texture, gel speckle, vignette, noise bank."""

from __future__ import annotations

import cv2
import numpy as np

TEXTURE_TEXELS = 512
"""Side of the tileable object texture in texels."""
TEXELS_PER_FEATURE = 4.0


def tileable_noise(rng: np.random.Generator, size: int, feature_texels: float) -> np.ndarray:
    """Zero-mean, unit-std periodic noise of ``size``x``size`` with blobs of about ``feature_texels``."""
    white = rng.standard_normal((size, size))
    f = np.fft.fftfreq(size)
    fx, fy = np.meshgrid(f, f)
    radius = np.hypot(fx, fy)
    centre = 1.0 / max(feature_texels * 2.0, 2.0)
    # band-pass around the feature frequency: no DC (so it is zero mean), no aliasing
    band = np.exp(-0.5 * ((radius - centre) / (0.6 * centre)) ** 2)
    out = np.real(np.fft.ifft2(np.fft.fft2(white) * band))
    out -= out.mean()
    return (out / (out.std() + 1e-12)).astype(np.float32)


def gel_speckle(rng: np.random.Generator, height: int, width: int, feature_px: float) -> np.ndarray:
    """Zero-mean, unit-std speckle fixed to the gel, in image pixels."""
    white = rng.standard_normal((height, width)).astype(np.float32)
    sigma = max(feature_px / 2.0, 0.5)
    out = cv2.GaussianBlur(white, (0, 0), sigma)
    out -= out.mean()
    return out / (out.std() + 1e-12)


def marker_layer(height: int, width: int, spacing_px: float, radius_px: float) -> np.ndarray:
    """1 inside printed marker dots on a square grid, 0 elsewhere (anti-aliased)."""
    layer = np.zeros((height, width), np.float32)
    if spacing_px <= 0:
        return layer
    r = max(radius_px, 0.5)
    for y in np.arange(spacing_px / 2, height, spacing_px):
        for x in np.arange(spacing_px / 2, width, spacing_px):
            cv2.circle(layer, (int(round(x * 16)), int(round(y * 16))), int(round(r * 16)), 1.0, -1,
                       lineType=cv2.LINE_AA, shift=4)
    return layer


def vignette_gain(height: int, width: int, strength: float) -> np.ndarray:
    """Radial brightness multiplier: 1 at the centre, ``1 - strength`` at the corners."""
    y = (np.arange(height) + 0.5) / height * 2 - 1
    x = (np.arange(width) + 0.5) / width * 2 - 1
    r2 = (x[None, :] ** 2 + y[:, None] ** 2) / 2.0
    return (1.0 - strength * r2).astype(np.float32)


class NoiseBank:
    """Independent Gaussian noise frames drawn once per episode.

    Each frame takes a random window of a bank entry different from the previous frame's, so
    consecutive frames never share noise (shared noise would read as zero motion) while the
    per-frame cost is a view, not millions of fresh normal draws.
    """

    MARGIN = 16
    ENTRIES = 4

    def __init__(self, rng: np.random.Generator, height: int, width: int, std: float) -> None:
        self.h, self.w = height, width
        shape = (self.ENTRIES, height + self.MARGIN, width + self.MARGIN)
        self.bank = (rng.standard_normal(shape, dtype=np.float32) * np.float32(std))
        self._last = -1
        self._highs = np.array([self.ENTRIES - 1, self.MARGIN, self.MARGIN])

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """A noise frame (a view) from a different bank entry than the previous draw."""
        k, oy, ox = rng.integers(self._highs).tolist()
        k = k if k < self._last or self._last < 0 else k + 1
        self._last = k
        return self.bank[k, oy:oy + self.h, ox:ox + self.w]
