"""The checks of ``tactilereflex doctor``: each one measures one bring-up item and says ok / warn / fail.

Every check returns a :class:`CheckResult` (what was measured, and what to do about it). Texts are
module constants so that tests assert them. The thresholds are stated relative to documented
expected values (:data:`EXPECTED_FEEDBACK_HZ`, the cameras' requested frame rate, the calibration's
``tau``), so a reader can see why a number is a warning.
"""

from __future__ import annotations

import logging
import math
import re
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tactilereflex_gym.hardware import protocol as P
from tactilereflex_gym.hardware.frames import FrameSource
from tactilereflex_gym.hardware.piper_link import CAN_UP_HINT, PiperLink
from tactilereflex_gym.hardware.watchdog import Watchdog, WatchdogConfig
from tactilereflex_gym.reflex.params import PAPER_TABLE_V, RESOLUTION_NOTE, ReflexParams

log = logging.getLogger(__name__)

OK, WARN, FAIL, SKIP = "ok", "warn", "fail", "skip"

# ---------------------------------------------------------------- CAN
EXPECTED_FEEDBACK_HZ = 200.0
"""The Piper reports joint (0x2A5-0x2A7) and gripper (0x2A8) feedback at about 200 Hz."""
RATE_WARN_FRACTION = 0.8
"""A joint/gripper feedback id below 80 % of :data:`EXPECTED_FEEDBACK_HZ` (160 Hz) is a warning:
the bus is loaded or frames are lost; the watchdog's 100 ms staleness limit still holds."""
RATE_FAIL_FRACTION = 0.5
"""Below 50 % (100 Hz) it is a failure: the reflex reads effort and stroke from these frames."""
STATUS_MIN_HZ = 5.0
"""The arm status frame 0x2A1 may come at a lower rate than the joint frames (the simulated node sends it
at 1/10 of them); below this it is a warning, absent a failure (its error bits would go unseen)."""
RATE_IDS = (*P.ID_JOINT_FEEDBACK, P.ID_GRIPPER_FEEDBACK, P.ID_ARM_STATUS)
REQUIRED_BITRATE = 1_000_000

HINT_CAN_UP = "bring it up: `" + CAN_UP_HINT + "`"
HINT_CAN_STATE = ("the controller is {state}: check the CAN-H/CAN-L wiring and the 120 ohm termination, then "
                  "`sudo ip link set {channel} down` and bring it up again: `" + CAN_UP_HINT + "`")
HINT_RATE_MISSING = ("no frames with id(s) {ids}: is the arm powered and its CAN cable seated? Power-cycle the arm; "
                     "frames missing from one id only point at that board (0x2A8: the gripper, see the gripper check)")
HINT_RATE_LOW = ("feedback slower than expected: is another program (a second SDK instance, candump with a filter "
                 "that echoes) on {channel}? Check the bus load (`ip -s -details link show {channel}`)")
HINT_GRIPPER_CONFIG = (
    "an unconfigured gripper sends no feedback and does not move: set its stroke range once with piper_sdk, "
    "`piper.GripperTeachingPendantParamConfig(100, 70, 1)` (piper_sdk demo/V2/V2_piper_set_gripper_param.py; "
    "70 = the 70 mm stroke), and set its zero with the fingers closed: `piper.GripperCtrl(0, 1000, 0x00, 0)`, "
    "wait 1.5 s, `piper.GripperCtrl(0, 1000, 0x00, 0xAE)` (demo/V2/piper_set_gripper_zero.py); "
    "see docs/real_robot.md, Bring-up"
)
MSG_NOT_SOCKETCAN = "not applicable on the {bustype} bus (interface state is read from `ip -details link` on socketcan)"

# ---------------------------------------------------------------- arm
HINT_FIRMWARE_OLD = ("firmware {version} is older than S-V{need}: on it joints 2 and 3 are measured from a zero 2 deg "
                     "away and the flange lands ~10 mm elsewhere; update the arm's firmware (AgileX upgrade tool)")
