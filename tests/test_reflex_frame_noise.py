"""The noise / torn-frame statistic and its threshold from a camera's own no-contact noise."""

from __future__ import annotations

import numpy as np
import pytest

from tactilereflex_gym.reflex import ReflexController, ReflexParams, ReflexState, TactileProxies
from tactilereflex_gym.reflex.frame_noise import (
    RANDOM_BYTES_LEVEL,
    ROW_STEP,
    noise_threshold,
    noisy_rows,
    row_noise_level,
)
from tactilereflex_gym.reflex.synthetic import ContactPatch, SyntheticSensor

SHAPE = (120, 160)
RNG = np.random.default_rng(3)


def _torn(img: np.ndarray, start: float = 0.9, stop: float = 1.0) -> np.ndarray:
    """Rows [start, stop) of the frame (fractions of its height) replaced by random bytes."""
    out = img.copy()
    r0, r1 = int(start * img.shape[0]), int(stop * img.shape[0])
    out[r0:r1] = RNG.integers(0, 256, (r1 - r0, img.shape[1]), dtype=np.uint8)
    return out


def test_random_bytes_level_is_the_median_of_random_rows():
    assert RANDOM_BYTES_LEVEL == 75.0
    rows = RNG.integers(0, 256, (400, 4000), dtype=np.uint8)
    assert RANDOM_BYTES_LEVEL <= row_noise_level(rows) <= RANDOM_BYTES_LEVEL + 5  # max over 200 row medians
    assert np.median(np.abs(np.diff(rows.astype(int), axis=1))) == RANDOM_BYTES_LEVEL


def test_threshold_follows_the_cameras_own_noise():
    quiet, noisy = SyntheticSensor(SHAPE, seed=1, noise_std=2.0), SyntheticSensor(SHAPE, seed=1, noise_std=12.0)
    level_q, level_n = row_noise_level(quiet.render(None)), row_noise_level(noisy.render(None))
    assert level_q < level_n
    limit_q, limit_n = noise_threshold(level_q), noise_threshold(level_n)
    assert limit_q == pytest.approx(np.sqrt(max(level_q, 1.0) * RANDOM_BYTES_LEVEL))
    # the same degraded frame (extra pixel noise of 20 grey levels) is noise for the quiet camera,
    # within the noisy camera's own range
    frame = np.clip(quiet.render(None) + RNG.normal(0, 20.0, SHAPE), 0, 255).astype(np.uint8)
    assert limit_q < row_noise_level(frame) < limit_n
    assert noisy_rows(frame, limit_q) > 0 and noisy_rows(frame, limit_n) == 0


@pytest.mark.parametrize("depth", [10.0, 30.0, 60.0])
def test_contact_is_not_noise_torn_rows_are(depth):
    s = SyntheticSensor(SHAPE, seed=2)
    limit = noise_threshold(max(row_noise_level(s.render(None)) for _ in range(5)))
    patch = ContactPatch(80, 60, 50, 40, depth=depth, texture_contrast=40.0)
    for offset in (0.0, 3.5):
        assert noisy_rows(s.render(patch, texture_offset=offset), limit) == 0
    contact = s.render(patch)
    assert noisy_rows(_torn(contact), limit) >= (SHAPE[0] // 10) // ROW_STEP
    assert noisy_rows(_torn(contact, 0.5, 0.5 + ROW_STEP / SHAPE[0]), limit) >= 1  # a 2-row band
    assert noisy_rows(RNG.integers(0, 256, SHAPE, dtype=np.uint8), limit) == len(range(0, SHAPE[0], ROW_STEP))


@pytest.mark.parametrize("tear", [(0.9, 1.0), (0.45, 0.5), (0.3, 0.7)], ids=["tail", "band", "middle"])
def test_torn_frames_never_tighten_the_grip(tear):
    """Issue 16: flow on a torn band reads as shear (slip, more squeeze); the proxies must flag the
    frame and the reflex hold its command."""
    sensors = (SyntheticSensor(SHAPE, seed=1), SyntheticSensor(SHAPE, seed=2))
    p = ReflexParams.preset("soft").replace(parallel_sensors=False)
    px, ctl = TactileProxies(p), ReflexController(p)
    px.set_reference(*(s.render(None) for s in sensors))
    patch = ContactPatch(80, 60, 0.18 * 160, 0.18 * 120, depth=30.0)
    for _ in range(20):
        cmd = ctl.step(px.update(*(s.render(patch) for s in sensors), refresh_reference=False), 0.04,
                       nominal_effort=1200.0)
    assert ctl.state is ReflexState.HOLDING and cmd.fired == ()
    effort, position = ctl.effort, ctl.position
    for _ in range(6):
        left, right = (s.render(patch) for s in sensors)
        reading = px.update(left, _torn(right, *tear), refresh_reference=False)
        assert not reading.valid
        cmd = ctl.step(reading, 0.04, nominal_effort=1200.0)
        assert cmd.effort <= effort and cmd.position >= position and "slip" not in cmd.fired
