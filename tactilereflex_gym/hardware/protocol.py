"""Piper CAN frame ids and byte layouts (big-endian), shared by the simulated node and the link.

The real arm and ``piper_sdk`` (protocol V2) use these layouts; the simulated node encodes and
decodes them with :mod:`struct` so that it does not depend on the SDK's parser.
"""

from __future__ import annotations

import re
import struct

# --- commands (host -> arm) ---
ID_MOTION_CTRL_1 = 0x150  # u8 emergency_stop (1 stop, 2 resume), u8 track, u8 teach
ID_MOTION_CTRL_2 = 0x151  # u8 ctrl_mode, u8 move_mode, u8 speed %, u8 mit, u8 residence, u8 install
ID_JOINT_CTRL = (0x155, 0x156, 0x157)  # int32 pairs, 0.001 deg
ID_GRIPPER_CTRL = 0x159  # int32 stroke 0.001 mm, u16 effort 0.001 N*m, u8 code, u8 set_zero
ID_MOTOR_ENABLE = 0x471  # u8 motor (7 = all), u8 flag (1 disable, 2 enable)

# --- feedback (arm -> host) ---
ID_ARM_STATUS = 0x2A1  # u8 ctrl_mode, u8 arm_status, u8 mode_feed, u8 teach, u8 motion, u8 traj, u16 err
ID_JOINT_FEEDBACK = (0x2A5, 0x2A6, 0x2A7)  # int32 pairs, 0.001 deg
ID_GRIPPER_FEEDBACK = 0x2A8  # int32 stroke 0.001 mm, int16 effort 0.001 N*m, u8 status bits
ID_DRIVER_HIGH = tuple(range(0x251, 0x257))
ID_DRIVER_LOW = tuple(range(0x261, 0x267))  # u16 volt 0.1 V, i16 foc temp, i8 motor temp, u8 status, u16 current

ID_FIRMWARE = 0x4AF  # query: u8 0x01; answer: ASCII text frames holding "S-V<major>.<minor>-<patch>"
FIRMWARE_JOINT_ZERO_MIN = (1, 6, 3)
"""Oldest firmware whose joint zero is the one the model uses (piper_sdk ``dh_is_offset = 1``): on
older firmware j2 and j3 are measured from a zero 2 deg away and the flange lands ~10 mm elsewhere."""

FEEDBACK_IDS = (ID_ARM_STATUS, *ID_JOINT_FEEDBACK, ID_GRIPPER_FEEDBACK, *ID_DRIVER_LOW)
LIVENESS_IDS = (*ID_JOINT_FEEDBACK, ID_GRIPPER_FEEDBACK)
"""Feedback ids whose age decides whether the link is alive (joint and gripper state)."""

GRIPPER_STROKE_MAX = 70_000
"""The Piper gripper's physical stroke is 0-70 mm (0.001 mm counts)."""
GRIPPER_STROKE_MARGIN = 5_000
"""Readings up to 5 mm outside the stroke are still taken as positions (a zero offset, overtravel at
the end stops); farther out a reading cannot be where the fingers are and the frame is rejected."""
SDK_STROKE_LIMIT = 150_000
"""piper_sdk silently drops gripper frames beyond +-150 mm (its abnormal-data filter)."""
SDK_JOINT_LIMIT = 3_000_000
"""piper_sdk silently drops joint frames beyond +-3000 deg."""

GRIPPER_CODE_DISABLE = 0x00
GRIPPER_CODE_ENABLE = 0x01
GRIPPER_CODE_DISABLE_CLEAR = 0x02
GRIPPER_CODE_ENABLE_CLEAR = 0x03

# gripper status bits (0x2A8 byte 6) and driver status bits (0x261-0x266 byte 5)
BIT_VOLTAGE_LOW = 0
BIT_MOTOR_OVERTEMP = 1
BIT_DRIVER_OVERCURRENT = 2
BIT_DRIVER_OVERTEMP = 3
BIT_SENSOR_OR_COLLISION = 4
BIT_DRIVER_ERROR = 5
BIT_ENABLED = 6
BIT_HOMED_OR_STALL = 7
GRIPPER_FAULT_BITS = {
    BIT_VOLTAGE_LOW: "voltage_low",
    BIT_MOTOR_OVERTEMP: "motor_overtemperature",
    BIT_DRIVER_OVERCURRENT: "driver_overcurrent",
    BIT_DRIVER_OVERTEMP: "driver_overtemperature",
    BIT_SENSOR_OR_COLLISION: "sensor_fault",
    BIT_DRIVER_ERROR: "driver_error",
}
BIT_DRIVER_STALL = BIT_HOMED_OR_STALL
"""In the driver status (0x261-0x266 byte 5) bit 7 is stall protection (piper_sdk
``foc_status.stall_status``); in the gripper status it is the homing flag, not a fault."""
DRIVER_FAULT_BITS = {
    BIT_VOLTAGE_LOW: "voltage_low",
    BIT_MOTOR_OVERTEMP: "motor_overtemperature",
    BIT_DRIVER_OVERCURRENT: "driver_overcurrent",
    BIT_DRIVER_OVERTEMP: "driver_overtemperature",
    BIT_SENSOR_OR_COLLISION: "collision_protection",
    BIT_DRIVER_ERROR: "driver_error",
}

