"""Every fault is detected within 150 ms (frozen CAN values: within frozen_feedback_s + 50 ms) and
leads to the documented safe state: no more motion, gripper held where it is, effort not raised."""

import time

import numpy as np
import pytest

from tactilereflex_gym.hardware import protocol as P
from tactilereflex_gym.hardware.grasp_scene import wait_until
from tactilereflex_gym.hardware.piper_link import LinkHealth
from tactilereflex_gym.hardware.testing import leaked_threads, live_threads, sdk_singletons, simulated_env
from tactilereflex_gym.hardware.watchdog import FrameHealth, SafetyFault, Watchdog, WatchdogConfig

DETECT_S = 0.150


@pytest.fixture
def no_leaks():
    before = live_threads()
    yield
    assert leaked_threads(before) == []
    assert sdk_singletons() == []


def _healthy(**kw) -> LinkHealth:
    base = dict(now=0.0, feedback_age=0.004, missing_ids=(), values_unchanged_s=0.0, tracking_error_q=0.0,
                tracking_error_stroke=0.0, gripper_stalled=False, gripper_status=1 << P.BIT_ENABLED,
                driver_status=(1 << P.BIT_ENABLED,) * 6, arm_status=0, gripper_enabled=True, malformed_frames=0)
    base.update(kw)
    return LinkHealth(**base)


def test_watchdog_logic_fails_closed_on_nan():
    w = Watchdog()
    assert w.check_link(_healthy(), 0.0) is None
    assert w.check_link(_healthy(feedback_age=float("nan")), 0.0).code == "can_stale"
    assert w.check_link(_healthy(feedback_age=0.101), 0.0).code == "can_stale"
    assert w.check_link(_healthy(gripper_status=(1 << 6) | (1 << 5)), 0.0).code == "gripper_error"
    f = w.check_link(_healthy(driver_status=(64, 64, 64 | 4, 64, 64, 64)), 0.0)
    assert f.code == "driver_error" and "joint 3" in f.detail and "overcurrent" in f.detail
    assert w.check_link(_healthy(arm_status=1), 0.0).code == "arm_status"
    assert w.check_link(_healthy(gripper_enabled=False), 0.0).code == "gripper_disabled"
    nan_frame = FrameHealth("left", float("nan"), 0.0, None)
    assert w.check_frames([nan_frame], 0.0).code == "camera_stopped"
    assert w.check_frames([FrameHealth("left", 0.01, 0.0, "all black")], 0.0).code == "camera_garbage"
    assert w.check_frames([FrameHealth("left", 0.01, 0.2, None)], 0.0).code == "camera_frozen"


def test_frozen_needs_a_pending_move_for_the_whole_window():
    w = Watchdog(WatchdogConfig(frozen_feedback_s=0.25))
    pending = dict(tracking_error_q=0.5, values_unchanged_s=10.0)
    assert w.check_link(_healthy(**pending), 100.0) is None  # the move was just commanded
    assert w.check_link(_healthy(**pending), 100.2) is None
    assert w.check_link(_healthy(**pending), 100.3).code == "can_frozen"
    # a stalled gripper is not frozen: it pushes on the object with the commanded effort
    w.reset()
    stalled = dict(tracking_error_stroke=0.03, gripper_stalled=True, values_unchanged_s=10.0)
    assert w.check_link(_healthy(**stalled), 0.0) is None and w.check_link(_healthy(**stalled), 1.0) is None


def _grasp(env, node, effort=1500.0):
    """Reset, close on the object and wait until the gripper stalls; returns the hold action."""
    env.reset()
    act = np.concatenate([env.home_qpos, [0.0, effort]]).astype(np.float32)
    for _ in range(40):
        env.step(act)
        if node.snapshot().stalled:
            break
    assert node.snapshot().stalled
    return act


LINK_FAULTS = [
    ("silence", dict(silent=True), "can_stale"),
    ("dropped_gripper_id", dict(dropped_ids={P.ID_GRIPPER_FEEDBACK}), "can_stale"),
    ("dropped_joint_id", dict(dropped_ids={P.ID_JOINT_FEEDBACK[2]}), "can_stale"),
    ("malformed_gripper_frames", dict(malformed_ids={P.ID_GRIPPER_FEEDBACK}), "can_stale"),
    ("gripper_error_bit", dict(gripper_status_bits=1 << P.BIT_DRIVER_ERROR), "gripper_error"),
    ("gripper_overtemperature", dict(gripper_status_bits=1 << P.BIT_MOTOR_OVERTEMP), "gripper_error"),
    ("driver_error_bit", dict(driver_status_bits=1 << P.BIT_DRIVER_ERROR), "driver_error"),
]


