"""Scene-camera frames that show the grasp: a free camera framed on the arm, the cup in the grip
and the target, plus the pour's water stream drawn in (the lumped water model has no geometry
in flight, only a ballistic path, so without this a pour looks like nothing leaves the cup).

Shared by the runners' videos, the Rerun recordings and the live viewer. Rendering needs a GL
context (EGL / OSMesa headless); :class:`SceneView` returns None when there is none.
"""

from __future__ import annotations

import logging
import math

import numpy as np

logger = logging.getLogger(__name__)

VIEW_AZIMUTH_DEG = 155.0
"""From in front of the arm, a little to the target's side: the cup shows between the fingers and the
target is in front of it (the model's own ``scene`` camera looks past the gripper at the cup's back)."""
VIEW_ELEVATION_DEG = -22.0
VIEW_FILL = 0.6
"""Distance factor: the framed bodies' bounding-box diagonal over the half field of view."""
STREAM_RGBA = (0.25, 0.55, 1.0, 0.9)
STREAM_RADIUS_M = 0.004
STREAM_SEGMENTS = 10
STREAM_MIN_FLOW_ML = 0.005
"""Water leaving the cup between two frames (ml) below which no stream is drawn."""


def frame_camera(world, cam=None, azimuth: float = VIEW_AZIMUTH_DEG, elevation: float = VIEW_ELEVATION_DEG,
                 fill: float = VIEW_FILL, lookat_dz: float = 0.0):
    """A free ``mujoco.MjvCamera`` looking at the arm base, the cup and the target together.

    The look-at point and distance come from the bounding box of those bodies at the current
    state (call it after reset), so a changed scene layout stays in view. ``lookat_dz`` (m) moves
    the look-at point down (< 0) to put the bodies higher in the picture."""
    import mujoco

    m, d = world.model, world.data
    pts = [np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.42])]  # the arm's base and its shoulder height
    for name in ("cup", "target", "gripper"):
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid >= 0:
            pts.append(d.xpos[bid].copy())
    target = getattr(world, "target_pos", None)
    if target is not None:
        pts.append(np.asarray(target, float))
    pts = np.array(pts)
    lo, hi = pts.min(0), pts.max(0)
    cam = cam if cam is not None else mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (lo + hi) / 2 + np.array([0.0, 0.0, lookat_dz])
    # the box must fit the vertical field of view with some margin
    size = float(np.linalg.norm(hi - lo))
    fovy = math.radians(float(m.vis.global_.fovy))
    cam.distance = max(0.35, fill * size / math.tan(fovy / 2))
    cam.azimuth = azimuth
    cam.elevation = elevation
    return cam


def stream_path(world, n: int = STREAM_SEGMENTS) -> np.ndarray | None:
    """Points (n+1, 3) of the ballistic water stream from the cup's lip, as the water model
    computes where poured water lands (None when the world has no water model)."""
    liquid = getattr(world, "liquid", None)
    if liquid is None or not hasattr(liquid, "lip_point"):
        return None
    import mujoco

    from tactilereflex_gym.sim.liquid import GRAVITY, STREAM_SPEED

    m, d = world.model, world.data
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "cup")
    if bid < 0:
        return None
    pos, mat = d.xpos[bid].copy(), d.xmat[bid].reshape(3, 3).copy()
    p = np.asarray(liquid.lip_point(pos, mat), float)
    v = STREAM_SPEED * mat[:, 2]
    # fall to the table (z = 0): p_z + v_z t - g t^2 / 2 = 0
    t_end = (v[2] + math.sqrt(max(v[2] ** 2 + 2 * GRAVITY * max(p[2], 0.0), 0.0))) / GRAVITY
    t = np.linspace(0.0, t_end, n + 1)[:, None]
    pts = p + v * t + np.array([0.0, 0.0, -0.5 * GRAVITY]) * t**2
    return pts


def add_stream_geoms(scn, pts: np.ndarray, rgba=STREAM_RGBA, radius: float = STREAM_RADIUS_M) -> int:
    """Append the stream as capsules to the ``mujoco.MjvScene`` ``scn``; returns how many fitted."""
    import mujoco

    added = 0
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        if scn.ngeom >= scn.maxgeom:
            break
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.zeros(9),
                            np.asarray(rgba, np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, a, b)
        scn.ngeom += 1
        added += 1
    return added


class StreamTracker:
    """Whether water is leaving the cup now: the drop of the water remaining since the last call."""

    def __init__(self) -> None:
        self._last: float | None = None

    def reset(self) -> None:
        self._last = None

    def flowing(self, world) -> bool:
        liquid = getattr(world, "liquid", None)
        if liquid is None:
            return False
        now = float(liquid.remaining_ml)
        last, self._last = self._last, now
        return last is not None and last - now > STREAM_MIN_FLOW_ML


class SceneView:
    """RGB frames of ``env``'s MuJoCo world (``env.unwrapped.world``) from :func:`frame_camera`.

    ``camera``: ``"frame"`` (default) or the name of a camera of the model. An env without a
    MuJoCo world gives its own ``env.render()`` when made with ``render_mode="rgb_array"``;
    :meth:`frame` returns None when neither works (e.g. no GL context)."""

    def __init__(self, env, width: int = 832, height: int = 468, camera: str = "frame") -> None:
        self.env = env
        self.camera_name = camera
        self._renderer = None
        self._cam = None
        self._stream = StreamTracker()
        self._render_failed = False
        world = getattr(env.unwrapped, "world", None)
        if world is None or not hasattr(world, "model"):
            return
        try:
            import mujoco

            vis = world.model.vis.global_
            # the offscreen buffer only sizes the render target: raising it changes no physics
            vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
            self._renderer = mujoco.Renderer(world.model, height, width)
        except Exception as exc:  # noqa: BLE001 - no GL context: callers go on without a scene
            logger.info("scene renderer unavailable: %r", exc)
            self._renderer = None

    @property
    def available(self) -> bool:
        return self._renderer is not None or (getattr(self.env, "render_mode", None) == "rgb_array")

    def _env_render(self) -> np.ndarray | None:
        if self._render_failed or getattr(self.env, "render_mode", None) != "rgb_array":
            return None
        try:
            return self.env.render()
        except Exception as exc:  # noqa: BLE001 - a broken render must not kill the episode
            logger.info("env.render() failed: %r", exc)
            self._render_failed = True
            return None

    def reset(self) -> None:
        """Re-frame the camera on the new episode's layout and forget the stream state."""
        self._cam = None
        self._stream.reset()

    def frame(self) -> np.ndarray | None:
        """The current scene (uint8 RGB), with the stream while water leaves the cup."""
        if self._renderer is None:
            return self._env_render()
        world = self.env.unwrapped.world
        if self.camera_name == "frame":
            if self._cam is None:
                self._cam = frame_camera(world)
            self._renderer.update_scene(world.data, camera=self._cam)
        else:
            try:
                self._renderer.update_scene(world.data, camera=self.camera_name)
            except Exception:  # noqa: BLE001 - unknown camera name: the framed camera instead
                self.camera_name = "frame"
                return self.frame()
        if self._stream.flowing(world):
            pts = stream_path(world)
            if pts is not None:
                add_stream_geoms(self._renderer.scene, pts)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
