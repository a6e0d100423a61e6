"""``tactilereflex doctor``: the bring-up checks a Piper owner runs before the first grasp.

:func:`run_doctor` connects to the arm, measures the CAN feedback, reads the firmware, decodes the
status bits, checks the gripper (moving it only with ``move=True`` *and* a confirmation), opens both
tactile cameras and measures them, and checks the calibration file; one
:class:`~tactilereflex_gym.apps.doctor_checks.CheckResult` per item. :func:`simulated_doctor_rig`
gives the same checks a simulated Piper and synthetic cameras (``tactilereflex doctor --dry-run``).
"""

from __future__ import annotations

import json
import logging
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tactilereflex_gym.apps.doctor_checks import (
    FAIL,
    GRIPPER_SETTLE_S,
    HINT_CAMERA_OPEN,
    HINT_GRIPPER_CONFIG,
    HINT_GRIPPER_MOVE,
    MOVE_PROMPT,
    SKIP,
    CheckResult,
    check_arm_status,
    check_camera_brightness,
    check_camera_noise,
    check_camera_rate,
    check_can_interface,
    check_firmware,
    check_gripper_feedback,
    check_gripper_move,
    check_joints,
    check_params,
    check_rates,
    sample_cameras,
)
from tactilereflex_gym.hardware import protocol as P
from tactilereflex_gym.hardware.cameras import CameraSettings, make_frame_source
from tactilereflex_gym.hardware.piper_link import NoFeedbackError, PiperLink

log = logging.getLogger(__name__)

MSG_NO_LINK = "not checked: no CAN link"
MSG_MOVE_DECLINED = "not moved: the confirmation was declined"
MSG_SUMMARY = "doctor: {ok} ok, {warn} warn, {fail} fail, {skip} skipped"


@dataclass
class DoctorReport:
    """All check results of one run."""

    checks: list[CheckResult] = field(default_factory=list)

    @property
    def failed(self) -> bool:
        return any(c.status == FAIL for c in self.checks)

    def counts(self) -> dict[str, int]:
        out = {"ok": 0, "warn": 0, "fail": 0, "skip": 0}
        for c in self.checks:
            out[c.status] += 1
        return out

    def get(self, name: str) -> CheckResult:
        """The result named ``name`` (KeyError when that check did not run)."""
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(name)

    def to_dict(self) -> dict[str, Any]:
        return {"ok": not self.failed, "counts": self.counts(), "checks": [c.to_dict() for c in self.checks]}

    def write_json(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=2, default=str) + "\n")
        return path


def run_doctor(
    channel: str = "can0",
    bustype: str = "socketcan",
    cameras: Sequence[Any] = (0, 1),
    resolution: tuple[int, int] = (640, 480),
    params: str | Path | None = None,
    move: bool = False,
    confirm: Callable[[str], bool] | None = None,
    can_window_s: float = 1.0,
    camera_window_s: float = 2.0,
    camera_fps: float | None = None,
    connect_timeout: float = 1.0,
    gripper_settle_s: float = GRIPPER_SETTLE_S,
    ip_output: Callable[[str], str] | None = None,
    say: Callable[[str], None] = print,
) -> DoctorReport:
    """Run every check and print one line each through ``say``.

    ``resolution`` is (width, height) of the tactile frames; ``cameras`` are specs for
    :func:`~tactilereflex_gym.hardware.cameras.make_frame_source` (or frame sources). The gripper
    is moved only when ``move`` is true and ``confirm(MOVE_PROMPT)`` returns True.
    """
    report = DoctorReport()

    def add(result: CheckResult) -> None:
        report.checks.append(result)
        say(result.line())

    add(check_can_interface(channel, bustype, ip_output))
    _arm_checks(add, channel, bustype, connect_timeout, can_window_s, move, confirm, gripper_settle_s)
    calib, loaded = check_params(params, resolution)
    tau = loaded.tau if loaded is not None else None
    settings = CameraSettings()
    want_fps = float(camera_fps or settings.fps or 30.0)
    _camera_checks(add, cameras, resolution, settings, want_fps, camera_window_s, tau)
    add(calib)
    c = report.counts()
    say(MSG_SUMMARY.format(**c))
    return report


