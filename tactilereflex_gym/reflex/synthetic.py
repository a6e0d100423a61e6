"""Synthetic tactile frames with known ground truth, for tests, benchmarks and the example.

A gel background (fixed speckle + vignetting) plus a contact patch: an elliptical indentation
whose brightness rises with the pressing depth and which carries a texture fixed to the object,
so that a slip of the object moves the texture by a known sub-pixel shift. Gaussian pixel noise
is drawn from the caller's seeded generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

ERR_SHAPE = "shape={shape!r} must be (H, W) with both sides >= 16 pixels"


def smooth_texture(shape: tuple[int, int], rng: np.random.Generator, sigma: float = 2.0, std: float = 1.0) -> np.ndarray:
    """Band-limited random texture (float32, zero mean, standard deviation ``std``)."""
    if len(shape) != 2 or min(shape) < 16:
        raise ValueError(ERR_SHAPE.format(shape=shape))
    t = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), sigma)
    return (t - t.mean()) / max(float(t.std()), 1e-9) * std


def gel_background(shape: tuple[int, int], rng: np.random.Generator, level: float = 100.0) -> np.ndarray:
    """Static gel image (float32): vignetting plus fixed speckle, like an unloaded sensor."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((xx - w / 2) / w) ** 2 + ((yy - h / 2) / h) ** 2
    return level * (1.0 - 0.5 * r2) + smooth_texture(shape, rng, sigma=1.0, std=4.0)


@dataclass
class ContactPatch:
    """Elliptical contact: centre (x, y) px, semi-axes (a, b) px, brightness ``depth`` grey levels."""

    cx: float
    cy: float
    ax: float
    ay: float
    depth: float = 40.0
    texture_contrast: float = 25.0


class SyntheticSensor:
    """Renders one sensor's frames; ``texture_offset`` is the object texture's y shift in px."""

    def __init__(self, shape: tuple[int, int] = (480, 640), seed: int = 0, noise_std: float = 2.0,
                 texture_sigma: float = 2.0) -> None:
        self.shape = shape
        self.rng = np.random.default_rng(seed)
        self.noise_std = noise_std
        self.background = gel_background(shape, self.rng)
        pad = 64
        self._pad = pad
        self._texture = smooth_texture((shape[0] + 2 * pad, shape[1] + 2 * pad), self.rng, texture_sigma)
        self.noise_rng = self.rng

    def reseed_noise(self, seed: int) -> None:
        """Draw the pixel noise from its own generator: the same sensor, another recording."""
        self.noise_rng = np.random.default_rng(seed)

    def texture(self, offset_y: float, contrast: float) -> np.ndarray:
        """Object texture moved down by ``offset_y`` px: dst(x, y) = src(x + pad, y + pad - offset)."""
        h, w = self.shape
        m = np.float32([[1, 0, self._pad], [0, 1, self._pad - offset_y]])
        return cv2.warpAffine(self._texture, m, (w, h), flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP) * contrast

    def render(self, patch: ContactPatch | None, texture_offset: float = 0.0, gain: float = 1.0,
               offset: float = 0.0) -> np.ndarray:
        """One uint8 frame; ``gain``/``offset`` model global illumination change."""
        h, w = self.shape
        img = self.background.copy()
        if patch is not None:
            yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
            r2 = ((xx - patch.cx) / patch.ax) ** 2 + ((yy - patch.cy) / patch.ay) ** 2
            profile = np.clip(1.0 - r2, 0.0, None) ** 0.5  # spherical-cap indentation
            inside = profile > 0
            tex = self.texture(texture_offset, patch.texture_contrast)
            img = img + inside * (patch.depth * profile + tex * profile)
        img = img * gain + offset
        if self.noise_std > 0:
            img = img + self.noise_rng.normal(0.0, self.noise_std, img.shape)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class ProtocolFrame:
    """One cycle of a synthetic protocol: both frames and the ground-truth labels."""

    left: np.ndarray
    right: np.ndarray
    event: str
    slip_true: bool
    grasp: bool
    """What a policy would ask: close/hold (True) or open (False)."""


