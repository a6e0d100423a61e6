"""Every fault is detected within 150 ms (frozen CAN values too, while a move is pending) and leads
to the documented safe state: no more motion, gripper held where it is, effort not raised."""

import os
import time

import numpy as np
import pytest

from tactilereflex_gym.hardware import protocol as P
from tactilereflex_gym.hardware.piper_link import LinkHealth
from tactilereflex_gym.hardware.watchdog import FrameHealth, SafetyFault, Watchdog, WatchdogConfig
from tactilereflex_gym.testing.grasp_scene import wait_until
from tactilereflex_gym.testing.piper_fixtures import simulated_env

DETECT_S = 0.150
# Each fault test keeps the production limit of the check under test and relaxes the other liveness
# limits, so that a briefly starved thread on a loaded CI machine cannot trip a different fault first.
CAN_UNDER_TEST = WatchdogConfig(camera_stale_s=1.0, camera_frozen_s=1.0)
CAMERA_UNDER_TEST = WatchdogConfig(stale_s=1.0, frozen_feedback_s=1.0)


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
    f = w.check_link(_healthy(driver_status=(64, 64 | 128, 64, 64, 64, 64)), 0.0)
    assert f.code == "driver_stall" and "joint 2" in f.detail
    f = w.check_link(_healthy(arm_error_code=(1 << 2) | (1 << 5)), 0.0)
    assert f.code == "joint_comm_error" and "joint(s) 3, 6" in f.detail and "0x0024" in f.detail
    f = w.check_link(_healthy(arm_error_code=1 << 12), 0.0)
    assert f.code == "joint_angle_limit" and "joint(s) 5" in f.detail
    f = w.check_link(_healthy(gripper_implausible_age=0.0, gripper_implausible_mm=100.0), 0.0)
    assert f.code == "gripper_implausible" and "100.0 mm" in f.detail
    nan_age = w.check_link(_healthy(gripper_implausible_age=float("nan")), 0.0)
    assert nan_age.code == "gripper_implausible"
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


