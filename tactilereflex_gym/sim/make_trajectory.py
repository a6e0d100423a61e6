"""Generate the demonstration pour ``tactilereflex_gym/data/pour_trajectory.npz`` by IK.

Like the paper's kinesthetic teaching: grasp (hold still while the gripper closes), lift, tilt about
the grasp axis while moving over the target, pour, return. The target container is placed where the
stream from the lip lands when the cup keeps its grasp-time pose, as a demonstrator would put it.

Run: ``python -m tactilereflex_gym.sim.make_trajectory`` (deterministic; a few seconds).
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from tactilereflex_gym.sim import conventions as cv
from tactilereflex_gym.sim import scene
from tactilereflex_gym.sim.cup import SOFT_CUP
from tactilereflex_gym.sim.ik import solve_ik
from tactilereflex_gym.sim.liquid import LiquidModel
from tactilereflex_gym.sim.piper_arm import JOINT_NAMES, arm_xml

OUT = Path(__file__).resolve().parents[1] / "data" / "pour_trajectory.npz"
RATE_HZ = 50.0
# (time s, grip centre in cylindrical coordinates about the arm base: radius m, azimuth deg,
#  height m; tilt about the grasp axis deg; phase starting at this keyframe). The cup is carried
#  sideways off its support block before it is lowered and tilted over the target.
KEYFRAMES = [
    (0.0, 0.30, 0.0, 0.20, 0.0, "grasp"),
    (3.0, 0.30, 0.0, 0.20, 0.0, "lift"),
    (5.0, 0.30, 0.0, 0.26, 0.0, "carry"),
    (7.5, 0.26, -40.0, 0.22, 0.0, "tilt"),
    (12.5, 0.22, -40.0, 0.10, 95.0, "pour"),
    (15.0, 0.22, -40.0, 0.10, 95.0, "return"),
    (19.0, 0.26, -40.0, 0.22, 0.0, "end"),
]


def _ry(deg: float) -> np.ndarray:
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(deg: float) -> np.ndarray:
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _pose(r: float, az: float, z: float, tilt: float) -> tuple[np.ndarray, np.ndarray]:
    a = math.radians(az)
    # Approach stays radial: the home orientation turned by the azimuth, tilted about the grasp axis.
    return np.array([r * math.cos(a), r * math.sin(a), z]), _rz(az) @ _ry(tilt) @ scene.GRASP_MAT


def _smooth(u: float) -> float:
    """Minimum-jerk time scaling on [0, 1]."""
    return u * u * u * (10 - 15 * u + 6 * u * u)


def generate() -> dict:
    model = mujoco.MjModel.from_xml_string(scene._assemble(arm_xml(scene.gripper_xml()), ""))
    data = mujoco.MjData(model)
    jids = np.array([model.joint(n).id for n in JOINT_NAMES])
    t_end = KEYFRAMES[-1][0]
    ts = np.arange(0.0, t_end + 1e-9, 1.0 / RATE_HZ)
    q = np.array(scene.home_qpos())
    qs, phases, tilts, grips = [], [], [], []
    for t in ts:
        k = max(i for i, kf in enumerate(KEYFRAMES) if kf[0] <= t + 1e-12)
        k = min(k, len(KEYFRAMES) - 2)
        (t0, *c0, ph), (t1, *c1, _) = KEYFRAMES[k], KEYFRAMES[k + 1]
        u = _smooth(min(1.0, max(0.0, (t - t0) / (t1 - t0))))
        r, az, z, tilt = ((1 - u) * np.asarray(c0) + u * np.asarray(c1)).tolist()
        pos, mat = _pose(r, az, z, tilt)
        q, _ = solve_ik(model, cv.GRIP_SITE, pos, mat, q, jids, data=data)
        qs.append(q.copy())
        phases.append(ph if t < t_end else "end")
        tilts.append(tilt)
        grips.append(pos)
    # Where the stream lands at full tilt if the cup kept its grasp pose in the gripper.
    i_pour = int(np.argmax(np.asarray(tilts)))
    data.qpos[: len(JOINT_NAMES)] = qs[i_pour]
    mujoco.mj_kinematics(model, data)
    Rg = data.site_xmat[model.site(cv.GRIP_SITE).id].reshape(3, 3)
    # Cup frame = gripper frame with the cup axis along -x_gripper (GRASP_MAT maps cup -> gripper
    # axes at the home pose, where the cup frame equals the world frame).
    cup_R = Rg @ scene.GRASP_MAT.T
    cup_pos = grips[i_pour] - cup_R[:, 2] * SOFT_CUP.grasp_height
    liq = LiquidModel(SOFT_CUP.radius, SOFT_CUP.height, 0.0)
    lip = liq.lip_point(cup_pos, cup_R)
    v = 0.25 * cup_R[:, 2]
    rim = scene.TARGET_HEIGHT
    dz = lip[2] - rim
    tf = (v[2] + math.sqrt(v[2] ** 2 + 2 * 9.81 * max(dz, 0.0))) / 9.81
    target = np.array([lip[0] + v[0] * tf, lip[1] + v[1] * tf, 0.0])
    phase_names = np.array(phases)
    outer = 2 * (SOFT_CUP.radius + scene.WALL_THICK)
    stroke = np.where(ts < 0.5, 0.07, outer - 0.002)
    effort = np.where(ts < 0.5, 0.0, 1200.0)
    return {
        "t": ts,
        "q": np.asarray(qs),
        "phase": phase_names,
        "tilt_deg": np.asarray(tilts),
        "grasp": ts >= 0.5,
        "stroke": stroke,
        "effort": effort,
        "target_pos": target,
    }


def main() -> None:
    traj = generate()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(OUT, **traj)
    print(f"wrote {OUT}: {traj['t'].size} samples, {traj['t'][-1]:.1f} s, target {np.round(traj['target_pos'], 3)}")


if __name__ == "__main__":
    main()