def _arm_checks(add: Callable[[CheckResult], None], channel: str, bustype: str, connect_timeout: float,
                window_s: float, move: bool, confirm: Callable[[str], bool] | None, settle_s: float) -> None:
    link = PiperLink(channel, bustype=bustype, connect_timeout=connect_timeout)
    try:
        link.connect()
    except NoFeedbackError as exc:
        hint = str(exc)
        if P.ID_GRIPPER_FEEDBACK in exc.missing:
            hint += " " + HINT_GRIPPER_CONFIG
        add(CheckResult("can.link", FAIL, f"connected on {channel}, but missing feedback ids "
                        f"{', '.join(f'0x{i:03X}' for i in exc.missing)}", hint))
        _skip_arm(add)
        return
    except (ConnectionError, RuntimeError, OSError) as exc:
        add(CheckResult("can.link", FAIL, f"cannot connect on {channel} ({bustype})", str(exc)))
        _skip_arm(add)
        return
    try:
        add(CheckResult("can.link", "ok", f"connected on {channel} ({bustype}), joint and gripper feedback arrive"))
        samples = []
        t_end = time.monotonic() + window_s
        before = link.frame_counts()
        t0 = time.monotonic()
        # sample the joints while the rate window runs (one window for both)
        while time.monotonic() < t_end:
            samples.append(link.feedback().q)
            time.sleep(0.05)
        after, dt = link.frame_counts(), time.monotonic() - t0
        rates = {arb: (after.get(arb, 0) - before.get(arb, 0)) / dt for arb in after}
        add(check_rates(rates, channel))
        add(check_firmware(link.firmware_version()))
        add(check_joints(samples))
        add(check_arm_status(link))
        grip = check_gripper_feedback(link)
        add(grip)
        if not move:
            add(CheckResult("gripper.move", SKIP, "not moved (no --move)", HINT_GRIPPER_MOVE))
        elif grip.status == FAIL:
            add(CheckResult("gripper.move", SKIP, "not moved: the gripper feedback check failed"))
        elif confirm is None or not confirm(MOVE_PROMPT):
            add(CheckResult("gripper.move", SKIP, MSG_MOVE_DECLINED, HINT_GRIPPER_MOVE))
        else:
            try:
                add(check_gripper_move(link, settle_s))
            except RuntimeError as exc:  # enable() refused: e-stop, power
                add(CheckResult("gripper.move", FAIL, "could not enable the arm", str(exc)))
    finally:
        link.disconnect()


def _skip_arm(add: Callable[[CheckResult], None]) -> None:
    for name in ("can.feedback_rates", "arm.firmware", "arm.joints", "arm.status", "gripper.feedback",
                 "gripper.move"):
        add(CheckResult(name, SKIP, MSG_NO_LINK))


def _camera_checks(add: Callable[[CheckResult], None], specs: Sequence[Any], resolution: tuple[int, int],
                   settings: CameraSettings, want_fps: float, window_s: float, tau: float | None) -> None:
    w, h = resolution
    opened: list[tuple[str, Any]] = []
    try:
        for name, spec in zip(("left", "right"), specs, strict=True):
            try:
                cam = make_frame_source(spec, name, shape=(h, w), settings=settings)
                cam.start()
            except (RuntimeError, ValueError, OSError) as exc:
                add(CheckResult(f"camera.{name}.open", FAIL, f"{spec!r} at {w}x{h}: not opened",
                                HINT_CAMERA_OPEN.format(error=exc)))
                continue
            opened.append((name, cam))
            add(CheckResult(f"camera.{name}.open", "ok", f"{cam.spec!r} at {w}x{h}"))
        samples = sample_cameras([cam for _, cam in opened], window_s)
    finally:
        for _, cam in opened:
            cam.stop()
    for (name, _), sample in zip(opened, samples, strict=True):
        add(check_camera_rate(name, sample, want_fps))
        add(check_camera_brightness(name, sample))
        add(check_camera_noise(name, sample, tau))


# ---------------------------------------------------------------- simulated rig (dry run, tests)
@dataclass
class SimulatedRig:
    """A simulated Piper node on a fresh virtual channel and two synthetic tactile cameras."""

    channel: str
    node: Any
    cameras: tuple[Any, Any]
    resolution: tuple[int, int]


@contextmanager
def simulated_doctor_rig(resolution: tuple[int, int] = (160, 120), fps: float = 30.0, seed: int = 0,
                         node_kwargs: dict | None = None) -> Iterator[SimulatedRig]:
    """The dry run's simulated Piper and synthetic cameras at ``resolution`` (width, height); node stopped after."""
    from tactilereflex_gym.contract import PIPER_HOME_QPOS
    from tactilereflex_gym.hardware.frames import RenderedSource
    from tactilereflex_gym.testing.grasp_scene import SyntheticGraspScene
    from tactilereflex_gym.testing.sim_node import SimulatedPiperNode

    channel = f"tactilereflex-doctor-{uuid.uuid4().hex[:8]}"
    kwargs = {"initial_q": np.asarray(PIPER_HOME_QPOS), **(node_kwargs or {})}
    node = SimulatedPiperNode(channel, **kwargs).start()
    try:
        w, h = resolution
        scene = SyntheticGraspScene(node, shape=(h, w), seed=seed)
        cams = (RenderedSource("left", scene.render_left, fps=fps), RenderedSource("right", scene.render_right, fps=fps))
        yield SimulatedRig(channel, node, cams, resolution)
    finally:
        node.stop()
