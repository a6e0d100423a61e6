"""IK-based scripted pour: grasp, lift, tilt while carrying over the target container, pour, return.

The gripper pose is planned in the world frame from the pose at the first step and the target
container's position, and turned into joint targets by damped least-squares IK on the env's own
MuJoCo model (:func:`tactilereflex_gym.sim.ik.solve_ik`, on a scratch ``MjData``: the env's state is
never touched). The tilt is a rotation about one of the gripper's own axes at the grasp: its approach
axis (default: the wrist roll, reachable past 90 degrees on the Piper; the cup tips towards a finger)
or its closing axis (the pads' normal; the Piper's wrist limits this to about 70 degrees). Its profile
is :class:`TiltProfile`.
The gripper part is only the intent (close at a nominal effort); the reflex beneath does the rest.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import mujoco
import numpy as np

ERR_NOT_MUJOCO = (
    "ScriptedPourPolicy needs a MuJoCo env exposing `model`/`data` (or `world.model`/`world.data`) on "
    "env.unwrapped (Pour-v0 does); got {env}. For other envs replay a JointTrajectory with TrajectoryPolicy"
)
ERR_PROFILE = "invalid tilt profile: {reason}"
ERR_ARM_MODE = "ScriptedPourPolicy sends joint targets: make the env with arm_mode='joint' (got {mode!r})"
WARN_UNREACHABLE = (
    "scripted pour pose at t={t:.2f} s is not reachable (IK residual {res:.3g}); the arm follows the "
    "closest reachable pose. Change TiltProfile (tilt_deg, axis, pour_offset, pour_height_m)"
)
IK_TOLERANCE = 1e-3
SHAPES = ("linear", "smoothstep")
AXES = ("approach", "closing")


@dataclass
class TiltProfile:
    """Timing (s) and geometry of the scripted pour (defaults follow Pour-v0's shipped demonstration)."""

    tilt_deg: float = 95.0
    """Peak tilt of the cup axis from vertical."""
    shape: str = "smoothstep"
    """Angle-versus-time profile of the tilt and untilt ramps (one of SHAPES)."""
    axis: str = "closing"
    """Gripper axis the tilt turns about (one of AXES)."""
    direction: float = 1.0
    """Sign of the tilt about that axis (+1 or -1)."""
    t_grasp: float = 2.5
    """Stand still while the reflex closes and settles (the paper holds 2 s in HOLDING)."""
    t_lift: float = 2.0
    t_carry: float = 3.0
    """Turn about the arm base and move above the target container, upright, at the lifted height."""
    t_tilt: float = 4.0
    """Lower to the pour height while tilting."""
    t_hold: float = 3.0
    t_untilt: float = 3.0
    """Rise back to the carry pose while turning upright."""
    t_return: float = 3.0
    """Carry back to the lifted start pose."""
    lift_m: float = 0.05
    pour_offset: tuple[float, float] = (-0.022, 0.0)
    """Grip-centre position relative to the target container's base centre while pouring, (radial,
    tangential) in m in the frame turned towards the target about the arm base (radial < 0: nearer
    the base than the container centre)."""
    pour_height_m: float = 0.10
    """Grip-centre height above the target container's base while pouring (m)."""
    grasp_effort: float = 1200.0
    """Nominal effort of the close intent (the reflex's e_init for this grasp)."""

    def __post_init__(self) -> None:
        times = [self.t_grasp, self.t_lift, self.t_carry, self.t_tilt, self.t_hold, self.t_untilt, self.t_return]
        if not all(np.isfinite(t) and t >= 0 for t in times) or self.t_tilt <= 0:
            raise ValueError(ERR_PROFILE.format(reason=f"durations must be finite >= 0 (t_tilt > 0), got {times}"))
        if self.shape not in SHAPES:
            raise ValueError(ERR_PROFILE.format(reason=f"shape {self.shape!r} not in {SHAPES}"))
        if self.axis not in AXES or self.direction not in (1.0, -1.0, 1, -1):
            raise ValueError(ERR_PROFILE.format(reason=f"axis {self.axis!r} not in {AXES} or direction not +-1"))
        if not (0.0 <= self.tilt_deg <= 150.0):
            raise ValueError(ERR_PROFILE.format(reason=f"tilt_deg={self.tilt_deg} outside [0, 150]"))
        if not (0.0 < self.grasp_effort <= 5000.0):
            raise ValueError(ERR_PROFILE.format(reason=f"grasp_effort={self.grasp_effort} outside (0, 5000]"))

    @property
    def duration(self) -> float:
        return self.t_grasp + self.t_lift + self.t_carry + self.t_tilt + self.t_hold + self.t_untilt + self.t_return


def _ramp(x: float, shape: str) -> float:
    x = float(np.clip(x, 0.0, 1.0))
    return x if shape == "linear" else x * x * (3.0 - 2.0 * x)


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` about the unit vector ``axis`` (world frame)."""
    quat = np.empty(4)
    mujoco.mju_axisAngle2Quat(quat, np.asarray(axis, dtype=float), float(angle))
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


class ScriptedPourPolicy:
    """Scripted pour on a MuJoCo env (``arm_mode="joint"``) with the tilt profile as parameters."""

    def __init__(
        self,
        env,
        profile: TiltProfile | None = None,
        target_pos: np.ndarray | None = None,
        site: str | None = None,
        joint_names: tuple[str, ...] | None = None,
    ) -> None:
        from tactilereflex_gym.contract import control_hz_of
        from tactilereflex_gym.sim import conventions as cv
        from tactilereflex_gym.sim.piper_arm import JOINT_NAMES

        from .demos_source import mujoco_model_data

        base = env.unwrapped
        model, data = mujoco_model_data(env)
        if not isinstance(model, mujoco.MjModel) or not isinstance(data, mujoco.MjData):
            raise TypeError(ERR_NOT_MUJOCO.format(env=type(base).__name__))
        mode = getattr(base, "arm_mode", "joint")
        if mode != "joint":
            raise ValueError(ERR_ARM_MODE.format(mode=mode))
        self.env = base
        self.model, self.data = model, data
        self.profile = profile or TiltProfile()
        self.site = site or cv.GRIP_SITE
        self.joint_ids = np.array([model.joint(n).id for n in (joint_names or JOINT_NAMES)])
        self._target_body = cv.TARGET_BODY
        self._target_override = None if target_pos is None else np.asarray(target_pos, dtype=float)
        self.control_hz = control_hz_of(env)
        self._scratch = mujoco.MjData(model)
        self.reset()

    def reset(self, *, seed: int | None = None) -> None:
        self._step = 0
        self._start: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._q_prev: np.ndarray | None = None
        self.ik_residual_max = 0.0

    @property
    def finished(self) -> bool:
        return self._step / self.control_hz > self.profile.duration

    def _capture_start(self) -> None:
        m, d = self.model, self.data
        sid = m.site(self.site).id
        q0 = d.qpos[m.jnt_qposadr[self.joint_ids]].copy()
        if self._target_override is not None:
            target = self._target_override
        else:
            target = d.xpos[m.body(self._target_body).id].copy()
        self._start = (d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy(), q0)
        self._target = target
        self._q_prev = q0

    def pose_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Planned grip-centre position and orientation (world) at time ``t`` of the script.

        Positions are interpolated in cylindrical coordinates about the arm base (radius, azimuth,
        height), so the carry is an arc like the base joint turning, and the gripper yaws with the
        azimuth so that it keeps facing away from the base.
        """
        p0, r0, _ = self._start
        pr = self.profile
        az_t = float(np.arctan2(self._target[1], self._target[0]))
        radial = np.array([np.cos(az_t), np.sin(az_t), 0.0])
        tangential = np.array([-np.sin(az_t), np.cos(az_t), 0.0])
        pour_xy = self._target + pr.pour_offset[0] * radial + pr.pour_offset[1] * tangential
        start = np.array([np.hypot(p0[0], p0[1]), np.arctan2(p0[1], p0[0]), p0[2]])
        lifted = start + np.array([0.0, 0.0, pr.lift_m])
        above = np.array([np.hypot(pour_xy[0], pour_xy[1]), np.arctan2(pour_xy[1], pour_xy[0]), lifted[2]])
        pour = np.array([above[0], above[1], self._target[2] + pr.pour_height_m])
        tilt_max = np.deg2rad(pr.tilt_deg)
        # (end time, cylindrical pose at the end, tilt at the end) of each segment, from the start pose
        segments = [
            (pr.t_grasp, start, 0.0),
            (pr.t_lift, lifted, 0.0),
            (pr.t_carry, above, 0.0),
            (pr.t_tilt, pour, tilt_max),
            (pr.t_hold, pour, tilt_max),
            (pr.t_untilt, above, 0.0),
            (pr.t_return, lifted, 0.0),
        ]
        cyl, angle, t0 = start, 0.0, 0.0
        for dur, target, tilt in segments:
            if t < t0 + dur:
                x = _ramp((t - t0) / max(dur, 1e-9), pr.shape)
                cyl, angle = cyl + x * (target - cyl), angle + x * (tilt - angle)
                break
            cyl, angle, t0 = target, tilt, t0 + dur
        pos = np.array([cyl[0] * np.cos(cyl[1]), cyl[0] * np.sin(cyl[1]), cyl[2]])
        yawed = _rotation(np.array([0.0, 0.0, 1.0]), cyl[1] - start[1]) @ r0
        axis = yawed[:, 2] if pr.axis == "approach" else yawed[:, 1]
        return pos, _rotation(axis, pr.direction * angle) @ yawed

    def act(self, obs=None, info=None) -> np.ndarray:
        from tactilereflex_gym.sim.ik import solve_ik

        if self._start is None:
            self._capture_start()
        t = self._step / self.control_hz
        pos, mat = self.pose_at(t)
        q, res = solve_ik(
            self.model, self.site, pos, mat, self._q_prev, self.joint_ids,
            iters=50, data=self._scratch, raise_on_fail=False,
        )  # fmt: skip
        if res > IK_TOLERANCE and self.ik_residual_max <= IK_TOLERANCE:
            warnings.warn(WARN_UNREACHABLE.format(t=t, res=res), stacklevel=2)
        self.ik_residual_max = max(self.ik_residual_max, float(res))
        self._q_prev = q
        self._step += 1
        # The close intent lasts the whole script: putting the cup down is not part of it.
        return np.concatenate([q, [0.0, self.profile.grasp_effort]]).astype(np.float32)

    __call__ = act
