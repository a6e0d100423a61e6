"""The real piper_sdk against the simulated Piper node on python-can's virtual bus."""

import time

import numpy as np
import pytest

from tactilereflex_gym.hardware import protocol as P
from tactilereflex_gym.hardware.piper_link import CAN_UP_HINT, PiperLink
from tactilereflex_gym.testing.grasp_scene import wait_until
from tactilereflex_gym.testing.piper_fixtures import sdk_singletons, unique_channel
from tactilereflex_gym.testing.sim_node import SimulatedPiperNode


@pytest.fixture
def node_link(no_leaks):
    ch = unique_channel("link")
    node = SimulatedPiperNode(ch, object_width=0.04).start()
    link = PiperLink(ch, "virtual")
    try:
        yield node, link
    finally:
        link.disconnect()
        node.stop()


def test_connect_enable_disconnect(node_link):
    node, link = node_link
    link.connect()
    assert link.connected and not node.snapshot().arm_enabled
    link.enable()
    s = node.snapshot()
    assert s.arm_enabled and s.gripper_enabled and (s.ctrl_mode, s.move_mode) == (0x01, 0x01)
    assert s.effort_cmd == 0  # enabling never squeezes
    link.disconnect()
    assert not link.connected and sdk_singletons() == []
    link.connect()  # a second connect on the same channel works after a clean disconnect
    assert link.health().feedback_age < 0.1


def test_commands_reach_the_node_with_sdk_encoding(node_link):
    node, link = node_link
    link.connect()
    link.enable()
    n = node.snapshot().n_gripper_cmds
    link.send_joints(np.array([0.1, 0.5, -0.5, 0.0, 0.2, -0.3]))
    link.send_gripper(0.0305, 1234.6)
    assert wait_until(lambda: node.snapshot().n_gripper_cmds > n, 1.0)
    s = node.snapshot()
    assert s.last_joint_cmd_raw == (5730, 28648, -28648, 0, 11459, -17189)  # 0.001 deg
    assert s.last_gripper_cmd_raw == (30500, 1235, P.GRIPPER_CODE_ENABLE, 0)  # 0.001 mm, counts, enable


def test_feedback_and_stall_report_commanded_effort(node_link):
    node, link = node_link
    link.connect()
    link.enable()
    link.send_joints(np.array([0.2, 0.4, -0.4, 0.0, 0.0, 0.0]))
    link.send_gripper(0.0, 1500)  # close on the 40 mm object
    assert wait_until(lambda: node.snapshot().stalled and abs(link.feedback().q[0] - 0.2) < 1e-3, 2.0)
    time.sleep(0.02)
    fb = link.feedback()
    assert fb.effort == 1500
    assert fb.stroke == pytest.approx(0.04, abs=1e-3)
    np.testing.assert_allclose(fb.q, [0.2, 0.4, -0.4, 0, 0, 0], atol=1e-4)
    h = link.health()
    assert h.gripper_stalled and h.gripper_enabled and h.feedback_age < 0.1 and h.malformed_frames == 0


def test_no_node_on_channel_names_what_to_check(no_leaks):
    ch = unique_channel("dead")
    link = PiperLink(ch, "virtual", connect_timeout=0.2)
    with pytest.raises(ConnectionError) as err:
        link.connect()
    msg = str(err.value)
    assert ch in msg and CAN_UP_HINT.format(channel=ch) in msg and "powered" in msg
    assert not link.connected


def test_missing_socketcan_interface_names_ip_link(no_leaks):
    link = PiperLink("trnocan9", "socketcan")
    with pytest.raises(ConnectionError) as err:
        link.connect()
    msg = str(err.value)
    assert "trnocan9" in msg and "ip link set trnocan9 up type can bitrate 1000000" in msg and "wiring" in msg