HINT_FIRMWARE_UNREADABLE = ("the arm did not answer the firmware query (0x4AF) or answered {text!r}; the joint zero "
                            "is correct from S-V{need} on: read the version in the AgileX upgrade tool")
HINT_JOINTS_ZERO = ("all six joints read exactly 0 over the window: the arm sends empty joint frames. Power-cycle the "
                    "arm (power switch, then wait for the status LED) and re-run; if the arm really is at its zero "
                    "pose, move it a little and re-run")
HINT_ESTOP = "the e-stop is pressed (arm status 0x01): release it, then re-run"
HINT_ARM_FAULT = "clear the fault (power-cycle the arm; a joint in its angle limit: move it back by hand-guiding)"
CTRL_MODES = {0x00: "standby", 0x01: "CAN control", 0x02: "teach", 0x03: "Ethernet", 0x04: "Wi-Fi",
              0x05: "remote", 0x06: "linkage teach", 0x07: "offline trajectory"}
JOINT_ZERO_TOL_RAD = 1e-9

# ---------------------------------------------------------------- gripper
GRIPPER_MOVE_M = 0.010
"""The ``--move`` test opens or closes the gripper by 10 mm and back, away from both end stops."""
GRIPPER_FOLLOW_FRACTION = 0.5
"""The reported stroke must cover at least half of the commanded 10 mm within the settle time."""
GRIPPER_SETTLE_S = 2.0
GRIPPER_TEST_EFFORT = 500
"""Effort (0.001 N*m counts) of the test move: enough to move the fingers, little if something is between them."""
MOVE_PROMPT = ("--move: this enables the arm's motors (they hold their position) and moves the gripper by "
               f"{GRIPPER_MOVE_M * 1000:.0f} mm and back. Keep hands and objects clear of the fingers. Continue? [y/N] ")
HINT_GRIPPER_NOT_FOLLOWING = "the reported stroke does not follow the command: " + HINT_GRIPPER_CONFIG
HINT_GRIPPER_MOVE = "re-run with --move (and confirm) to check that the gripper follows a command"

# ---------------------------------------------------------------- cameras
CAMERA_FPS_WARN_FRACTION = 0.8
"""A camera below 80 % of its requested frame rate is a warning (the watchdog's stale limit is 4 periods)."""
CAMERA_FPS_FAIL_FRACTION = 0.5
"""Below 50 % a failure: at half the rate the reflex reacts a frame later than it was calibrated for."""
CAMERA_JITTER_WARN = 0.5
"""Frame interval std above half a period: frames come in bursts (USB bandwidth shared by both cameras?)."""
BRIGHTNESS_WARN = 2.0
"""Mean-grey drift (max - min of the per-frame mean over the window) above 2 grey levels is a warning ..."""
BRIGHTNESS_FAIL = 5.0
"""... above 5 a failure: auto exposure or auto white balance is still on (the proxies difference every
frame against a no-contact reference, so a drifting exposure reads as contact)."""
NOISE_QUANTILE = 98.0
"""No-contact noise: the 98th percentile of |I - I_first| per frame, median over the window (grey levels),
the statistic the calibration sets tau from (``estimate_noise_floor``: tau = P98 of |I - I_ref|)."""
NOISE_FAIL_FACTOR = 1.5
"""Noise above the calibration's tau is a warning (the sensor is noisier than when it was calibrated, more
than 2 % of no-contact pixels pass tau), above 1.5 tau a failure (noise supports survive the opening and read
as contact)."""
HINT_CAMERA_FPS = ("measured {fps:.1f} fps, {want:.0f} requested: use a USB port of its own per camera, a lower "
                   "resolution or MJPG (`v4l2-ctl -d DEV --list-formats-ext`)")
