"""The runners' videos: dashboard layout, strip plot, mp4 / gif writers."""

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
    rec = video.VideoRecorder(tmp_path / "v.mp4", fps=12, stride=2, fmt="gif")
    for _ in range(7):
        rec.add(*_frames(rng), caption="x")
    path = rec.close()
    assert path.suffix == ".gif" and path.exists()
    frames = iio.imread(path, index=None)
    # the fallback is half the dashboard size
    assert frames.shape[:3] == (4, video.DASHBOARD_SIZE[1] // 2, video.DASHBOARD_SIZE[0] // 2)


def test_missing_scene_warns_once(tmp_path):
    rng = np.random.default_rng(3)
    rec = video.VideoRecorder(tmp_path / "v", fmt="gif")
    _, left, right = _frames(rng)
    with pytest.warns(RuntimeWarning, match="scene camera frame missing"):
        rec.add(None, left, right)
        rec.add(None, left, right)


def test_bad_format_and_empty():
    with pytest.raises(ValueError, match="video format must be"):
        video.VideoRecorder("x", fmt="avi")
    with pytest.raises(ValueError, match="no frames to write"):
        video.write_video([], "x.gif", fmt="gif")


def test_dashboard_layout_panes_fit_and_do_not_overlap():
    lay = video.dashboard_layout()
    w, h = video.DASHBOARD_SIZE
    assert (w, h) >= (1280, 720)
    mask = np.zeros((h, w), int)
    for x, y, pw, ph in lay.values():
        assert x >= 0 and y >= 0 and x + pw <= w and y + ph <= h
        mask[y:y + ph, x:x + pw] += 1
    assert mask.max() == 1 and mask.min() == 1  # every pixel belongs to exactly one pane
    for side in ("left", "right"):
        _, _, tw, th = lay[side]
        assert tw >= 440 and abs(tw / th - 4 / 3) < 0.02  # readable, undistorted tactile images
    with pytest.raises(ValueError, match="video size must be at least"):
        video.dashboard_layout((320, 240))


def test_dashboard_places_the_images_in_their_panes():
    lay = video.dashboard_layout()
    scene = np.zeros((90, 160, 3), np.uint8)
    scene[..., 2] = 200  # blue scene
    left = np.full((48, 64), 220, np.uint8)
    right = np.full((48, 64), 30, np.uint8)
    f = video.compose_dashboard(scene, left, right, caption="t=1")
    assert f.shape == (720, 1280, 3)

    def pane(name):
        x, y, w, h = lay[name]
        return f[y + 25:y + h - 2, x + 2:x + w - 2].astype(float)  # below the label bar

    assert pane("left").mean() > 200 and pane("right").mean() < 40
    sc = pane("scene")
    assert sc[..., 2].mean() > 190 and sc[..., 0].mean() < 10
    assert pane("plot").max() == 0  # no plot given: dark pane


def _row(t, fn=10.0, sy=0.05, slip=0.0):
    return {"t": t, "effort": 1200.0, "policy_effort": 1000.0, "fn_raw_l": fn, "fn_raw_r": 0.5 * fn,
            "fn_ema_max": 0.8 * fn, "sy_raw_l": sy, "sy_raw_r": 0.5 * sy, "dcy": -0.5, "fired_slip": slip,
            "fired_release": 0.0, "fired_protect": 0.0}


def test_strip_plot_draws_firings_up_to_the_current_frame():
    from tactilereflex_gym.experiments import strip_plot
    from tactilereflex_gym.experiments.strip_plot import CHANNEL_COLOURS, StripPlot
    from tactilereflex_gym.reflex.params import ReflexParams

    plot = StripPlot(ReflexParams.preset("soft"), 800, 280, horizon_s=10.0)
    for k in range(40):
        plot.push(_row(k / 12))
    quiet = plot.render()
    plot.push(_row(40 / 12, fn=80.0, sy=0.6, slip=1.0))
    fired = plot.render()
    assert quiet.shape == (280, 800, 3)
    slip_rgb = np.array(CHANNEL_COLOURS["slip"])
    strip = slice(280 - StripPlot.EVENT_STRIP - 14, 280 - 14)
    assert not (quiet[strip] == slip_rgb).all(-1).any()
    assert (fired[strip] == slip_rgb).all(-1).any()
    # nothing is drawn right of the current time (t = 3.3 s of a 10 s axis), except labels
    x_now = StripPlot.LABEL_W + int((800 - 6 - StripPlot.LABEL_W) * (40 / 12) / 10)
    # the left sensor's lines (anti-aliased: near its colour) end at the cursor
    near_left = np.abs(fired[:strip.start].astype(int) - np.array(strip_plot._LEFT)).sum(-1) < 90
    assert near_left[:, StripPlot.LABEL_W + 40:x_now].any()
    assert not near_left[:, x_now + 3:].any()


def test_auto_format_falls_back_to_gif_with_one_line_notice(monkeypatch, capsys):
    monkeypatch.setattr(video, "has_mp4", lambda: False)
    assert video.announce_format("auto") == "gif"
    err = capsys.readouterr().err
    assert err.strip() == video.NOTICE_GIF_FALLBACK and err.count("\n") == 1
    assert video.announce_format("gif") == "gif" and capsys.readouterr().err == ""
    assert video.VideoRecorder("x").fmt == "gif"


@pytest.mark.skipif(not video.has_mp4(), reason="imageio-ffmpeg (the [video] extra) is not installed")
def test_recorder_streams_h264_mp4_with_strip_plot(tmp_path):
    from tactilereflex_gym.reflex.params import ReflexParams

    rng = np.random.default_rng(4)
    rec = video.VideoRecorder(tmp_path / "v.gif", fps=12, stride=2, fmt="mp4", params=ReflexParams.preset("soft"),
                              horizon_s=2.0)
    assert rec.scene_size == video.dashboard_layout()["scene"][2:]
    for k in range(10):
        rec.add(*_frames(rng), caption="x", row=_row(k / 12))
    path = rec.close()
    assert path.suffix == ".mp4" and path.stat().st_size > 0
    frames = iio.imread(path, index=None)
    assert frames.shape == (5, 720, 1280, 3)
    x, y, w, h = video.dashboard_layout()["plot"]
    assert frames[-1, y:y + h, x:x + w].max() > 100  # the strip plot is in the video