def _squeeze(node, link, effort: int = 2000) -> float:
    """Connect, enable and close on the node's object at ``effort``; the squeezed opening (m)."""
    link.connect()
    link.enable()
    link.send_gripper(0.0, effort)
    squeezed = 0.04 - effort * node.gripper_compliance
    assert wait_until(lambda: abs(link.feedback().stroke - squeezed) < 1e-4, 2.0)
    return squeezed


def test_commands_refused_when_latched(node_link):
    node, link = node_link
    link.connect()
    link.enable()
    link.send_gripper(0.0, 2000)
    squeezed = 0.04 - 2000 * node.gripper_compliance
    assert wait_until(lambda: abs(link.feedback().stroke - squeezed) < 1e-4, 2.0)  # stalled, feedback caught up
    n = node.snapshot().n_gripper_cmds
    stroke, effort = link.safe_hold("test")
    assert effort == 2000 and stroke == 0.0  # the last command: narrower than measured, effort kept
    with pytest.raises(RuntimeError, match="latched in safe hold"):
        link.send_gripper(0.0, 5000)
    with pytest.raises(RuntimeError, match="latched in safe hold"):
        link.send_joints(np.zeros(6))
    assert wait_until(lambda: node.snapshot().n_gripper_cmds == n + 1, 1.0)
    assert node.snapshot().last_gripper_cmd_raw[1] <= 2000


def test_safe_hold_uses_the_last_good_gripper_frame_not_the_sdk_default(node_link, monkeypatch):
    # The SDK's parsed gripper state can still be its default 0 (= fully closed) when gripper frames
    # stop or arrive malformed early; holding "where it is" must not read that as a measurement.
    from tactilereflex_gym.hardware.piper_link import Feedback

    node, link = node_link
    squeezed = _squeeze(node, link)
    real = link.feedback()
    monkeypatch.setattr(link, "feedback", lambda: Feedback(q=real.q, stroke=0.0, effort=0.0, gripper_status=0,
                                                           ages=real.ages))
    link.stroke_cmd = 0.06  # as if an opening had just been asked for: the hold is the measured opening
    stroke, effort = link.safe_hold("gripper frames malformed")
    assert stroke == pytest.approx(squeezed, abs=2e-4) and effort == 2000


def test_safe_hold_without_any_gripper_knowledge_commands_nothing(node_link):
    node, link = node_link
    link.connect()
    link.enable()
    link._last_data.pop(P.ID_GRIPPER_FEEDBACK)  # never measured (as if no valid frame had arrived) ...
    link.stroke_cmd = None                      # ... and never commanded
    n = node.snapshot().n_gripper_cmds
    stroke, _ = link.safe_hold("test")
    assert np.isnan(stroke)
    time.sleep(0.1)
    assert node.snapshot().n_gripper_cmds == n  # nothing sent: no invented opening to squeeze to


def test_gripper_frames_outside_the_stroke_are_kept_from_sdk_and_hold(node_link):
    node, link = node_link
    squeezed = _squeeze(node, link)
    assert link.health().gripper_implausible_age == float("inf")
    node.inject(gripper_stroke=0.1)
    assert wait_until(lambda: link.health().gripper_implausible_age < 0.05, 1.0)
    h = link.health()
    assert h.gripper_implausible_mm == pytest.approx(100.0)
    assert link.feedback().stroke == pytest.approx(squeezed, abs=1e-4)  # the SDK never parsed 100 mm
    link.stroke_cmd = 0.06  # as if an opening had just been asked for: the hold is the measured opening
    stroke, effort = link.safe_hold("test")
    assert stroke == pytest.approx(squeezed, abs=1e-4) and effort == 2000


def test_safe_hold_never_commands_outside_the_stroke(node_link):
    # a reading inside the plausibility margin (a zero offset) is a position, but the hold sends it
    # clipped to the physical 0-70 mm stroke
    node, link = node_link
    link.connect()
    link.enable()
    for reading, expected in ((0.072, 0.07), (-0.002, 0.0)):
        link.clear_latch()
        node.inject(gripper_stroke=reading)
        assert wait_until(lambda r=reading: link._last_good_stroke() == pytest.approx(r), 1.0)
        assert link.health().gripper_implausible_age == float("inf")  # within the margin: a position
        stroke, _ = link.safe_hold("test")
        assert stroke == expected
        assert wait_until(lambda e=expected: node.snapshot().last_gripper_cmd_raw[0] == round(e * 1e6), 1.0)


