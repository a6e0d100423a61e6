"""MJCF of the AgileX Piper arm built from the Denavit-Hartenberg table that ``piper_sdk`` ships.

The SDK's forward kinematics (``piper_sdk.kinematics.C_PiperForwardKinematics``) uses modified
(Craig) DH parameters: link i = Rx(alpha_i) Tx(a_i) Rz(theta_i + q_i) Tz(d_i). Copying the numbers
(not importing the SDK) keeps the simulator free of the hardware dependency; a test checks that
our kinematics matches the SDK's.
"""

from __future__ import annotations

import math

import numpy as np

from tactilereflex_gym.contract import PIPER_JOINT_LIMITS_RAD

# piper_sdk 0.6.2, C_PiperForwardKinematics(dh_is_offset=0x01); lengths converted mm -> m.
DH_A = (0.0, 0.0, 0.28503, -0.02198, 0.0, 0.0)
DH_ALPHA = (0.0, -math.pi / 2, 0.0, math.pi / 2, -math.pi / 2, math.pi / 2)
DH_THETA = (0.0, -math.pi * 172.22 / 180, -102.78 / 180 * math.pi, 0.0, 0.0, 0.0)
DH_D = (0.123, 0.0, 0.0, 0.25075, 0.0, 0.091)

JOINT_LIMITS = PIPER_JOINT_LIMITS_RAD
JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 7))
ARM_ACTUATORS = tuple(f"act_joint{i}" for i in range(1, 7))

# Link masses (kg) of a ~4 kg arm; gravity is compensated (``gravcomp``) like the Piper's own
# controller does, so the values only shape the dynamics the position servos see.
LINK_MASSES = (0.7, 1.0, 0.7, 0.4, 0.3, 0.2)
ARM_KP = (400.0, 400.0, 300.0, 100.0, 100.0, 60.0)
"""Joint servo stiffness (N*m/rad); critically damped with ARM_KV."""
ARM_KV = (40.0, 40.0, 30.0, 8.0, 8.0, 5.0)
ARM_ARMATURE = (0.3, 0.3, 0.2, 0.05, 0.05, 0.03)


def _quat_mul(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = q1
    w2, x2, y2, z2 = q2
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def link_frame(i: int) -> tuple[np.ndarray, np.ndarray]:
    """Position and quaternion (w, x, y, z) of link ``i``'s joint frame in link ``i-1``'s frame."""
    a, alpha, theta, d = DH_A[i], DH_ALPHA[i], DH_THETA[i], DH_D[i]
    pos = np.array([a, -math.sin(alpha) * d, math.cos(alpha) * d])
    qx = np.array([math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0])
    qz = np.array([math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)])
    return pos, _quat_mul(qx, qz)


def dh_forward(q: np.ndarray) -> np.ndarray:
    """4x4 pose of the link-6 flange frame for joint angles ``q`` (rad), base frame, metres."""
    T = np.eye(4)
    for i in range(6):
        a, alpha, theta, d = DH_A[i], DH_ALPHA[i], DH_THETA[i] + q[i], DH_D[i]
        ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
        Ti = np.array(
            [
                [ct, -st, 0, a],
                [st * ca, ct * ca, -sa, -sa * d],
                [st * sa, ct * sa, ca, ca * d],
                [0, 0, 0, 1],
            ]
        )
        T = T @ Ti
    return T


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in v)


def arm_xml(gripper_xml: str, base_pos=(0.0, 0.0, 0.0)) -> str:
    """Nested ``<body>`` XML of the six links with ``gripper_xml`` attached to the flange."""
    inner = gripper_xml
    # Build from the flange inwards so every link can draw a capsule towards its child.
    for i in reversed(range(6)):
        pos, quat = link_frame(i)
        lo, hi = JOINT_LIMITS[i]
        child_pos = link_frame(i + 1)[0] if i < 5 else np.array([0.0, 0.0, 0.0])
        seg = np.linalg.norm(child_pos)
        vis = (
            f'<geom type="capsule" fromto="0 0 0 {_fmt(child_pos)}" size="0.035" group="1" '
            f'contype="0" conaffinity="0" rgba="0.75 0.75 0.78 1" mass="0"/>'
            if seg > 1e-6
            else '<geom type="sphere" size="0.035" group="1" contype="0" conaffinity="0" '
            'rgba="0.75 0.75 0.78 1" mass="0"/>'
        )
        inner = (
            f'<body name="link{i + 1}" pos="{_fmt(pos if i > 0 else np.asarray(base_pos) + pos)}" '
            f'quat="{_fmt(quat)}" gravcomp="1">'
            f'<inertial pos="{_fmt(child_pos / 2)}" mass="{LINK_MASSES[i]}" diaginertia="0.002 0.002 0.002"/>'
            f'<joint name="{JOINT_NAMES[i]}" axis="0 0 1" range="{lo} {hi}" armature="{ARM_ARMATURE[i]}" '
            f'damping="0.5"/>{vis}{inner}</body>'
        )
    return inner


def arm_actuators_xml() -> str:
    out = []
    for i in range(6):
        lo, hi = JOINT_LIMITS[i]
        out.append(
            f'<position name="{ARM_ACTUATORS[i]}" joint="{JOINT_NAMES[i]}" kp="{ARM_KP[i]}" '
            f'kv="{ARM_KV[i]}" ctrlrange="{lo} {hi}" forcerange="-60 60"/>'
        )
    return "".join(out)
