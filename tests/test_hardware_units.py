"""Unit conversions and clipping at the SDK boundary, and the CAN frame layouts."""

import math

import numpy as np
import pytest

from tactilereflex_gym.contract import PIPER_JOINT_LIMITS_RAD
from tactilereflex_gym.hardware import protocol as P
from tactilereflex_gym.hardware.units import (
    ERR_NONFINITE,
    clip_gripper,
    clip_joints,
    effort_to_sdk,
    joint_from_sdk,
    joint_to_sdk,
    stroke_from_sdk,
    stroke_to_sdk,
)


def test_sdk_integers():
    assert stroke_to_sdk(0.07) == 70_000  # 0.001 mm
    assert stroke_from_sdk(38_500) == pytest.approx(0.0385)
    assert joint_to_sdk(math.pi / 2) == 90_000  # 0.001 deg
    assert joint_to_sdk(-0.5) == -28_648
    assert joint_from_sdk(joint_to_sdk(1.2345)) == pytest.approx(1.2345, abs=1e-5)
    assert isinstance(effort_to_sdk(1200.4), int) and effort_to_sdk(1200.4) == 1200
    assert effort_to_sdk(-5) == 0 and effort_to_sdk(9000) == 5000


def test_clipping_reports_what_was_clipped():
    lim = np.asarray(PIPER_JOINT_LIMITS_RAD)
    q, clipped = clip_joints(np.array([3.0, 0.1, 0.1, 0, 0, 0]), lim)
    assert q[0] == pytest.approx(2.6179) and q[2] == 0.0
    assert clipped == (True, False, True, False, False, False)
    q, clipped = clip_joints(np.array([0.5, 0.5, -0.5, 0, 0, 0]), lim, current=np.zeros(6) + [0, 0.5, -0.5, 0, 0, 0],
                             max_step=0.1)
    assert q[0] == pytest.approx(0.1) and clipped[0] and not clipped[1]
    s, e, cs, ce = clip_gripper(0.09, 6000.0, (0.0, 0.07), (0.0, 5000.0))
    assert (s, e, cs, ce) == (0.07, 5000.0, True, True)
    s, e, cs, ce = clip_gripper(0.03, 1200.0, (0.0, 0.07), (0.0, 5000.0))
    assert (cs, ce) == (False, False)


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_nonfinite_commands_raise(bad):
    lim = np.asarray(PIPER_JOINT_LIMITS_RAD)
    with pytest.raises(ValueError, match="NaN or inf"):
        clip_joints(np.array([bad, 0, 0, 0, 0, 0]), lim)
    with pytest.raises(ValueError, match="refusing to command"):
        clip_gripper(0.03, bad, (0.0, 0.07), (0.0, 5000.0))
    assert "refusing" in ERR_NONFINITE


def test_frame_layouts_match_piper_sdk_parser():
    """Our struct layouts decode to what piper_sdk's own parser reads from the same bytes."""
    import can
    from piper_sdk.piper_msgs.msg_v2 import PiperMessage
    from piper_sdk.protocol.protocol_v2 import C_PiperParserV2

    parser, msg = C_PiperParserV2(), PiperMessage()
    data = P.pack_gripper_feedback(38_500, 1500, 0b1100_0000)
    assert parser.DecodeMessage(can.Message(arbitration_id=P.ID_GRIPPER_FEEDBACK, data=data), msg)
    assert (msg.gripper_feedback.grippers_angle, msg.gripper_feedback.grippers_effort) == (38_500, 1500)
    assert msg.gripper_feedback.status_code == 0b1100_0000
    data = P.pack_pair(-28_648, 5_730)
    assert parser.DecodeMessage(can.Message(arbitration_id=P.ID_JOINT_FEEDBACK[2], data=data), msg)
    assert (msg.arm_joint_feedback.joint_5, msg.arm_joint_feedback.joint_6) == (-28_648, 5_730)
    assert P.fault_names(0b0010_0001, P.GRIPPER_FAULT_BITS) == ["voltage_low", "driver_error"]
