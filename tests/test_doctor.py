"""`tactilereflex doctor`: passes on the simulated Piper, and fails with an actionable line for each
injected bring-up fault (missing feedback ids, all-zero joints, old/unknown firmware, a gripper that
does not follow, a slow camera, drifting brightness, a calibration of another resolution)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tactilereflex_gym.apps import doctor_checks as C
from tactilereflex_gym.apps.doctor import MSG_MOVE_DECLINED, MSG_NO_LINK, run_doctor, simulated_doctor_rig
from tactilereflex_gym.apps.dry_run import dry_run_params_path
from tactilereflex_gym.cli import SUBCOMMANDS, build_parser, main
from tactilereflex_gym.hardware import protocol as P
from tactilereflex_gym.hardware.frames import RenderedSource
from tactilereflex_gym.reflex.params import RESOLUTION_NOTE, ReflexParams

RES = (160, 120)
FAST = {"can_window_s": 0.3, "camera_window_s": 0.6}
GOOD = ReflexParams().replace(source="mine", theta_s=0.31, notes={RESOLUTION_NOTE: list(RES)})


def _noise_cam(name: str, fps: float = 30.0, drift: float = 0.0, seed: int = 0) -> RenderedSource:
    """A synthetic no-contact sensor: grey 100 + small noise, its mean moving by ``drift`` grey levels/s."""
    rng = np.random.default_rng(seed)
    t0 = []

    def render(t: float) -> np.ndarray:
        t0.append(t)
        base = 100.0 + drift * (t - t0[0])
        return np.clip(base + rng.normal(0, 1.0, (RES[1], RES[0])), 0, 255).astype(np.uint8)

    return RenderedSource(name, render, fps=fps)


def _doctor(rig, cameras=None, **kw):
    lines = []
    kw = {**FAST, **kw}
    report = run_doctor(rig.channel, "virtual", cameras or rig.cameras, RES, say=lines.append, **kw)
    return report, "\n".join(lines)


# ---------------------------------------------------------------- the whole run on the simulated Piper
def test_doctor_passes_on_the_simulated_piper(no_leaks, tmp_path):
    with simulated_doctor_rig(RES) as rig:
        report, text = _doctor(rig, params=dry_run_params_path(), move=True, confirm=lambda prompt: True)
    assert not report.failed, text
    for name in ("can.link", "can.feedback_rates", "arm.firmware", "arm.joints", "arm.status", "gripper.feedback",
                 "gripper.move", "camera.left.open", "camera.right.rate", "camera.left.exposure",
                 "camera.right.noise", "calibration"):
        assert report.get(name).status == C.OK, report.get(name).line()
    assert report.get("can.interface").status == C.SKIP
    assert C.MSG_NOT_SOCKETCAN.format(bustype="virtual") in text
    out = report.write_json(tmp_path / "r.json")
    data = json.loads(out.read_text())
    assert data["ok"] is True and {c["name"] for c in data["checks"]} >= {"arm.firmware", "calibration"}
    rates = report.get("can.feedback_rates").data
    assert rates["0x2A5"] > C.RATE_WARN_FRACTION * C.EXPECTED_FEEDBACK_HZ


def test_gripper_is_not_moved_without_move_and_confirmation(no_leaks):
    prompts = []
    with simulated_doctor_rig(RES) as rig:
        report, _ = _doctor(rig, move=False, confirm=lambda p: prompts.append(p) or True)
        assert report.get("gripper.move").status == C.SKIP and prompts == []
        report, _ = _doctor(rig, move=True, confirm=lambda p: prompts.append(p) or False)
        assert report.get("gripper.move").measured == MSG_MOVE_DECLINED
        assert prompts == [C.MOVE_PROMPT]
        snap = rig.node.snapshot()
    assert snap.n_gripper_cmds == 0 and snap.n_joint_cmds == 0 and not snap.arm_enabled


# ---------------------------------------------------------------- CAN faults
def test_missing_status_id_fails_the_rate_check(no_leaks):
    with simulated_doctor_rig(RES) as rig:
        rig.node.inject(dropped_ids={P.ID_ARM_STATUS})
        report, _ = _doctor(rig)
    r = report.get("can.feedback_rates")
    assert r.status == C.FAIL and r.hint == C.HINT_RATE_MISSING.format(ids="0x2A1")
    assert report.failed


def test_missing_gripper_feedback_fails_the_link_with_the_gripper_configuration(no_leaks):
    with simulated_doctor_rig(RES) as rig:
        rig.node.inject(dropped_ids={P.ID_GRIPPER_FEEDBACK})
        report, _ = _doctor(rig)
    r = report.get("can.link")
    assert r.status == C.FAIL and "0x2A8" in r.measured and C.HINT_GRIPPER_CONFIG in r.hint
    assert report.get("arm.firmware").measured == MSG_NO_LINK


def test_rate_thresholds_are_relative_to_the_expected_rate():
    ok = {arb: C.EXPECTED_FEEDBACK_HZ for arb in C.RATE_IDS} | {P.ID_ARM_STATUS: 20.0}
    assert C.check_rates(ok, "can0").status == C.OK
    slow = ok | {P.ID_JOINT_FEEDBACK[1]: 0.7 * C.EXPECTED_FEEDBACK_HZ}
    assert C.check_rates(slow, "can0").status == C.WARN
    slower = ok | {P.ID_JOINT_FEEDBACK[1]: 0.4 * C.EXPECTED_FEEDBACK_HZ}
    r = C.check_rates(slower, "can0")
    assert r.status == C.FAIL and r.hint == C.HINT_RATE_LOW.format(channel="can0")
    r = C.check_rates(ok | {P.ID_GRIPPER_FEEDBACK: 0.0}, "can0")
    assert r.status == C.FAIL and C.HINT_GRIPPER_CONFIG in r.hint


IP_UP = """3: can0: <NOARP,UP,LOWER_UP,ECHO> mtu 16 qdisc pfifo_fast state UP mode DEFAULT group default qlen 10
    link/can  promiscuity 0 minmtu 0 maxmtu 0
    can state ERROR-ACTIVE (berr-counter tx 0 rx 0) restart-ms 0
          bitrate 1000000 sample-point 0.750"""


def test_can_interface_state_from_ip_details():
    assert C.check_can_interface("can0", "socketcan", lambda ch: IP_UP).status == C.OK
    down = IP_UP.replace("NOARP,UP,LOWER_UP,ECHO", "NOARP,ECHO").replace("          bitrate 1000000 sample-point 0.750", "")
    r = C.check_can_interface("can0", "socketcan", lambda ch: down)
    assert r.status == C.FAIL and C.CAN_UP_HINT.format(channel="can0") in r.hint
    r = C.parse_ip_details("can0", IP_UP.replace("1000000", "500000"))
    assert r.status == C.FAIL and "1000000" in r.measured
    r = C.parse_ip_details("can0", IP_UP.replace("ERROR-ACTIVE", "BUS-OFF"))
    assert r.status == C.FAIL and r.hint == C.HINT_CAN_STATE.format(state="BUS-OFF", channel="can0")
    assert C.check_can_interface("vcan", "virtual").status == C.SKIP


# ---------------------------------------------------------------- arm faults
@pytest.mark.parametrize("text, status, hint", [
    ("S-V1.6-3", C.OK, ""),
    ("S-V1.7-4", C.OK, ""),
    ("S-V1.5-2", C.FAIL, C.HINT_FIRMWARE_OLD.format(version="S-V1.5-2", need="1.6-3")),
    ("garbled", C.WARN, C.HINT_FIRMWARE_UNREADABLE.format(text="garbled", need="1.6-3")),
    (None, C.WARN, C.HINT_FIRMWARE_UNREADABLE.format(text=None, need="1.6-3")),
])
def test_firmware_check(text, status, hint):
    r = C.check_firmware(text)
    assert (r.status, r.hint) == (status, hint)


@pytest.mark.parametrize("firmware, status", [("S-V1.5-2", C.FAIL), ("V?", C.WARN)])
def test_old_and_unknown_firmware_on_the_simulated_piper(firmware, status, no_leaks):
    with simulated_doctor_rig(RES, node_kwargs={"firmware": firmware}) as rig:
        report, _ = _doctor(rig)
    assert report.get("arm.firmware").status == status
    assert report.failed == (status == C.FAIL)


def test_all_zero_joints_fail(no_leaks):
    with simulated_doctor_rig(RES, node_kwargs={"initial_q": np.zeros(6)}) as rig:
        report, _ = _doctor(rig)
    r = report.get("arm.joints")
    assert r.status == C.FAIL and r.hint == C.HINT_JOINTS_ZERO


@pytest.mark.parametrize("fault, hint, code", [
    ({"arm_status": 0x01}, C.HINT_ESTOP, "e-stop"),
    ({"arm_error_code": 1 << (P.ERR_CODE_COMM_SHIFT + 2)}, C.HINT_ARM_FAULT, "joint_comm_error"),
    ({"driver_status_bits": 1 << P.BIT_DRIVER_OVERTEMP}, C.HINT_ARM_FAULT, "driver_error"),
])
def test_estop_and_error_bits_fail(fault, hint, code, no_leaks):
    with simulated_doctor_rig(RES) as rig:
        rig.node.inject(**fault)
        report, _ = _doctor(rig)
    r = report.get("arm.status")
    assert r.status == C.FAIL and r.hint == hint
    assert code in r.measured or code in r.hint


# ---------------------------------------------------------------- gripper
def test_gripper_that_does_not_follow_fails_with_the_configuration_command(no_leaks):
    with simulated_doctor_rig(RES) as rig:
        rig.node.inject(gripper_stroke=0.05)  # the reading stays put whatever the command
        report, _ = _doctor(rig, move=True, confirm=lambda p: True, gripper_settle_s=0.5)
    r = report.get("gripper.move")
    assert r.status == C.FAIL and r.hint == C.HINT_GRIPPER_NOT_FOLLOWING
    assert "GripperTeachingPendantParamConfig(100, 70, 1)" in r.hint and "GripperCtrl(0, 1000, 0x00, 0xAE)" in r.hint


def test_gripper_fault_bits_fail_the_feedback_check(no_leaks):
    with simulated_doctor_rig(RES) as rig:
        rig.node.inject(gripper_status_bits=1 << P.BIT_DRIVER_ERROR)
        report, _ = _doctor(rig, move=True, confirm=lambda p: True)
    assert report.get("gripper.feedback").status == C.FAIL
    assert report.get("gripper.move").status == C.SKIP  # never moves a faulty gripper


# ---------------------------------------------------------------- cameras
def test_slow_camera_fails_the_rate_check(no_leaks):
    with simulated_doctor_rig(RES) as rig:
        cams = (_noise_cam("left", fps=10.0), _noise_cam("right", seed=1))
        report, _ = _doctor(rig, cameras=cams)
    r = report.get("camera.left.rate")
    assert r.status == C.FAIL and r.hint.startswith("measured ")
    assert report.get("camera.right.rate").status == C.OK


def test_drifting_brightness_fails_the_exposure_check(no_leaks):
    with simulated_doctor_rig(RES) as rig:
        cams = (_noise_cam("left"), _noise_cam("right", drift=20.0, seed=1))
        report, _ = _doctor(rig, cameras=cams)
    assert report.get("camera.left.exposure").status == C.OK
    r = report.get("camera.right.exposure")
    assert r.status == C.FAIL and r.hint == C.HINT_BRIGHTNESS.format(drift=r.data["drift"])


def test_camera_of_another_size_fails_to_open(no_leaks):
    with simulated_doctor_rig((80, 60)) as rig:  # renders 80x60, the doctor asks for 160x120
        report, _ = _doctor(rig)
    r = report.get("camera.left.open")
    assert r.status == C.FAIL and "80x60" in r.hint


def test_noise_against_tau():
    s = C.CameraSample(np.arange(3.0), np.full(3, 100.0), noise=4.0)
    assert C.check_camera_noise("left", s, tau=6.0).status == C.OK
    assert C.check_camera_noise("left", s, tau=3.0).status == C.WARN
    r = C.check_camera_noise("left", s, tau=2.0)
    assert r.status == C.FAIL and r.hint == C.HINT_NOISE.format(noise=4.0, tau=2.0)
    assert C.check_camera_noise("left", s, tau=None).status == C.SKIP


# ---------------------------------------------------------------- calibration file
def test_calibration_file_checks(tmp_path):
    assert C.check_params(None, RES)[0].hint == C.HINT_NO_PARAMS
    r, _ = C.check_params(tmp_path / "missing.json", RES)
    assert r.status == C.FAIL
    good = GOOD.save(tmp_path / "good.json")
    assert C.check_params(good, RES)[0].status == C.OK
    r, _ = C.check_params(good, (640, 480))
    assert r.status == C.FAIL and r.hint == C.HINT_PARAMS_RESOLUTION.format(calib="160x120", used="640x480")
    preset = ReflexParams.preset("soft").save(tmp_path / "preset.json")
    assert C.check_params(preset, (640, 480))[0].hint == C.HINT_PARAMS_PRESET
    renamed = ReflexParams.preset("hard").replace(source="mine").save(tmp_path / "renamed.json")
    assert C.check_params(renamed, (640, 480))[0].hint == C.HINT_PARAMS_PRESET  # the values give it away
    unsized = GOOD.replace(notes={}).save(tmp_path / "unsized.json")
    assert C.check_params(unsized, RES)[0].status == C.WARN


# ---------------------------------------------------------------- command line
def test_cli_shares_the_real_robot_options_and_exits_non_zero_on_a_fail(tmp_path, capsys, no_leaks):
    assert "doctor" in SUBCOMMANDS
    args = build_parser().parse_args(["doctor", "--can-channel", "can1", "--cameras", "2", "3",
                                      "--resolution", "320x240", "--move", "--yes", "--json", "r.json"])
    assert (args.can_channel, args.cameras, args.resolution, args.move, args.yes) == ("can1", ["2", "3"], (320, 240),
                                                                                       True, True)
    other = GOOD.replace(notes={RESOLUTION_NOTE: [640, 480]}).save(tmp_path / "p.json")
    out = tmp_path / "report.json"
    rc = main(["doctor", "--dry-run", "--params", str(other), "--json", str(out), "--can-window", "0.3",
               "--camera-window", "0.5"])
    assert rc == 1
    assert "fail  calibration" in capsys.readouterr().out
    assert json.loads(out.read_text())["ok"] is False


@pytest.mark.slow
def test_cli_dry_run_passes_with_move(capsys, no_leaks):
    assert main(["doctor", "--dry-run", "--move", "--yes"]) == 0
    out = capsys.readouterr().out
    assert "ok    gripper.move" in out and "0 fail" in out