def synthetic_protocol(
    shape: tuple[int, int] = (480, 640),
    seed: int = 0,
    static_frames: int = 200,
    noise_std: float = 2.0,
    slip_speeds: tuple[float, ...] = (0.6, 0.9, 0.5, 1.2),
    release_shifts: tuple[float, ...] = (-18.0, -25.0, -15.0),
    asymmetry: float = 3.0,
    press_frames: int = 40,
    noise_seed: int | None = None,
    grip_jitter: float = 0.05,
):
    """Yield :class:`ProtocolFrame` for: no contact, closing, static hold, liftoff and pushes
    (texture slipping at ``slip_speeds`` px/frame), press-releases (the press moves the CoP down
    by ``-release_shifts`` px for ``press_frames`` frames, the release moves it back up). Quiet
    frames between events are labelled "none". ``seed`` fixes the sensors (gel, texture);
    ``noise_seed`` (when given) draws another recording's pixel noise from the same sensors.
    ``grip_jitter`` is the relative standard deviation of a slow (AR(1), 0.9 per frame) wander of
    the pressing depth, as a real grip force wanders during a static hold. The right contact is ``asymmetry``
    times smaller in area than the left, as on the paper's soft cup."""
    rng = np.random.default_rng(seed)
    h, w = shape
    sl = SyntheticSensor(shape, seed=int(rng.integers(1 << 31)), noise_std=noise_std)
    sr = SyntheticSensor(shape, seed=int(rng.integers(1 << 31)), noise_std=noise_std)
    if noise_seed is not None:
        sl.reseed_noise(noise_seed)
        sr.reseed_noise(noise_seed + 1)
    base_l = ContactPatch(w * 0.5, h * 0.5, w * 0.16, h * 0.16)
    k = 1.0 / np.sqrt(asymmetry)
    base_r = ContactPatch(w * 0.5, h * 0.5, w * 0.16 * k, h * 0.16 * k)
    offset = 0.0
    jitter_rng = np.random.default_rng(seed + 7 if noise_seed is None else noise_seed + 7)
    wander = [0.0]

    def frame(depth_scale: float, dy_cop: float, event: str, slip: bool, grasp: bool = True):
        wander[0] = 0.9 * wander[0] + np.sqrt(1 - 0.81) * jitter_rng.standard_normal()
        if depth_scale > 0:
            depth_scale *= 1.0 + grip_jitter * wander[0]
        pl = ContactPatch(base_l.cx, base_l.cy + dy_cop, base_l.ax, base_l.ay, base_l.depth * depth_scale)
        pr = ContactPatch(base_r.cx, base_r.cy + dy_cop, base_r.ax, base_r.ay, base_r.depth * depth_scale)
        if depth_scale <= 0:
            return ProtocolFrame(sl.render(None), sr.render(None), event, False, grasp)
        return ProtocolFrame(sl.render(pl, offset), sr.render(pr, offset), event, slip, grasp)

    for _ in range(10):
        yield frame(0.0, 0.0, "none", False, grasp=False)
    for i in range(1, 9):  # closing: the indentation deepens until firm contact
        yield frame(i / 8, 0.0, "closing", False)
    for _ in range(static_frames):
        yield frame(1.0, 0.0, "static", False)
    for n, v in enumerate(slip_speeds):
        event = "liftoff" if n == 0 else "push"
        for _ in range(3):
            offset += v
            yield frame(1.0, 0.0, event, True)
        for _ in range(15):
            yield frame(1.0, 0.0, "none", False)
    for shift in release_shifts:
        for i in range(1, 5):  # press: load rises, CoP moves down
            yield frame(1.0 + 0.1 * i, -shift * i / 4, "press", False)
        for _ in range(press_frames):
            yield frame(1.4, -shift, "press", False)
        for i in range(1, 4):  # release: the load goes, CoP moves back up
            yield frame(1.4 - 0.4 * i / 3, -shift * (1 - i / 3), "release", False)
        for _ in range(25):
            yield frame(1.0, 0.0, "none", False)