HINT_BRIGHTNESS = ("brightness drifts by {drift:.1f} grey levels with nothing touching the sensor: lock exposure and "
                   "white balance (`v4l2-ctl -d DEV -c auto_exposure=1 -c white_balance_automatic=0`; the control "
                   "names differ between cameras: `v4l2-ctl -d DEV -l`)")
HINT_NOISE = ("no-contact noise {noise:.1f} grey levels against the calibration's tau {tau:.1f}: the contact mask would "
              "fire without contact; recalibrate (`tactilereflex calibrate --real`) or fix the lighting/exposure")
HINT_CAMERA_OPEN = "fix the camera (see docs/real_robot.md, Camera setup): {error}"

# ---------------------------------------------------------------- calibration
HINT_NO_PARAMS = "no --params given: run `tactilereflex calibrate --real --out DIR` and pass --params DIR/params.json"
HINT_PARAMS_LOAD = "cannot load it ({error}): recalibrate with `tactilereflex calibrate --real --out DIR`"
HINT_PARAMS_PRESET = ("these are the paper's Table V thresholds (a preset), measured on other sensors: calibrate yours "
                      "with `tactilereflex calibrate --real --out DIR`")
HINT_PARAMS_RESOLUTION = ("calibrated at {calib} but the cameras run at {used}: pixel thresholds do not carry over; "
                          "recalibrate at this size (`tactilereflex calibrate --real --resolution {used}`) or run the "
                          "cameras at {calib} (--resolution {calib})")
HINT_PARAMS_NO_RESOLUTION = "the file does not say its frame size (notes.{note}); recalibrate with this version"


@dataclass
class CheckResult:
    """One line of the report."""

    name: str
    status: str
    """One of ok, warn, fail, skip."""
    measured: str
    hint: str = ""
    """What to do (empty when nothing is to be done)."""
    data: dict[str, Any] = field(default_factory=dict)

    def line(self) -> str:
        text = f"{self.status:<4}  {self.name:<20} {self.measured}"
        return text + (f"\n      -> {self.hint}" if self.hint else "")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _fmt_ids(ids: Sequence[int]) -> str:
    return ", ".join(f"0x{i:03X}" for i in ids)


# ---------------------------------------------------------------- CAN
def check_can_interface(channel: str, bustype: str, ip_output: Callable[[str], str] | None = None) -> CheckResult:
    """Interface up, at 1 Mbit/s, controller error-active: from ``ip -details link show CH`` (socketcan only)."""
    name = "can.interface"
    if bustype != "socketcan":
        return CheckResult(name, SKIP, MSG_NOT_SOCKETCAN.format(bustype=bustype))
    try:
        text = (ip_output or _ip_details)(channel)
    except (OSError, subprocess.SubprocessError) as exc:
        return CheckResult(name, WARN, f"cannot run `ip -details link show {channel}`: {exc}",
                           "install iproute2 or check the interface by hand")
    return parse_ip_details(channel, text)


def _ip_details(channel: str) -> str:
    out = subprocess.run(["ip", "-details", "link", "show", channel], capture_output=True, text=True, timeout=5)
    if out.returncode != 0:
        raise OSError(out.stderr.strip() or f"exit status {out.returncode}")
    return out.stdout