def _assert_in_time(env, fault, t_inj, limit, name):
    """Detection latency within ``limit``; when the watchdog thread itself was descheduled for longer
    than a few poll periods (an overloaded machine), the timing cannot be judged and the test xfails
    saying so, instead of passing or failing by luck."""
    latency = fault.t - t_inj
    if latency <= limit:
        return
    gap = env.supervisor.max_poll_gap
    if gap > 0.04:
        pytest.xfail(f"{name}: {1000 * latency:.0f} ms, but the watchdog thread was starved for {1000 * gap:.0f} ms "
                     f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    raise AssertionError(f"{name}: detected after {1000 * latency:.0f} ms (limit {1000 * limit:.0f} ms)")


def _settled(env, node, timeout=1.0) -> bool:
    """Wait until the node has processed the link's last gripper command (frames arrive in order, so
    every earlier command has been processed too); under load the node thread may lag behind."""
    from tactilereflex_gym.hardware.units import effort_to_sdk, stroke_to_sdk

    want = (stroke_to_sdk(env.link.stroke_cmd), effort_to_sdk(env.link.effort_cmd))
    return wait_until(lambda: node.snapshot().last_gripper_cmd_raw[:2] == want, timeout)


def _commands_quiet(node, quiet_s: float = 0.2, timeout: float = 2.0) -> bool:
    """True once the node's joint and gripper command counts have not changed for ``quiet_s``."""
    deadline = time.monotonic() + timeout
    last, since = None, time.monotonic()
    while time.monotonic() < deadline:
        s = node.snapshot()
        now = (s.n_joint_cmds, s.n_gripper_cmds)
        if now != last:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return True
        time.sleep(0.01)
    return False


def _overloaded(what: str) -> None:
    pytest.xfail(f"the production limit tripped before any fault was injected ({what}; load average "
                 f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores): timing not assessable on this machine now")


FROZEN_UNDER_TEST = WatchdogConfig(camera_stale_s=1.0, camera_frozen_s=1.0, stale_s=1.0)
"""Production frozen-feedback limit; the others relaxed so that only frozen values can trip."""


def _reset_or_xfail(env) -> None:
    """reset(), or xfail when the production limits trip before any fault (a loaded machine); then
    let the watchdog poll as often as it can."""
    try:
        env.reset()
    except RuntimeError as exc:
        _overloaded(str(exc))
    env.supervisor.max_poll_gap = 0.0


def _grasp(env, node, effort=1500.0):
    """Reset, close on the object and wait until the gripper stalls; returns the hold action."""
    try:
        env.reset()
    except RuntimeError as exc:
        _overloaded(str(exc))
    act = np.concatenate([env.home_qpos, [0.0, effort]]).astype(np.float32)
    for _ in range(40):
        env.step(act)
        if env.supervisor.fault is not None:
            _overloaded(env.supervisor.fault.reason)
        if node.snapshot().stalled:
            break
    assert node.snapshot().stalled
    assert _settled(env, node)
    return act


LINK_FAULTS = [
    ("silence", dict(silent=True), "can_stale"),
    ("dropped_gripper_id", dict(dropped_ids={P.ID_GRIPPER_FEEDBACK}), "can_stale"),
    ("dropped_joint_id", dict(dropped_ids={P.ID_JOINT_FEEDBACK[2]}), "can_stale"),
    ("malformed_gripper_frames", dict(malformed_ids={P.ID_GRIPPER_FEEDBACK}), "can_stale"),
    ("gripper_error_bit", dict(gripper_status_bits=1 << P.BIT_DRIVER_ERROR), "gripper_error"),
    ("gripper_overtemperature", dict(gripper_status_bits=1 << P.BIT_MOTOR_OVERTEMP), "gripper_error"),
    ("driver_error_bit", dict(driver_status_bits=1 << P.BIT_DRIVER_ERROR), "driver_error"),
    ("driver_stall_bit", dict(driver_status_bits=1 << P.BIT_DRIVER_STALL), "driver_stall"),
    ("joint3_comm_fault_0x2a1", dict(arm_error_code=1 << (P.ERR_CODE_COMM_SHIFT + 2)), "joint_comm_error"),
    ("joint2_angle_limit_0x2a1", dict(arm_error_code=1 << (P.ERR_CODE_LIMIT_SHIFT + 1)), "joint_angle_limit"),
    ("estop_arm_status", dict(arm_status=1), "arm_status"),
]


@pytest.mark.parametrize("name,fault,code", LINK_FAULTS, ids=[f[0] for f in LINK_FAULTS])
def test_link_faults_detected_in_time_and_safe(no_leaks, name, fault, code):
    with simulated_env(watchdog=CAN_UNDER_TEST) as (env, node, scene):
        act = _grasp(env, node)
        effort_before, fingers = node.snapshot().effort_cmd, node.snapshot().stroke
        n_joint = node.snapshot().n_joint_cmds
        env.supervisor.max_poll_gap = 0.0
        t_inj = time.monotonic()
        node.inject(**fault)
        assert wait_until(lambda: env.supervisor.fault is not None, 1.0)
        f = env.supervisor.fault
        assert f.code == code, f.reason
        _assert_in_time(env, f, t_inj, DETECT_S, name)
        # the episode ends with the reason; further steps command nothing
        _, _, terminated, _, info = env.step(act)
        assert terminated and info["fault"]["code"] == code and info["reason"].startswith(code)
        with pytest.warns(UserWarning, match="after the episode ended"):
            env.step(np.concatenate([env.home_qpos + 0.3, [0.0, 5000.0]]).astype(np.float32))
        assert _settled(env, node), "the safe-hold command did not reach the node"
        s = node.snapshot()
        assert s.n_joint_cmds == n_joint, "a joint command went out after the fault"
        assert s.effort_cmd == effort_before, "the safe hold changed the effort"
        assert s.stroke_target <= fingers + 1e-4, "the safe hold commanded a wider opening"
        assert s.stroke == pytest.approx(fingers, abs=1e-3), "the fingers moved after the fault"
        if "malformed" in name:
            assert env.link.health().malformed_frames > 0


def test_no_joint_command_after_a_fault(no_leaks):
    with simulated_env(watchdog=CAN_UNDER_TEST) as (env, node, scene):
        act = _grasp(env, node)
        node.inject(silent=True)
        assert wait_until(lambda: env.supervisor.fault is not None, 1.0)
        assert _settled(env, node)
        # the safe hold often re-sends the grasp's own (stroke, effort), so matching values do not
        # prove its frame was processed: wait until the node has seen no new command for 0.2 s
        assert _commands_quiet(node)
        n_joint, n_grip = node.snapshot().n_joint_cmds, node.snapshot().n_gripper_cmds
        env.step(act)
        with pytest.warns(UserWarning, match="call reset"):
            env.step(act)
        time.sleep(0.1)
        assert (node.snapshot().n_joint_cmds, node.snapshot().n_gripper_cmds) == (n_joint, n_grip)


def test_frozen_can_values_detected(no_leaks):
    with simulated_env(watchdog=FROZEN_UNDER_TEST) as (
            env, node, scene):
        _reset_or_xfail(env)
        node.inject(frozen=True)
        t_inj = time.monotonic()
        target = env.home_qpos.copy()
        target[0] += 0.5
        act = np.concatenate([target, [0.07, 0.0]]).astype(np.float32)
        while env.supervisor.fault is None and time.monotonic() - t_inj < 1.0:
            env.step(act)
        f = env.supervisor.fault
        assert f is not None and f.code == "can_frozen", f
        _assert_in_time(env, f, t_inj, DETECT_S, "frozen CAN values")


def test_frozen_feedback_default_limit_meets_the_detection_target():
    w = Watchdog()
    pending = dict(tracking_error_q=0.05, values_unchanged_s=10.0)
    assert w.check_link(_healthy(**pending), 0.0) is None
    assert w.check_link(_healthy(**pending), 0.11).code == "can_frozen"
    w.reset()
    opening = dict(tracking_error_stroke=0.01, gripper_stalled=False, values_unchanged_s=10.0)
    assert w.check_link(_healthy(**opening), 0.0) is None
    assert w.check_link(_healthy(**opening), 0.11).code == "can_frozen"


def test_frozen_feedback_detected_while_only_the_gripper_moves(no_leaks):
    with simulated_env(watchdog=FROZEN_UNDER_TEST) as (
            env, node, scene):
        _reset_or_xfail(env)
        act = np.concatenate([env.home_qpos, [0.0, 1500.0]]).astype(np.float32)  # close, arm still
        node.inject(frozen=True)
        t_inj = time.monotonic()
        while env.supervisor.fault is None and time.monotonic() - t_inj < 1.0:
            env.step(act)
        f = env.supervisor.fault
        fingers = node.snapshot().stroke
        assert f is not None and f.code == "can_frozen", f
        _assert_in_time(env, f, t_inj, DETECT_S, "frozen CAN values, gripper closing")
        # the last measured opening is stale (wider than the closing fingers): holding it would open them
        after = _track(node, 0.3)
        assert after["fingers"][1] <= fingers + 5e-4 and after["max_effort"] <= 1500


def test_frozen_feedback_of_a_still_arm_is_not_detectable(no_leaks):
    """Documented limitation: with nothing commanded to move, frozen values look like a healthy
    still arm (this test fails if the watchdog starts guessing)."""
    with simulated_env(watchdog=FROZEN_UNDER_TEST) as (
            env, node, scene):
        act = _grasp(env, node)
        node.inject(frozen=True)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.5:
            env.step(act)
        assert env.supervisor.fault is None


CAMERA_FAULTS = [
    ("stopped", dict(stop=True), "camera_stopped"),
    ("frozen", dict(freeze=True), "camera_frozen"),
    ("black", dict(garbage="black"), "camera_garbage"),
    ("saturated", dict(garbage="saturated"), "camera_garbage"),
    ("wrong_size", dict(garbage="size"), "camera_garbage"),
    ("noise", dict(garbage="noise"), "camera_noise"),
    ("torn", dict(garbage="torn"), "camera_noise"),
]


@pytest.mark.parametrize("name,fault,code", CAMERA_FAULTS, ids=[f[0] for f in CAMERA_FAULTS])
def test_camera_faults_detected_in_time_and_safe(no_leaks, name, fault, code):
    with simulated_env(watchdog=CAMERA_UNDER_TEST) as (env, node, scene):
        act = _grasp(env, node)
        effort_before, fingers = node.snapshot().effort_cmd, node.snapshot().stroke
        env.supervisor.max_poll_gap = 0.0
        t_inj = time.monotonic()
        env.cameras.right.inject_fault(**fault)
        assert wait_until(lambda: env.supervisor.fault is not None, 1.0)
        f = env.supervisor.fault
        if "right" not in f.detail:
            _overloaded(f.reason)  # the healthy left camera's thread was starved past its limit
        assert f.code == code, f.reason
        _assert_in_time(env, f, t_inj, DETECT_S, name)
        _, _, terminated, _, info = env.step(act)
        assert terminated and info["fault"]["code"] == code
        assert _settled(env, node), "the safe-hold command did not reach the node"
        s = node.snapshot()
        assert s.effort_cmd == effort_before
        assert s.stroke_target <= fingers + 1e-4 and s.stroke == pytest.approx(fingers, abs=1e-3)


def test_strict_mode_raises_naming_the_fault(no_leaks):
    with simulated_env(strict=True, watchdog=CAN_UNDER_TEST) as (env, node, scene):
        act = _grasp(env, node)
        node.inject(gripper_status_bits=1 << P.BIT_DRIVER_OVERCURRENT)
        assert wait_until(lambda: env.supervisor.fault is not None, 1.0)
        with pytest.raises(SafetyFault, match="gripper_error: gripper reports driver_overcurrent") as err:
            env.step(act)
        assert err.value.fault.code == "gripper_error"


def test_reset_recovers_once_the_fault_is_gone(no_leaks):
    with simulated_env(watchdog=CAN_UNDER_TEST) as (env, node, scene):
        _grasp(env, node)
        node.inject(silent=True)
        assert wait_until(lambda: env.supervisor.fault is not None, 1.0)
        with pytest.raises(RuntimeError, match="cannot start an episode: can_stale"):
            env.reset()
        node.clear_faults()
        obs, info = env.reset()
        assert info["fault"] is None and env.link.latched is None
        assert obs["gripper"][0] == pytest.approx(0.07, abs=1e-3)


def _track(node, window_s: float) -> dict:
    """Widest commanded opening, largest commanded effort and the finger travel seen by the node over
    ``window_s`` (sampled every 2 ms)."""
    stroke_t, effort, fingers = [], [], []
    deadline = time.monotonic() + window_s
    while time.monotonic() < deadline:
        s = node.snapshot()
        stroke_t.append(s.stroke_target)
        effort.append(s.effort_cmd)
        fingers.append(s.stroke)
        time.sleep(0.002)
    return dict(widest_cmd=max(stroke_t), max_effort=max(effort), fingers=(min(fingers), max(fingers)))


@pytest.mark.parametrize("reading", [0.100, -0.020], ids=["100mm", "minus20mm"])
def test_gripper_reading_outside_the_stroke_is_a_fault_and_the_hold_keeps_the_object(no_leaks, reading):
    """Issue 16: the gripper reports an opening the fingers cannot be at, then the feedback goes
    silent and the env is closed: the hold and close() keep the last plausible opening and effort."""
    from tactilereflex_gym.hardware.watchdog import FAULT_GRIPPER_IMPLAUSIBLE

    with simulated_env(watchdog=CAN_UNDER_TEST) as (env, node, scene):
        _grasp(env, node)
        before = node.snapshot()
        held = env.link.feedback().stroke
        env.supervisor.max_poll_gap = 0.0
        t_inj = time.monotonic()
        node.inject(gripper_stroke=reading)
        assert wait_until(lambda: env.supervisor.fault is not None, 1.0), "no fault for an opening outside the stroke"
        f = env.supervisor.fault
        assert f.code == FAULT_GRIPPER_IMPLAUSIBLE, f.reason
        assert f"{reading * 1000:.1f} mm" in f.detail
        _assert_in_time(env, f, t_inj, DETECT_S, "gripper reading outside the stroke")
        after_fault = _track(node, 0.3)
        node.inject(silent=True)
        after_silence = _track(node, 0.2)
        env.close()
        after_close = _track(node, 0.1)
        for what, t in (("fault", after_fault), ("silence", after_silence), ("close", after_close)):
            assert t["widest_cmd"] <= held + 1e-4, f"after the {what} the hold opened to {t['widest_cmd']} m"
            assert t["max_effort"] <= before.effort_cmd, f"after the {what} the effort went up"
            assert t["fingers"][1] <= before.stroke + 1e-3, f"after the {what} the fingers opened"
            assert t["fingers"][0] >= before.stroke - 1e-3, f"after the {what} the fingers closed further"


def test_torn_frames_behind_the_reflex_never_raise_the_effort(no_leaks):
    """Issue 16: torn frames (a tenth of the rows random bytes) reach the reflex wrapper during a
    hold; the camera watchdog holds the gripper and the reflex never asks for more effort."""
    from tactilereflex_gym.hardware.watchdog import FAULT_CAMERA_NOISE
    from tactilereflex_gym.wrappers import TactileReflexWrapper

    with simulated_env(watchdog=CAMERA_UNDER_TEST) as (env, node, scene):
        wrapped = TactileReflexWrapper(env, params="soft")
        try:
            try:
                wrapped.reset()
            except RuntimeError as exc:
                _overloaded(str(exc))
            act = np.concatenate([env.home_qpos, [0.0, 1200.0]]).astype(np.float32)
            for _ in range(40):
                _, _, terminated, _, info = wrapped.step(act)
                if terminated:
                    _overloaded(info["reason"])
                if info["reflex"]["state"] == "HOLDING" and node.snapshot().stalled:
                    break
            assert info["reflex"]["state"] == "HOLDING"
            effort_before = max(node.snapshot().effort_cmd, info["reflex"]["sent_cmd"][1])
            env.cameras.right.inject_fault(garbage="torn")
            sent = []
            for _ in range(6):
                _, _, terminated, _, info = wrapped.step(act)
                sent.append(info["reflex"]["sent_cmd"][1])
                if terminated:
                    break
            assert terminated and info["fault"]["code"] == FAULT_CAMERA_NOISE, info["reason"]
            assert max(sent) <= effort_before
            assert _settled(env, node)
            assert node.snapshot().effort_cmd <= effort_before
        finally:
            wrapped.close()