@pytest.mark.parametrize("name,fault,code", LINK_FAULTS, ids=[f[0] for f in LINK_FAULTS])
def test_link_faults_detected_in_time_and_safe(no_leaks, name, fault, code):
    with simulated_env() as (env, node, scene):
        act = _grasp(env, node)
        effort_before = node.snapshot().effort_cmd
        n_joint = node.snapshot().n_joint_cmds
        t_inj = time.monotonic()
        node.inject(**fault)
        assert wait_until(lambda: env.supervisor.fault is not None, 1.0)
        f = env.supervisor.fault
        assert f.code == code, f.reason
        assert f.t - t_inj <= DETECT_S, f"{name}: detected after {1000 * (f.t - t_inj):.0f} ms"
        # the episode ends with the reason; further steps command nothing
        _, _, terminated, _, info = env.step(act)
        assert terminated and info["fault"]["code"] == code and info["reason"].startswith(code)
        with pytest.warns(UserWarning, match="after the episode ended"):
            env.step(np.concatenate([env.home_qpos + 0.3, [0.0, 5000.0]]).astype(np.float32))
        time.sleep(0.03)
        s = node.snapshot()
        assert s.n_joint_cmds == n_joint, "a joint command went out after the fault"
        assert s.effort_cmd <= effort_before, "the safe hold raised the effort"
        assert s.stroke_target == pytest.approx(s.stroke, abs=2e-3), "the gripper was not held where it is"
        if "malformed" in name:
            assert env.link.health().malformed_frames > 0


def test_no_joint_command_after_a_fault(no_leaks):
    with simulated_env() as (env, node, scene):
        act = _grasp(env, node)
        node.inject(silent=True)
        assert wait_until(lambda: env.supervisor.fault is not None, 1.0)
        n_joint, n_grip = node.snapshot().n_joint_cmds, node.snapshot().n_gripper_cmds
        env.step(act)
        with pytest.warns(UserWarning, match="call reset"):
            env.step(act)
        time.sleep(0.03)
        assert (node.snapshot().n_joint_cmds, node.snapshot().n_gripper_cmds) == (n_joint, n_grip)


def test_frozen_can_values_detected(no_leaks):
    with simulated_env() as (env, node, scene):
        env.reset()
        limit = env.watchdog_config.frozen_feedback_s
        node.inject(frozen=True)
        t_inj = time.monotonic()
        target = env.home_qpos.copy()
        target[0] += 0.5
        act = np.concatenate([target, [0.07, 0.0]]).astype(np.float32)
        while env.supervisor.fault is None and time.monotonic() - t_inj < 1.0:
            env.step(act)
        f = env.supervisor.fault
        assert f is not None and f.code == "can_frozen", f
        assert f.t - t_inj <= limit + env.period + 0.05


CAMERA_FAULTS = [
    ("stopped", dict(stop=True), "camera_stopped"),
    ("frozen", dict(freeze=True), "camera_frozen"),
    ("black", dict(garbage="black"), "camera_garbage"),
    ("saturated", dict(garbage="saturated"), "camera_garbage"),
    ("wrong_size", dict(garbage="size"), "camera_garbage"),
]


@pytest.mark.parametrize("name,fault,code", CAMERA_FAULTS, ids=[f[0] for f in CAMERA_FAULTS])
def test_camera_faults_detected_in_time_and_safe(no_leaks, name, fault, code):
    with simulated_env() as (env, node, scene):
        act = _grasp(env, node)
        effort_before = node.snapshot().effort_cmd
        t_inj = time.monotonic()
        env.cameras.right.inject_fault(**fault)
        assert wait_until(lambda: env.supervisor.fault is not None, 1.0)
        f = env.supervisor.fault
        assert f.code == code and "right" in f.detail, f.reason
        assert f.t - t_inj <= DETECT_S, f"{name}: detected after {1000 * (f.t - t_inj):.0f} ms"
        _, _, terminated, _, info = env.step(act)
        assert terminated and info["fault"]["code"] == code
        time.sleep(0.03)
        s = node.snapshot()
        assert s.effort_cmd <= effort_before
        assert s.stroke_target == pytest.approx(s.stroke, abs=2e-3)


def test_strict_mode_raises_naming_the_fault(no_leaks):
    with simulated_env(strict=True) as (env, node, scene):
        act = _grasp(env, node)
        node.inject(gripper_status_bits=1 << P.BIT_DRIVER_OVERCURRENT)
        assert wait_until(lambda: env.supervisor.fault is not None, 1.0)
        with pytest.raises(SafetyFault, match="gripper_error: gripper reports driver_overcurrent") as err:
            env.step(act)
        assert err.value.fault.code == "gripper_error"


def test_reset_recovers_once_the_fault_is_gone(no_leaks):
    with simulated_env() as (env, node, scene):
        _grasp(env, node)
        node.inject(silent=True)
        assert wait_until(lambda: env.supervisor.fault is not None, 1.0)
        with pytest.raises(RuntimeError, match="cannot start an episode: can_stale"):
            env.reset()
        node.clear_faults()
        obs, info = env.reset()
        assert info["fault"] is None and env.link.latched is None
        assert obs["gripper"][0] == pytest.approx(0.07, abs=1e-3)