def parse_ip_details(channel: str, text: str) -> CheckResult:
    """The ``can.interface`` verdict from the text of ``ip -details link show CH``."""
    name = "can.interface"
    flags = re.search(r"<([^>]*)>", text)
    up = flags is not None and "UP" in flags[1].split(",")
    state = re.search(r"can (?:<[^>]*> )?state (\S+)", text)
    bitrate = re.search(r"bitrate (\d+)", text)
    rate = int(bitrate[1]) if bitrate else None
    ctrl = state[1] if state else "unknown"
    measured = f"{channel}: {'UP' if up else 'DOWN'}, bitrate {rate or 'unset'}, controller {ctrl}"
    data = {"up": up, "bitrate": rate, "state": ctrl}
    if not up or rate is None:
        return CheckResult(name, FAIL, measured, HINT_CAN_UP.format(channel=channel), data)
    if rate != REQUIRED_BITRATE:
        return CheckResult(name, FAIL, measured + f" (the Piper needs {REQUIRED_BITRATE})",
                           f"`sudo ip link set {channel} down`, then " + HINT_CAN_UP.format(channel=channel), data)
    if ctrl in ("BUS-OFF", "ERROR-PASSIVE", "STOPPED"):
        return CheckResult(name, FAIL, measured, HINT_CAN_STATE.format(state=ctrl, channel=channel), data)
    if ctrl != "ERROR-ACTIVE":
        return CheckResult(name, WARN, measured, HINT_CAN_STATE.format(state=ctrl, channel=channel), data)
    return CheckResult(name, OK, measured, data=data)


def check_rates(rates: dict[int, float], channel: str) -> CheckResult:
    """Joint and gripper ids against :data:`EXPECTED_FEEDBACK_HZ`, the status id against :data:`STATUS_MIN_HZ`."""
    name = "can.feedback_rates"
    shown = ", ".join(f"0x{arb:03X} {rates.get(arb, 0.0):.0f}" for arb in RATE_IDS)
    measured = f"Hz per id: {shown} (expected ~{EXPECTED_FEEDBACK_HZ:.0f} for 0x2A5-0x2A8)"
    data = {f"0x{arb:03X}": round(rates.get(arb, 0.0), 1) for arb in RATE_IDS}
    missing = [arb for arb in RATE_IDS if rates.get(arb, 0.0) <= 0.0]
    if missing:
        hint = HINT_RATE_MISSING.format(ids=_fmt_ids(missing))
        if P.ID_GRIPPER_FEEDBACK in missing:
            hint += "; " + HINT_GRIPPER_CONFIG
        return CheckResult(name, FAIL, measured, hint, data)
    fast = [rates[arb] for arb in RATE_IDS if arb != P.ID_ARM_STATUS]
    if min(fast) < RATE_FAIL_FRACTION * EXPECTED_FEEDBACK_HZ:
        return CheckResult(name, FAIL, measured, HINT_RATE_LOW.format(channel=channel), data)
    if min(fast) < RATE_WARN_FRACTION * EXPECTED_FEEDBACK_HZ or rates[P.ID_ARM_STATUS] < STATUS_MIN_HZ:
        return CheckResult(name, WARN, measured, HINT_RATE_LOW.format(channel=channel), data)
    return CheckResult(name, OK, measured, data=data)


# ---------------------------------------------------------------- arm
def check_firmware(text: str | None) -> CheckResult:
    """The firmware version against :data:`~tactilereflex_gym.hardware.protocol.FIRMWARE_JOINT_ZERO_MIN`."""
    name = "arm.firmware"
    need = "{}.{}-{}".format(*P.FIRMWARE_JOINT_ZERO_MIN)
    version = P.parse_firmware(text or "")
    if version is None:
        return CheckResult(name, WARN, f"unreadable ({text!r})", HINT_FIRMWARE_UNREADABLE.format(text=text, need=need),
                           {"text": text})
    shown = "S-V{}.{}-{}".format(*version)
    if version < P.FIRMWARE_JOINT_ZERO_MIN:
        return CheckResult(name, FAIL, f"{shown} (need S-V{need} or later)",
                           HINT_FIRMWARE_OLD.format(version=shown, need=need), {"text": text})
    return CheckResult(name, OK, f"{shown} (S-V{need} or later: joint zero as modelled)", data={"text": text})


