"""The simulated Piper node on its own (raw python-can frames, no SDK): modes, rate limits, e-stop."""

import time

import can
import numpy as np
import pytest

from tactilereflex_gym.hardware import protocol as P
from tactilereflex_gym.testing.grasp_scene import wait_until
from tactilereflex_gym.testing.piper_fixtures import leaked_threads, live_threads, unique_channel
from tactilereflex_gym.testing.sim_node import SimulatedPiperNode


@pytest.fixture
def node_bus():
    before = live_threads()
    ch = unique_channel("node")
    node = SimulatedPiperNode(ch, joint_speed=1.0, gripper_speed=0.1).start()
    bus = can.Bus(interface="virtual", channel=ch)
    yield node, bus
    bus.shutdown()
    node.stop()
    assert leaked_threads(before) == []


def send(bus, arb, data):
    bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))


def test_feedback_rate_and_layout(node_bus):
    node, bus = node_bus
    t0, n = time.monotonic(), 0
    while time.monotonic() - t0 < 0.5:
        msg = bus.recv(timeout=0.1)
        if msg is not None and msg.arbitration_id == P.ID_GRIPPER_FEEDBACK:
            n += 1
            stroke, effort, status = P.unpack_gripper_feedback(msg.data)
    assert 60 <= n <= 110  # ~200 Hz
    assert (stroke, effort) == (70_000, 0) and not status & (1 << P.BIT_ENABLED)


def test_joint_commands_need_enable_and_can_mode(node_bus):
    node, bus = node_bus
    send(bus, P.ID_JOINT_CTRL[0], P.pack_pair(30_000, 0))
    time.sleep(0.05)
    assert node.snapshot().q_target[0] == 0.0 and node.snapshot().n_joint_cmds == 1
    send(bus, P.ID_MOTOR_ENABLE, bytes([7, 0x02, 0, 0, 0, 0, 0, 0]))
    send(bus, P.ID_MOTION_CTRL_2, bytes([0x01, 0x01, 30, 0, 0, 0, 0, 0]))
    send(bus, P.ID_JOINT_CTRL[0], P.pack_pair(30_000, 0))  # joint 1 to 30 deg
    t0 = time.monotonic()
    assert wait_until(lambda: abs(node.snapshot().q[0] - np.radians(30)) < 1e-3, 2.0)
    # rate limited at joint_speed = 1 rad/s: 0.52 rad takes about half a second
    assert time.monotonic() - t0 == pytest.approx(np.radians(30), abs=0.15)
    send(bus, P.ID_MOTION_CTRL_1, bytes([0x01, 0, 0, 0, 0, 0, 0, 0]))  # e-stop
    send(bus, P.ID_JOINT_CTRL[0], P.pack_pair(0, 0))
    time.sleep(0.1)
    s = node.snapshot()
    assert s.estop and abs(s.q[0] - np.radians(30)) < 1e-3


def test_gripper_stalls_on_object_with_commanded_effort(node_bus):
    node, bus = node_bus
    node.set_object_width(0.03)
    send(bus, P.ID_GRIPPER_CTRL, P.pack_gripper_ctrl(0, 2500, P.GRIPPER_CODE_ENABLE))
    squeezed = 0.03 - 2500 * node.gripper_compliance  # the object gives a little under the effort
    assert wait_until(lambda: abs(node.snapshot().stroke - squeezed) < 1e-5, 2.0)
    s = node.snapshot()
    assert s.stalled and s.effort == 2500
    node.set_object_width(None)  # the object is gone: the fingers close fully, effort drops
    assert wait_until(lambda: node.snapshot().stroke < 1e-4 and node.snapshot().effort == 0, 2.0)
