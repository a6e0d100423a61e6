"""`tactilereflex view`: the session's keys (pause, step, reset, teleop), its overlay panes, the
no-display error, and the real window under a virtual X server with a screenshot check."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tactilereflex_gym.apps import viewer as viewer_app
from tactilereflex_gym.apps import viewer_session as vs
from tactilereflex_gym.wrappers.synthetic_env import SyntheticGraspEnv


class TeleopSyntheticEnv(SyntheticGraspEnv):
    """The MuJoCo-free contract env, declared as taking end-effector steps (what teleop needs)."""

    arm_mode = "ee_delta"


def _session(policy: str = "teleop") -> vs.ViewerSession:
    opts = vs.ViewerOptions(env_id="synthetic", policy=policy, params="soft")
    return vs.ViewerSession(opts, env_factory=lambda env_id, **kw: TeleopSyntheticEnv())


def test_pause_single_step_and_reset_keys():
    s = _session()
    assert s.tick() and s.steps == 1
    s.on_key(vs.KEY_SPACE)
    assert not s.tick() and s.paused and s.steps == 1
    s.on_key(vs.KEY_PERIOD)
    assert s.tick() and s.steps == 2 and s.paused  # one step, still paused
    s.on_key(vs.KEY_SPACE)
    assert s.tick() and s.steps == 3
    episodes = s.episodes
    s.on_key(vs.KEY_BACKSPACE)
    s.tick()
    assert s.episodes == episodes + 1 and len(s.recorder) == 1  # a fresh episode, stepped once
    s.close()


def test_teleop_keys_move_the_arm_and_state_the_grasp_intent_only():
    s = _session()
    env = s.env.unwrapped
    s.on_key(vs.KEY_UP)
    s.tick()
    assert env.received_actions[-1][0] > 0 and np.all(env.received_actions[-1][1:6] == 0)
    s.on_key(vs.KEY_PAGE_DOWN)
    s.tick()
    assert env.received_actions[-1][2] < 0
    s.on_key(vs.KEY_ENTER)  # close: the policy asks for the nominal effort, the reflex sets the force
    for _ in range(40):
        s.tick()
    r = s.last_info["reflex"]
    assert s._teleop.grip_closed and r["policy_cmd"][1] == pytest.approx(s.opts.effort)
    assert r["state"] == "HOLDING" and r["sent_cmd"][1] != r["policy_cmd"][1]
    labels, values = s.status_lines()
    assert "grip intent" in labels and values.splitlines()[-1] == "close"
    s.close()


def test_overlay_shows_both_tactile_images_and_the_strip_plot():
    s = _session()
    s.on_key(vs.KEY_ENTER)
    for _ in range(30):
        s.tick()
    panes = s.overlay(1066, 666)
    lay = vs.overlay_layout(1066, 666)
    assert [rect for rect, _ in panes] == [lay["left"], lay["right"], lay["plot"]]
    for (x, y, w, h), img in panes:
        assert img.shape == (h, w, 3) and img.dtype == np.uint8
        assert 0 <= x and x + w <= 1066 and 0 <= y and y + h <= 666
    left_img = panes[0][1]
    green = (left_img[..., 1] > 200) & (left_img[..., 0] < 80)
    assert green.sum() > 20  # the contact outline: the grasp is on the pane
    assert panes[2][1].max() > 100  # the plot has drawn lines
    s.close()


def test_no_display_is_a_clear_error_with_the_rerun_hint(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert viewer_app.display_problem() == "DISPLAY and WAYLAND_DISPLAY are unset"
    with pytest.raises(viewer_app.NoDisplayError, match="--rerun"):
        viewer_app.run_viewer(vs.ViewerOptions())
    from tactilereflex_gym.cli import main

    assert main(["view"]) == 2
    err = capsys.readouterr().err
    assert "no display to open the viewer window on" in err and "--rerun" in err


def test_unknown_policy_path_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="--policy must be"):
        _session(policy=str(tmp_path / "nope.npz"))


# ---------------------------------------------------------------------------- the real window

def _start_xvfb():
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("Xvfb is not installed (`make install` apt-installs it: apt-get install xvfb)")
    r, w = os.pipe()
    proc = subprocess.Popen([xvfb, "-displayfd", str(w), "-screen", "0", "1600x1000x24", "-nolisten", "tcp"],
                            pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(w)
    with os.fdopen(r) as fh:
        number = fh.readline().strip()
    if not number:
        proc.kill()
        pytest.skip("Xvfb did not start")
    return proc, f":{number}"


@pytest.mark.slow  # a MuJoCo episode in a real window
def test_viewer_window_shows_scene_and_tactile_images_under_xvfb(tmp_path):
    mss = pytest.importorskip("mss", reason="mss (the [dev] extra) takes the screenshot")
    xvfb, display = _start_xvfb()
    env = {**os.environ, "DISPLAY": display, "MUJOCO_GL": "egl"}
    view = subprocess.Popen([sys.executable, "-m", "tactilereflex_gym.cli", "view", "--max-steps", "30"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines, viewport = [], None
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            line = view.stdout.readline()
            if not line:
                break
            lines.append(line)
            m = re.search(r"stopped stepping after (\d+) steps \(viewport (\d+)x(\d+)\)", line)
            if m:
                viewport = int(m.group(2)), int(m.group(3))
                break
        assert viewport is not None, "".join(lines)
        time.sleep(1.0)  # a few more syncs: the last overlay is on screen
        with mss.MSS(display=display) as sct:
            shot = sct.grab(sct.monitors[0])
            img = np.frombuffer(shot.rgb, np.uint8).reshape(shot.height, shot.width, 3)
    finally:
        view.kill()
        view.wait(timeout=30)
        xvfb.kill()
        xvfb.wait(timeout=30)
    from PIL import Image

    Image.fromarray(img).save(tmp_path / "viewer.png")  # kept by pytest's tmp_path for a look
    w, h = viewport
    lay = vs.overlay_layout(w, h)

    def region(name):  # the window sits at the screen's top left (no window manager)
        x, y, pw, ph = lay[name]
        return img[h - (y + ph):h - y, x:x + pw].astype(int)

    for side in ("left", "right"):
        pane = region(side)[24:]  # below the label bar
        grey = np.abs(pane[..., 0] - pane[..., 2]) < 12
        assert grey.mean() > 0.8 and pane.std() > 6, f"{side} tactile pane is not a gel image: {tmp_path}"
        outline = (pane[..., 1] > 200) & (pane[..., 0] < 80)
        assert outline.sum() > 20, f"no contact outline in the {side} pane after the grasp: {tmp_path}"
    plot = region("plot")
    assert (plot.max(-1) > 60).mean() > 0.01, f"the strip plot is empty: {tmp_path}"
    # the scene: table-coloured pixels between the plot and the tactile column
    x0, x1 = 0, lay["left"][0]
    scene = img[:h - lay["plot"][3], x0:x1].astype(int)
    table = (scene[..., 0] > scene[..., 1]) & (scene[..., 1] > scene[..., 2]) & (scene[..., 0] > 70)
    assert table.mean() > 0.1, f"the scene is not in the window: {tmp_path}"
    assert Path(tmp_path / "viewer.png").is_file()