def check_joints(samples: Sequence[np.ndarray]) -> CheckResult:
    """Joint feedback not exactly zero on all six joints over every sample."""
    name = "arm.joints"
    q = np.asarray(samples, float)
    if q.size == 0:
        return CheckResult(name, FAIL, "no joint feedback", HINT_JOINTS_ZERO)
    last = np.degrees(q[-1])
    measured = "q = [" + ", ".join(f"{v:.1f}" for v in last) + "] deg"
    if np.all(np.abs(q) <= JOINT_ZERO_TOL_RAD):
        return CheckResult(name, FAIL, measured + " (all zero)", HINT_JOINTS_ZERO)
    return CheckResult(name, OK, measured, data={"q_deg": [round(float(v), 3) for v in last]})


def check_arm_status(link: PiperLink) -> CheckResult:
    """Error and status bits of 0x2A1, the drivers and the gripper, decoded as the watchdog decodes them."""
    name = "arm.status"
    health = link.health()
    data = link.last_frame(P.ID_ARM_STATUS)
    ctrl = P.unpack_status(data)[0] if data is not None else None
    enabled = [bool(s & (1 << P.BIT_ENABLED)) for s in health.driver_status]
    measured = (f"arm status 0x{health.arm_status:02X}, error code 0x{health.arm_error_code:04X}, control mode "
                f"{CTRL_MODES.get(ctrl, ctrl)}, motors enabled {sum(enabled)}/6")
    info = {"arm_status": health.arm_status, "err_code": health.arm_error_code, "ctrl_mode": ctrl,
            "motors_enabled": enabled}
    if health.arm_status == 0x01:
        return CheckResult(name, FAIL, measured, HINT_ESTOP, info)
    # the gripper is not commanded yet, so "disabled" is no fault here
    fault = Watchdog(WatchdogConfig(check_enabled=False)).check_link(health, time.monotonic())
    if fault is not None:
        return CheckResult(name, FAIL, measured + f"; {fault.reason}", HINT_ARM_FAULT, info)
    return CheckResult(name, OK, measured, data=info)


# ---------------------------------------------------------------- gripper
def check_gripper_feedback(link: PiperLink) -> CheckResult:
    """Gripper frames present, the opening inside the stroke, no fault bits."""
    name = "gripper.feedback"
    fb = link.feedback()
    status = fb.gripper_status
    measured = f"opening {fb.stroke * 1000:.1f} mm, effort {fb.effort:.0f}, status 0x{status:02X}"
    faults = P.fault_names(status, P.GRIPPER_FAULT_BITS)
    if not math.isfinite(fb.ages.get(P.ID_GRIPPER_FEEDBACK, math.inf)):
        return CheckResult(name, FAIL, "no gripper frames (0x2A8)", HINT_GRIPPER_CONFIG)
    if faults:
        return CheckResult(name, FAIL, measured + f" ({', '.join(faults)})",
                           "power-cycle the arm; a persisting gripper fault needs AgileX support")
    return CheckResult(name, OK, measured, data={"opening_mm": round(fb.stroke * 1000, 2), "effort": fb.effort})


def check_gripper_move(link: PiperLink, settle_s: float = GRIPPER_SETTLE_S) -> CheckResult:
    """Open/close by :data:`GRIPPER_MOVE_M` and back; the reported stroke must follow. Moves the gripper."""
    name = "gripper.move"
    link.enable()
    start = link.feedback().stroke
    # away from the nearer end stop, so that the move is never blocked by the stop itself
    target = start - GRIPPER_MOVE_M if start > 0.035 else start + GRIPPER_MOVE_M
    efforts = []
    reached = start
    deadline = time.monotonic() + settle_s
    while time.monotonic() < deadline:
        link.send_gripper(target, GRIPPER_TEST_EFFORT)
        time.sleep(0.02)
        fb = link.feedback()
        reached, _ = fb.stroke, efforts.append(abs(fb.effort))
        if abs(reached - target) < 0.1 * GRIPPER_MOVE_M:
            break
    moved = abs(reached - start)
    # back to where it was, whatever happened (a not-following gripper simply stays)
    back_deadline = time.monotonic() + settle_s
    while time.monotonic() < back_deadline:
        link.send_gripper(start, GRIPPER_TEST_EFFORT)
        time.sleep(0.02)
        if abs(link.feedback().stroke - start) < 0.1 * GRIPPER_MOVE_M:
            break
    link.send_gripper(start, 0)  # hold the opening with no squeeze
    measured = (f"commanded {start * 1000:.1f} -> {target * 1000:.1f} mm, reported moved {moved * 1000:.1f} mm, "
                f"peak effort {max(efforts, default=0):.0f}")
    data = {"start_mm": start * 1000, "target_mm": target * 1000, "moved_mm": moved * 1000,
            "peak_effort": max(efforts, default=0.0)}
    if moved < GRIPPER_FOLLOW_FRACTION * GRIPPER_MOVE_M:
        return CheckResult(name, FAIL, measured, HINT_GRIPPER_NOT_FOLLOWING, data)
    return CheckResult(name, OK, measured, data=data)