@pytest.mark.parametrize("joint", range(1, 7))
def test_arm_status_error_code_decoded_as_piper_sdk_decodes_it(joint):
    import can
    from piper_sdk.piper_msgs.msg_v2.arm_messages import PiperMessage
    from piper_sdk.protocol.protocol_v2.piper_protocol_v2 import C_PiperParserV2

    err = (1 << (P.ERR_CODE_COMM_SHIFT + joint - 1)) | (1 << (P.ERR_CODE_LIMIT_SHIFT + 6 - joint))
    data = P.pack_status(0x01, 0x00, 0x01, 0, err)
    msg = PiperMessage()
    C_PiperParserV2().DecodeMessage(can.Message(arbitration_id=P.ID_ARM_STATUS, data=data), msg)
    sdk = msg.arm_status_msgs.err_status
    sdk_comm = tuple(j for j in range(1, 7) if getattr(sdk, f"communication_status_joint_{j}"))
    sdk_limit = tuple(j for j in range(1, 7) if getattr(sdk, f"joint_{j}_angle_limit"))
    assert P.arm_error_joints(P.unpack_status(data)[6]) == (sdk_limit, sdk_comm) == ((7 - joint,), (joint,))
    # the angle-limit bits are byte 6, the communication bits byte 7 of the frame
    assert data[6] == 1 << (6 - joint) and data[7] == 1 << (joint - 1)


def test_driver_stall_bit_is_piper_sdks_stall_status():
    import can
    from piper_sdk.piper_msgs.msg_v2.arm_messages import PiperMessage
    from piper_sdk.protocol.protocol_v2.piper_protocol_v2 import C_PiperParserV2

    msg = PiperMessage()
    data = P.pack_driver_low((1 << P.BIT_ENABLED) | (1 << P.BIT_DRIVER_STALL))
    C_PiperParserV2().DecodeMessage(can.Message(arbitration_id=P.ID_DRIVER_LOW[0], data=data), msg)
    status = msg.arm_low_spd_feedback_1.foc_status
    assert status.stall_status and status.driver_enable_status and not status.driver_error_status


def test_sdk_internals_of_the_installed_piper_sdk(no_leaks):
    """shutdown_sdk reads piper_sdk's private members: the installed version must still have them."""
    from piper_sdk import C_PiperInterface_V2

    from tactilereflex_gym.hardware.piper_link import (
        ERR_SDK_INTERNALS,
        PIPER_SDK_TESTED,
        installed_sdk_version,
        missing_sdk_internals,
        shutdown_sdk,
    )

    ch = unique_channel("internals")
    sdk = C_PiperInterface_V2(ch, judge_flag=False, can_auto_init=False)
    try:
        assert missing_sdk_internals(sdk) == [], ERR_SDK_INTERNALS.format(
            version=installed_sdk_version(), missing=missing_sdk_internals(sdk), tested=PIPER_SDK_TESTED)
    finally:
        shutdown_sdk(sdk, ch)  # threads never started: still safe, and the singleton is gone
    assert ch not in sdk_singletons()
    assert installed_sdk_version() == PIPER_SDK_TESTED  # a new piper_sdk: re-check shutdown_sdk, then bump


def test_link_refuses_an_sdk_without_the_internals(monkeypatch):
    from tactilereflex_gym.hardware import piper_link

    monkeypatch.setattr(piper_link, "missing_sdk_internals", lambda sdk: ["can_deal_th"])
    ch = unique_channel("old-sdk")
    with pytest.raises(RuntimeError, match="lacks can_deal_th"):
        PiperLink(ch, "virtual").connect()
    assert ch not in sdk_singletons()
