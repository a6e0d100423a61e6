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

# Link inertials (mass kg, centre of mass m and full inertia kg m^2 "ixx iyy izz ixy ixz iyz", both
# in this model's DH link frames) from the AgileX Piper URDF (piper_ros, piper_description) as
# MuJoCo Menagerie's agilex_piper/piper.xml (MIT licence) carries it, moved from its URDF link frames
# into ours by the fixed transforms between the two chains (constant to 4e-5 m over random
# configurations; link 6 to 2.5e-3 m, Menagerie's 1.4 mm flange offset). Link 6 holds the gripper
# housing, as in the URDF; the URDF's link 5 and 6 inertias are its own 1e-3 placeholders.
# docs/simulator.md ("Arm") gives the derivation. Gravity is compensated (``gravcomp``) on every
# moving body, like the Piper's own controller does, so these values shape only the dynamics the
# position servos see.
LINK_INERTIALS = (
    (0.097868, (0.000310283, -0.00131676, -0.00922875),
     (9.24968e-05, 7.76684e-05, 8.24589e-05, -1.09156e-07, 9.91287e-07, 1.9748e-06)),
    (0.290889, (0.147794, -0.0173929, 0.00175273),
     (0.000150191, 0.00172677, 0.00177546, 8.59374e-05, -1.08671e-06, -9.93026e-07)),
    (0.290848, (-0.0156614, -0.104473, 0.000510642),
     (0.000221769, 0.000100862, 0.000241923, -7.57419e-06, 6.37215e-07, 8.16983e-07)),
    (0.127087, (-0.000278113, 0.00104109, -0.0047151),
     (3.82012e-05, 4.87049e-05, 4.10592e-05, -4.91518e-08, -4.89595e-08, -6.72384e-08)),
    (0.144711, (-9.78536e-05, -0.0566921, -0.00194728), (0.001, 0.001, 0.001, 0.0, 0.0, 0.0)),
    (1.2, (0.00192225, 0.0110555, 0.0315574), (0.001, 0.001, 0.001, 0.0, 0.0, 0.0)),
)
FINGER_MASS = 0.0264823
"""Each finger (URDF link7 / link8), pad included."""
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
            f'<inertial pos="{_fmt(LINK_INERTIALS[i][1])}" mass="{LINK_INERTIALS[i][0]}" '
            f'fullinertia="{_fmt(LINK_INERTIALS[i][2])}"/>'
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