# ---------------------------------------------------------------- cameras
@dataclass
class CameraSample:
    """What one camera delivered over the measurement window."""

    times: np.ndarray
    means: np.ndarray
    noise: float
    """:data:`NOISE_QUANTILE` of |I - I_first| over the window (grey levels)."""


def sample_cameras(cams: Sequence[FrameSource], window_s: float) -> list[CameraSample]:
    """Poll every camera for ``window_s`` (together, so both see the same window) and keep each new
    frame's time, mean grey and :data:`NOISE_QUANTILE` difference to that camera's first frame."""
    n = len(cams)
    times: list[list[float]] = [[] for _ in range(n)]
    means: list[list[float]] = [[] for _ in range(n)]
    diffs: list[list[float]] = [[] for _ in range(n)]
    first: list[np.ndarray | None] = [None] * n
    seq = [-1] * n
    deadline = time.monotonic() + window_s
    while time.monotonic() < deadline:
        for i, cam in enumerate(cams):
            f = cam.latest()
            if f is None or f.seq == seq[i]:
                continue
            seq[i] = f.seq
            img = f.image.astype(np.int16)
            if first[i] is None:
                first[i] = img
            elif img.shape == first[i].shape:
                diffs[i].append(float(np.percentile(np.abs(img - first[i]), NOISE_QUANTILE)))
            times[i].append(f.t)
            means[i].append(float(img.mean()))
        time.sleep(0.002)
    return [CameraSample(np.asarray(times[i]), np.asarray(means[i]),
                         float(np.median(diffs[i])) if diffs[i] else math.nan) for i in range(n)]


def check_camera_rate(name: str, s: CameraSample, want_fps: float) -> CheckResult:
    """Measured frame rate and interval jitter against the requested ``want_fps``."""
    check = f"camera.{name}.rate"
    if len(s.times) < 3:
        return CheckResult(check, FAIL, f"{len(s.times)} frames in the window",
                           HINT_CAMERA_FPS.format(fps=0.0, want=want_fps))
    dt = np.diff(s.times)
    fps = (len(s.times) - 1) / (s.times[-1] - s.times[0])
    jitter = float(np.std(dt))
    measured = f"{fps:.1f} fps (requested {want_fps:.0f}), interval jitter {jitter * 1000:.1f} ms, max gap " \
               f"{dt.max() * 1000:.0f} ms"
    data = {"fps": round(fps, 2), "jitter_ms": round(jitter * 1000, 2), "max_gap_ms": round(dt.max() * 1000, 1)}
    if fps < CAMERA_FPS_FAIL_FRACTION * want_fps:
        return CheckResult(check, FAIL, measured, HINT_CAMERA_FPS.format(fps=fps, want=want_fps), data)
    if fps < CAMERA_FPS_WARN_FRACTION * want_fps or jitter > CAMERA_JITTER_WARN / want_fps:
        return CheckResult(check, WARN, measured, HINT_CAMERA_FPS.format(fps=fps, want=want_fps), data)
    return CheckResult(check, OK, measured, data=data)