# 0x2A1 bytes 6-7: one big-endian u16 error code, as piper_sdk reads it (ArmMsgFeedbackStatus.err_code):
# byte 6 = bits 8-13 "joint 1-6 angle limit exceeded", byte 7 = bits 0-5 "joint 1-6 communication fault"
ERR_CODE_LIMIT_SHIFT = 8
ERR_CODE_COMM_SHIFT = 0

_PAIR = struct.Struct(">ii")
_GRIPPER_CTRL = struct.Struct(">iHBB")
_GRIPPER_FB = struct.Struct(">ihBx")
_STATUS = struct.Struct(">BBBBBBH")
_DRIVER_LOW = struct.Struct(">HhbBH")


def pack_pair(a: int, b: int) -> bytes:
    return _PAIR.pack(int(a), int(b))


def unpack_pair(data: bytes) -> tuple[int, int]:
    return _PAIR.unpack(bytes(data[:8]))


def pack_gripper_ctrl(stroke: int, effort: int, code: int, set_zero: int = 0) -> bytes:
    return _GRIPPER_CTRL.pack(int(stroke), int(effort), int(code), int(set_zero))


def unpack_gripper_ctrl(data: bytes) -> tuple[int, int, int, int]:
    return _GRIPPER_CTRL.unpack(bytes(data[:8]))


def pack_gripper_feedback(stroke: int, effort: int, status: int) -> bytes:
    return _GRIPPER_FB.pack(int(stroke), int(effort), int(status) & 0xFF)


def unpack_gripper_feedback(data: bytes) -> tuple[int, int, int]:
    return _GRIPPER_FB.unpack(bytes(data[:8]))


def stroke_plausible(counts: int) -> bool:
    """Whether a gripper reading (0.001 mm) can be where the fingers are: the stroke +- the margin."""
    return -GRIPPER_STROKE_MARGIN <= counts <= GRIPPER_STROKE_MAX + GRIPPER_STROKE_MARGIN


def pack_status(ctrl_mode: int, arm_status: int, mode_feed: int, motion_status: int, err: int) -> bytes:
    return _STATUS.pack(ctrl_mode, arm_status, mode_feed, 0, motion_status, 0, err & 0xFFFF)


def unpack_status(data: bytes) -> tuple[int, int, int, int, int, int, int]:
    """(ctrl_mode, arm_status, mode_feed, teach, motion, trajectory, err_code) of a 0x2A1 frame."""
    return _STATUS.unpack(bytes(data[:8]))


def arm_error_joints(err_code: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Joints (1-6) of a 0x2A1 error code: (angle limit exceeded, communication fault)."""
    def joints(shift: int) -> tuple[int, ...]:
        return tuple(j + 1 for j in range(6) if err_code & (1 << (shift + j)))

    return joints(ERR_CODE_LIMIT_SHIFT), joints(ERR_CODE_COMM_SHIFT)


def pack_driver_low(status: int, volt_dv: int = 240, foc_temp: int = 30, motor_temp: int = 30) -> bytes:
    return _DRIVER_LOW.pack(volt_dv, foc_temp, motor_temp, int(status) & 0xFF, 100)


def unpack_driver_low(data: bytes) -> tuple[int, int, int, int, int]:
    return _DRIVER_LOW.unpack(bytes(data[:8]))


def fault_names(status: int, table: dict[int, str]) -> list[str]:
    """Names of the fault bits set in ``status``."""
    return [name for bit, name in table.items() if status & (1 << bit)]


def parse_firmware(text: str | None) -> tuple[int, int, int] | None:
    """``(major, minor, patch)`` of a Piper firmware string such as ``"S-V1.6-3"``; None if unreadable."""
    m = re.search(r"S-V(\d+)\.(\d+)-(\d+)", text or "")
    return None if m is None else (int(m[1]), int(m[2]), int(m[3]))
