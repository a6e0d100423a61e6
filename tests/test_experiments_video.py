"""Scene + tactile side-by-side frames and the gif writer."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest

from tactilereflex_gym.experiments import video


def _frames(rng):
    scene = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
    left = rng.integers(0, 255, (48, 64), dtype=np.uint8)
    right = rng.integers(0, 255, (48, 64), dtype=np.uint8)
    return scene, left, right


def test_compose_frame_puts_panels_side_by_side():
    rng = np.random.default_rng(0)
    f = video.compose_frame(*_frames(rng), caption="t=0", height=120)
    assert f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3
    assert f.shape[0] == 120 + 22
    assert f.shape[1] == 160 + 80  # 4:3 tactile panels, each half the scene height, stacked
    assert f.shape[0] % 2 == 0 and f.shape[1] % 2 == 0


def test_compose_without_scene():
    rng = np.random.default_rng(1)
    _, left, right = _frames(rng)
    f = video.compose_frame(None, left, right, height=48)
    assert f.shape == (48, 128, 3)


def test_bad_frame_raises():
    with pytest.raises(ValueError, match="left tactile frame must be a uint8"):
        video.compose_frame(None, np.zeros((4, 4), np.float32), np.zeros((4, 4), np.uint8))


def test_recorder_writes_gif_with_stride(tmp_path):
    rng = np.random.default_rng(2)
    rec = video.VideoRecorder(tmp_path / "v.mp4", fps=12, stride=2, height=60, fmt="gif")
    for _ in range(7):
        rec.add(*_frames(rng), caption="x")
    path = rec.close()
    assert path.suffix == ".gif" and path.exists()
    assert iio.imread(path, index=None).shape[0] == 4


def test_missing_scene_warns_once(tmp_path):
    rng = np.random.default_rng(3)
    rec = video.VideoRecorder(tmp_path / "v", fmt="gif", height=48)
    _, left, right = _frames(rng)
    with pytest.warns(RuntimeWarning, match="scene camera frame missing"):
        rec.add(None, left, right)
        rec.add(None, left, right)


def test_bad_format_and_empty():
    with pytest.raises(ValueError, match="video format must be"):
        video.VideoRecorder("x", fmt="avi")
    with pytest.raises(ValueError, match="no frames to write"):
        video.write_video([], "x.gif", fmt="gif")