def check_camera_brightness(name: str, s: CameraSample) -> CheckResult:
    """Mean grey stable over the window: exposure and white balance locked."""
    check = f"camera.{name}.exposure"
    if len(s.means) < 2:
        return CheckResult(check, FAIL, "too few frames to tell", HINT_BRIGHTNESS.format(drift=math.nan))
    drift = float(s.means.max() - s.means.min())
    measured = f"mean grey {s.means.mean():.1f}, drift {drift:.1f} over {s.times[-1] - s.times[0]:.1f} s"
    data = {"mean": round(float(s.means.mean()), 2), "drift": round(drift, 2)}
    if drift > BRIGHTNESS_FAIL:
        return CheckResult(check, FAIL, measured, HINT_BRIGHTNESS.format(drift=drift), data)
    if drift > BRIGHTNESS_WARN:
        return CheckResult(check, WARN, measured, HINT_BRIGHTNESS.format(drift=drift), data)
    return CheckResult(check, OK, measured, data=data)


def check_camera_noise(name: str, s: CameraSample, tau: float | None) -> CheckResult:
    """No-contact noise against the calibration's contact threshold ``tau`` (grey levels)."""
    check = f"camera.{name}.noise"
    measured = f"no-contact noise p{NOISE_QUANTILE:.0f} |I - I0| = {s.noise:.1f} grey levels"
    if tau is None:
        return CheckResult(check, SKIP, measured + " (no --params: no tau to compare with)")
    measured += f", tau {tau:.1f}"
    data = {"noise": round(s.noise, 2), "tau": tau}
    if not s.noise <= NOISE_FAIL_FACTOR * tau:
        return CheckResult(check, FAIL, measured, HINT_NOISE.format(noise=s.noise, tau=tau), data)
    if s.noise > tau:
        return CheckResult(check, WARN, measured, HINT_NOISE.format(noise=s.noise, tau=tau), data)
    return CheckResult(check, OK, measured, data=data)


# ---------------------------------------------------------------- calibration
def is_preset(params: ReflexParams) -> bool:
    """Whether ``params`` carry one of the paper's Table V threshold sets (a preset, not a calibration)."""
    if str(params.source).startswith("paper Table V"):
        return True
    return any(all(getattr(params, k) == v for k, v in table.items()) for table in PAPER_TABLE_V.values())


def check_params(path: str | Path | None, resolution: tuple[int, int]) -> tuple[CheckResult, ReflexParams | None]:
    """The calibration file: present, loads, not a preset, made at ``resolution`` (width, height)."""
    name = "calibration"
    used = f"{resolution[0]}x{resolution[1]}"
    if path is None:
        return CheckResult(name, WARN, "none given", HINT_NO_PARAMS), None
    try:
        params = ReflexParams.load(path)
    except (OSError, ValueError, TypeError) as exc:
        return CheckResult(name, FAIL, f"{path}", HINT_PARAMS_LOAD.format(error=exc)), None
    res = params.notes.get(RESOLUTION_NOTE)
    calib = f"{res[0]}x{res[1]}" if res else "unknown size"
    measured = f"{path}: tau {params.tau:g}, made at {calib}, source {params.source!r}"
    data = {"path": str(path), "resolution": res, "tau": params.tau}
    if is_preset(params):
        return CheckResult(name, FAIL, measured, HINT_PARAMS_PRESET, data), params
    if not res:
        return CheckResult(name, WARN, measured, HINT_PARAMS_NO_RESOLUTION.format(note=RESOLUTION_NOTE), data), params
    if tuple(res) != tuple(resolution):
        return CheckResult(name, FAIL, measured, HINT_PARAMS_RESOLUTION.format(calib=calib, used=used), data), params
    return CheckResult(name, OK, measured, data=data), params
