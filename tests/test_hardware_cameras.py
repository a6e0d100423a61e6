"""Tactile frame sources: OpenCV capture thread, playback, garbage classification, bad input."""

import time

import cv2
import numpy as np
import pytest

from tactilereflex_gym.hardware.cameras import OpenCVCamera, TactilePair, make_frame_source
from tactilereflex_gym.hardware.frames import PlaybackSource, RenderedSource


@pytest.fixture
def video(tmp_path):
    path = tmp_path / "tactile.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (64, 48))
    assert writer.isOpened()
    rng = np.random.default_rng(0)
    for _ in range(12):
        writer.write(rng.integers(60, 200, size=(48, 64, 3), dtype=np.uint8))
    writer.release()
    return path


def test_opencv_camera_thread_gives_gray_timestamped_frames(no_leaks, video):
    cam = OpenCVCamera("left", str(video), shape=(48, 64))
    with cam:
        time.sleep(0.05)
        f = cam.latest()
        assert f.image.shape == (48, 64) and f.image.dtype == np.uint8
        assert 0 <= time.monotonic() - f.t < 1.0 and f.seq >= 1
    assert cam._cap is None  # released on stop


def test_playback_paces_and_loops(no_leaks, video):
    src = make_frame_source(str(video), "right", (48, 64))
    assert isinstance(src, PlaybackSource)
    with src:
        time.sleep(0.6)
        n = src.n_frames
        h = src.health()
    assert 12 <= n <= 24, n  # ~30 fps, looping over the 12 recorded frames
    assert h.garbage is None and h.age < 0.1 and h.unchanged_s < 0.1


def test_routing_of_camera_specs(tmp_path):
    assert isinstance(make_frame_source(2, "left", (48, 64)), OpenCVCamera)
    assert isinstance(make_frame_source("3", "left", (48, 64)), OpenCVCamera)
    assert isinstance(make_frame_source("/dev/video7", "left", (48, 64)), OpenCVCamera)
    np.save(tmp_path / "f.npy", np.full((3, 48, 64), 100, np.uint8))
    assert isinstance(make_frame_source(tmp_path / "f.npy", "left", (48, 64)), PlaybackSource)
    own = RenderedSource("left", lambda t: np.zeros((48, 64), np.uint8))
    assert make_frame_source(own, "left", (48, 64)) is own


@pytest.mark.parametrize("img,why", [
    (np.full((48, 64), 3, np.uint8), "all black"),
    (np.full((48, 64), 250, np.uint8), "saturated"),
    (np.full((24, 64), 100, np.uint8), "frame size"),
])
def test_garbage_frames_are_classified(img, why):
    src = PlaybackSource("left", [np.full((48, 64), 100, np.uint8)], shape=(48, 64))
    assert why in src._classify(img)
    assert src._classify(np.random.default_rng(0).integers(50, 150, (48, 64), dtype=np.uint8)) is None


def test_missing_camera_index_is_a_clear_error(no_leaks):
    cam = OpenCVCamera("left", 97, shape=(48, 64))
    with pytest.raises(RuntimeError, match=r"cannot open the left tactile camera 97.*ls /dev/video\*"):
        cam.start()


def test_pair_skew_and_stop(no_leaks):
    rng = np.random.default_rng(1)
    frames = rng.integers(50, 150, (4, 48, 64), dtype=np.uint8)
    pair = TactilePair(PlaybackSource("left", frames), PlaybackSource("right", frames), sync_tolerance=0.05)
    pair.start()
    try:
        time.sleep(0.1)
        assert pair.skew() < 0.05
        assert [h.name for h in pair.health()] == ["left", "right"]
    finally:
        pair.stop()


def test_noise_threshold_comes_from_the_cameras_own_no_contact_capture(no_leaks):
    from tactilereflex_gym.reflex.frame_noise import noise_threshold, row_noise_level
    from tactilereflex_gym.reflex.synthetic import SyntheticSensor

    limits = []
    for noise_std in (2.0, 12.0):
        sensor = SyntheticSensor((48, 64), seed=4, noise_std=noise_std)
        src = RenderedSource("left", lambda t, s=sensor: s.render(None), fps=60.0)
        with src:
            assert src.noise_limit is None  # no check before the capture
            src.capture_noise(5)
            t0 = time.monotonic()
            while src.capturing and time.monotonic() - t0 < 2.0:
                time.sleep(0.01)
            assert not src.capturing and src.noise_level >= row_noise_level(sensor.render(None)) - 3
            assert src.noise_limit == noise_threshold(src.noise_level)
            assert src.health().noise is None
            src.inject_fault(garbage="torn")
            time.sleep(0.1)
            h = src.health()
            assert h.garbage is None and h.noise is not None and "sampled rows are noise" in h.noise
            src.clear_fault()
            time.sleep(0.05)
            assert src.health().noise is not None  # a torn frame stays reported for camera_stale_s
            time.sleep(src.config.camera_stale_s + 0.05)
            assert src.health().noise is None
        limits.append(src.noise_limit)
    assert limits[0] < limits[1]
