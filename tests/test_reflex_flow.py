"""Flow backends: S_y in full-resolution px/frame, and the fast default equals full-frame Farneback
on the pixels it samples."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tactilereflex_gym.reflex import ReflexParams
from tactilereflex_gym.reflex import params as params_mod
from tactilereflex_gym.reflex.flow import DisBackend, FarnebackBackend, make_backend
from tactilereflex_gym.reflex.synthetic import ContactPatch, SyntheticSensor

SHAPE = (240, 320)
STANDARD = (0.5, 3, 15, 3, 5, 1.2, 0)  # OpenCV's standard Farneback settings, the paper reference


def _frames(shift: float, ax: float = 100, ay: float = 80, seed: int = 0):
    s = SyntheticSensor(SHAPE, seed=seed, noise_std=1.0)
    bg = s.render(None)
    p = ContactPatch(160, 120, ax, ay)
    a, b = s.render(p, 0.0), s.render(p, shift)
    _, mask = cv2.threshold(cv2.absdiff(b, bg), 7, 255, cv2.THRESH_BINARY)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    return a, b, mask


def _full_vy(a, b):
    return cv2.calcOpticalFlowFarneback(a, b, None, *STANDARD)[..., 1]


def test_crop_equals_full_frame():
    a, b, mask = _frames(0.7, ax=50, ay=40)
    be = FarnebackBackend(ReflexParams(farneback_levels=3, farneback_iterations=3))
    got = be.shear(a, b, mask)
    assert be.last_tiles == []  # the ROI fits the budget: one crop
    assert got == pytest.approx(float(np.median(np.abs(_full_vy(a, b)[mask > 0]))), abs=1e-3)


def test_tiles_equal_full_frame_at_sampled_pixels():
    a, b, mask = _frames(1.3)
    t, m = 32, 12
    be = FarnebackBackend(ReflexParams(flow_max_pixels=3 * (t + 2 * m) ** 2, farneback_levels=3, farneback_iterations=3))
    got = be.shear(a, b, mask)
    assert len(be.last_tiles) == 3
    full = _full_vy(a, b)
    sel = np.concatenate([full[y : y + t, x : x + t][mask[y : y + t, x : x + t] > 0] for x, y in be.last_tiles])
    assert be.last_sampled_pixels == sel.size
    assert got == pytest.approx(float(np.median(np.abs(sel))), abs=2e-3)
    # tiles spread over the support rather than bunching in one place
    ys = sorted(y for _, y in be.last_tiles)
    assert ys[-1] - ys[0] >= 64


def test_one_level_matches_standard_settings():
    a, b, mask = _frames(3.0)
    fast = FarnebackBackend(ReflexParams(flow_max_pixels=10**7)).shear(a, b, mask)
    ref = float(np.median(np.abs(_full_vy(a, b)[mask > 0])))
    assert fast == pytest.approx(ref, rel=0.01)


@pytest.mark.parametrize(
    "cfg",
    [
        dict(flow_backend="farneback_full"),
        dict(flow_backend="farneback_roi"),
        dict(flow_backend="farneback_roi", flow_downscale=2, flow_max_pixels=10**7),
        dict(flow_backend="dis", dis_preset="medium"),
        dict(flow_backend="dis", flow_downscale=2),
    ],
)
def test_every_backend_reports_full_resolution_pixels(cfg):
    a, b, mask = _frames(1.0)
    sy = make_backend(ReflexParams(**cfg)).shear(a, b, mask)
    assert sy == pytest.approx(1.0, rel=0.3)  # a wrong downscale factor would give 0.5 or 2


def test_empty_support_gives_zero():
    a, b, _ = _frames(1.0)
    empty = np.zeros(SHAPE, np.uint8)
    for be in (FarnebackBackend(ReflexParams()), DisBackend(ReflexParams(flow_backend="dis"))):
        assert be.shear(a, b, empty) == 0.0


def test_bad_backend_settings_refused():
    with pytest.raises(ValueError) as info:
        ReflexParams(flow_backend="lucas_kanade")
    assert str(info.value).startswith(params_mod.ERR_INVALID.split("{")[0])
    with pytest.raises(ValueError, match="flow_max_pixels"):
        ReflexParams(flow_max_pixels=100)
