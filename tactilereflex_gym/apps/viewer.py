"""`tactilereflex view`: MuJoCo's interactive viewer on a live episode, with both tactile images,
the strip plot of the reflex signals and the reflex's state drawn into the viewer window.

The panes are the viewer's own image overlays (``Handle.set_images``) rather than a second
window: the passive viewer runs GLFW's event loop on its own thread, and GLFW windows must all
be driven from one thread, so a second window would race it. The physics runs here, in real
time (or slower, when a step costs more than the control period).
"""

from __future__ import annotations

import os
import sys
import time

from tactilereflex_gym.apps.viewer_session import KEY_HELP, ViewerOptions, ViewerSession

ERR_NO_DISPLAY = (
    "no display to open the viewer window on ({reason}). Run it in a desktop session (or under a "
    "virtual X server: xvfb-run -s '-screen 0 1600x1000x24' tactilereflex view), or record the episode "
    "and scrub through it instead: tactilereflex pour --volumes 45 --trials 1 --rerun runs/pour.rrd, "
    "then rerun runs/pour_45ml_reflex.rrd"
)
READY_LINE = "viewer: running"
STOPPED_LINE = "viewer: stopped stepping after {steps} steps (viewport {width}x{height})"
"""Printed (stdout) when the window is up, and when ``max_steps`` is reached; a test waits on them."""
VIEWER_FILL = 1.0
VIEWER_LOOKAT_DZ = -0.12
"""Camera framing (:func:`~tactilereflex_gym.wrappers.scene_view.frame_camera`): wider than the
videos' and the bodies higher in the window, as the strip plot covers its bottom third."""


class NoDisplayError(RuntimeError):
    """The viewer window cannot be opened here (see :data:`ERR_NO_DISPLAY`)."""


def display_problem() -> str | None:
    """Why no window can be opened here, or None when one can."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "DISPLAY and WAYLAND_DISPLAY are unset"
    try:
        import glfw
    except ImportError as exc:  # pragma: no cover - mujoco depends on glfw
        return f"the glfw package is missing ({exc})"
    if not glfw.init():
        return "GLFW could not connect to the display " + repr(os.environ.get("DISPLAY", ""))
    glfw.terminate()
    return None


def run_viewer(opts: ViewerOptions, max_steps: int | None = None, realtime: bool = True) -> int:
    """Open the viewer and run the session until its window is closed.

    ``max_steps``: stop stepping after that many steps (the window stays until closed)."""
    problem = display_problem()
    if problem:
        raise NoDisplayError(ERR_NO_DISPLAY.format(reason=problem))
    import mujoco
    import mujoco.viewer

    from tactilereflex_gym.wrappers.scene_view import (
        StreamTracker,
        add_stream_geoms,
        frame_camera,
        stream_path,
    )

    session = ViewerSession(opts)
    world = session.env.unwrapped.world
    stream = StreamTracker()
    period = 1.0 / session.hz
    announced = framed = False
    try:
        with mujoco.viewer.launch_passive(world.model, world.data, key_callback=session.on_key,
                                          show_left_ui=False, show_right_ui=False) as v:
            print(f"{READY_LINE}: {opts.env_id}, policy {opts.policy}, reflex {'on' if opts.reflex else 'off'}",
                  flush=True)
            print("  keys: " + "; ".join(KEY_HELP), flush=True)
            while v.is_running():
                t0 = time.monotonic()
                stepping = max_steps is None or session.steps < max_steps
                with v.lock():
                    stepped = session.tick() if stepping else False
                    v.user_scn.ngeom = 0
                    if stream.flowing(world):
                        pts = stream_path(world)
                        if pts is not None:
                            add_stream_geoms(v.user_scn, pts)
                vp = v.viewport
                if vp is not None and vp.width > 0 and vp.height > 0:
                    v.set_images([(mujoco.MjrRect(*rect), img) for rect, img in session.overlay(vp.width, vp.height)])
                    labels, values = session.status_lines()
                    v.set_texts([(None, mujoco.mjtGridPos.mjGRID_TOPLEFT, labels, values),
                                 (mujoco.mjtFontScale.mjFONTSCALE_100, mujoco.mjtGridPos.mjGRID_BOTTOMRIGHT,
                                  "\n".join(KEY_HELP), "")])
                v.sync()
                if not framed:  # after the first sync: the viewer frames its camera on the model's extent then
                    frame_camera(world, v.cam, fill=VIEWER_FILL, lookat_dz=VIEWER_LOOKAT_DZ)
                    framed = True
                if not stepping and not announced:
                    vp = v.viewport
                    print(STOPPED_LINE.format(steps=session.steps, width=vp.width if vp else 0,
                                              height=vp.height if vp else 0), flush=True)
                    announced = True
                left = (period if (stepped and realtime) else 0.05) - (time.monotonic() - t0)
                if left > 0:
                    time.sleep(left)
    finally:
        session.close()
    return 0
