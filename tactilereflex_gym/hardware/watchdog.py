"""Fail-safe watchdog: stale, frozen, implausible or faulty CAN feedback and dead, frozen, garbage or
noisy tactile cameras.

:class:`Watchdog` is the pure decision (health snapshot -> first fault or None); every comparison is
written so that NaN counts as a fault. :class:`SafetySupervisor` runs it in a background thread at
``poll_hz`` so that a fault is caught within its limit + ``1/poll_hz`` even while the control loop
sleeps, and immediately puts the link into safe hold (no more motion, the gripper never opened
wider, effort not raised).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from tactilereflex_gym.hardware import protocol as P

log = logging.getLogger(__name__)

ERR_SAFETY_FAULT = "safety fault on the real robot: {reason}. The gripper holds its position; see info['fault']."

# Fault codes (Fault.code, info["fault"]["code"])
FAULT_CAN_STALE = "can_stale"
FAULT_CAN_FROZEN = "can_frozen"
FAULT_GRIPPER_IMPLAUSIBLE = "gripper_implausible"
FAULT_GRIPPER_ERROR = "gripper_error"
FAULT_DRIVER_ERROR = "driver_error"
FAULT_DRIVER_STALL = "driver_stall"
FAULT_JOINT_COMM = "joint_comm_error"
FAULT_JOINT_LIMIT = "joint_angle_limit"
FAULT_ARM_STATUS = "arm_status"
FAULT_GRIPPER_DISABLED = "gripper_disabled"
FAULT_CAMERA_STOPPED = "camera_stopped"
FAULT_CAMERA_FROZEN = "camera_frozen"
FAULT_CAMERA_GARBAGE = "camera_garbage"
FAULT_CAMERA_NOISE = "camera_noise"
FAULT_LINK_ERROR = "link_error"
FAULT_INVALID_ACTION = "invalid_action"


@dataclass(frozen=True)
class WatchdogConfig:
    """Limits of the watchdog (seconds, grey levels). With these defaults every fault of the campaign
    ``benchmarks/bench_real_faults.py`` is detected within 150 ms on the simulated Piper (its table
    is in docs/real_robot.md); a still arm with frozen feedback is not detectable."""

    stale_s: float = 0.100
    """Joint/gripper feedback older than this is a dead link."""
    frozen_feedback_s: float = 0.100
    """Feedback whose content has not changed for this long while a move is pending is frozen. A
    moving arm or gripper changes its 200 Hz feedback every frame; raise this if your arm takes
    longer than this to start moving after a command. A still arm with frozen values cannot be told
    apart from a healthy still arm: nothing is pending then, and nothing is detected."""
    frozen_q_tol: float = 0.02
    """A move is pending while a commanded joint is farther than this (rad) from its measured angle."""
    frozen_stroke_tol: float = 0.002
    """... or the gripper farther than this (m) from its commanded opening without stalling on an object."""
    camera_stale_s: float = 0.120
    """No new tactile frame for this long: the camera stopped (4 frame periods at 30 fps)."""
    camera_frozen_s: float = 0.090
    """Byte-identical tactile frames arriving for this long: the camera froze (real sensors always
    show noise, so two identical frames never happen on a live one)."""
    black_max: int = 16
    """A frame whose brightest pixel is below this is all black."""
    saturated_min: int = 240
    """A frame whose darkest pixel is above this is saturated."""
    poll_hz: float = 200.0
    check_enabled: bool = True
    """Treat a gripper that reports itself disabled as a fault (after enable)."""


@dataclass(frozen=True)
class Fault:
    code: str
    """Machine-readable kind, one of the ``FAULT_*`` constants of this module."""
    detail: str
    t: float
    """Monotonic time of detection."""

    @property
    def reason(self) -> str:
        return f"{self.code}: {self.detail}"

    def to_dict(self) -> dict:
        return {"code": self.code, "detail": self.detail, "reason": self.reason}


class SafetyFault(RuntimeError):
    """Raised by the real env in strict mode; ``.fault`` says what went wrong."""

    def __init__(self, fault: Fault) -> None:
        super().__init__(ERR_SAFETY_FAULT.format(reason=fault.reason))
        self.fault = fault


@dataclass(frozen=True)
class FrameHealth:
    """Health of one tactile frame stream at one instant."""

    name: str
    age: float
    """Seconds since the last frame arrived (inf before the first)."""
    unchanged_s: float
    """Seconds between the last content change and the newest (identical) frame."""
    garbage: str | None
    """Why a recent frame is unusable (wrong size, all black, saturated), or None."""
    noise: str | None = None
    """Why a recent frame is noise or torn (:mod:`tactilereflex_gym.reflex.frame_noise`), or None."""


def _over(value: float, limit: float) -> bool:
    """True when ``value`` exceeds ``limit`` or is NaN (fail closed)."""
    return not (value <= limit)


class Watchdog:
    """Decides whether the robot may keep moving."""

    def __init__(self, config: WatchdogConfig | None = None) -> None:
        self.config = config or WatchdogConfig()
        self._pending_since: float | None = None

    def reset(self) -> None:
        self._pending_since = None

    def check_link(self, h, now: float) -> Fault | None:
        c = self.config
        # one reading outside the stroke is a fault (an encoder or bus that reports where the fingers
        # cannot be); it stays reported for stale_s so that no poll misses it
        if not (h.gripper_implausible_age > c.stale_s):
            return Fault(FAULT_GRIPPER_IMPLAUSIBLE, f"gripper reports an opening of {h.gripper_implausible_mm:.1f} mm, "
                         f"outside its {P.GRIPPER_STROKE_MAX / 1000:.0f} mm stroke (+-{P.GRIPPER_STROKE_MARGIN / 1000:.0f}"
                         " mm); check the gripper's encoder and its CAN wiring", now)
        if _over(h.feedback_age, c.stale_s):
            missing = ", ".join(hex(i) for i in h.missing_ids) or "none"
            return Fault(FAULT_CAN_STALE, f"joint/gripper feedback {h.feedback_age:.3f} s old (limit {c.stale_s:.3f} s, "
                         f"never seen: {missing}); check the CAN cable and the arm's power", now)
        bits = P.fault_names(h.gripper_status, P.GRIPPER_FAULT_BITS)
        if bits:
            return Fault(FAULT_GRIPPER_ERROR, f"gripper reports {', '.join(bits)} (status 0x{h.gripper_status:02x})", now)
        for i, status in enumerate(h.driver_status, start=1):
            bits = P.fault_names(status, P.DRIVER_FAULT_BITS)
            if bits:
                return Fault(FAULT_DRIVER_ERROR, f"joint {i} driver reports {', '.join(bits)} (0x{status:02x})", now)
            if status & (1 << P.BIT_DRIVER_STALL):
                return Fault(FAULT_DRIVER_STALL, f"joint {i} driver reports stall protection (0x{status:02x}): the "
                             "joint is blocked; check for a collision or an overload", now)
        limit, comm = P.arm_error_joints(h.arm_error_code)
        if comm:
            return Fault(FAULT_JOINT_COMM, f"arm status reports a communication fault of joint(s) "
                         f"{', '.join(map(str, comm))} (0x2A1 error code 0x{h.arm_error_code:04x}); check the "
                         "arm's internal CAN wiring", now)
        if limit:
            return Fault(FAULT_JOINT_LIMIT, f"arm status reports the angle limit exceeded on joint(s) "
                         f"{', '.join(map(str, limit))} (0x2A1 error code 0x{h.arm_error_code:04x})", now)
        if h.arm_status != 0:
            return Fault(FAULT_ARM_STATUS, f"arm status code 0x{h.arm_status:02x} (1 = e-stop, 5 = joint "
                         "communication error, 7 = collision; see piper_sdk GetArmStatus)", now)
        if c.check_enabled and not h.gripper_enabled:
            return Fault(FAULT_GRIPPER_DISABLED, "gripper driver reports disabled while commanded", now)
        pending = _over(h.tracking_error_q, c.frozen_q_tol) or (
            _over(h.tracking_error_stroke, c.frozen_stroke_tol) and not h.gripper_stalled
        )
        if not pending:
            self._pending_since = None
        elif self._pending_since is None:
            self._pending_since = now
        # frozen = a move has been pending AND the feedback has not changed, both for frozen_feedback_s
        pending_s = 0.0 if self._pending_since is None else now - self._pending_since
        if pending and _over(pending_s, c.frozen_feedback_s) and _over(h.values_unchanged_s, c.frozen_feedback_s):
            return Fault(FAULT_CAN_FROZEN, f"feedback unchanged for {h.values_unchanged_s:.3f} s while a move is "
                         f"pending (joint error {h.tracking_error_q:.3f} rad, stroke error "
                         f"{h.tracking_error_stroke * 1000:.1f} mm)", now)
        return None

    def check_frames(self, frames: Sequence[FrameHealth], now: float) -> Fault | None:
        c = self.config
        for f in frames:
            if f.garbage is not None:
                return Fault(FAULT_CAMERA_GARBAGE, f"{f.name} tactile camera: {f.garbage}", now)
            if f.noise is not None:
                return Fault(FAULT_CAMERA_NOISE, f"{f.name} tactile camera: {f.noise}", now)
            if _over(f.age, c.camera_stale_s):
                return Fault(FAULT_CAMERA_STOPPED, f"{f.name} tactile camera: no frame for {f.age:.3f} s "
                             f"(limit {c.camera_stale_s:.3f} s); check its USB cable", now)
            if _over(f.unchanged_s, c.camera_frozen_s):
                return Fault(FAULT_CAMERA_FROZEN, f"{f.name} tactile camera: identical frames for "
                             f"{f.unchanged_s:.3f} s (limit {c.camera_frozen_s:.3f} s)", now)
        return None


class SafetySupervisor:
    """Background thread: polls link and cameras, latches the first fault and puts the link in safe hold."""

    def __init__(
        self,
        link,
        frame_health: Callable[[], Sequence[FrameHealth]],
        config: WatchdogConfig | None = None,
        on_fault: Callable[[Fault], None] | None = None,
    ) -> None:
        self.link = link
        self.frame_health = frame_health
        self.watchdog = Watchdog(config)
        self.on_fault = on_fault
        self._fault: Fault | None = None
        self._lock = threading.Lock()
        self._check_lock = threading.Lock()  # the poll thread and the control loop both call check_now
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.max_poll_gap = 0.0

    @property
    def fault(self) -> Fault | None:
        return self._fault

    def start(self) -> None:
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="tactilereflex-watchdog", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None

    def reset(self) -> None:
        """Forget the latched fault (the caller re-checks health before moving again)."""
        with self._lock:
            self._fault = None
        self.watchdog.reset()
        self.max_poll_gap = 0.0

    def check_now(self) -> Fault | None:
        """Evaluate once in the calling thread (also used by the poll loop)."""
        with self._check_lock:
            now = time.monotonic()
            try:
                fault = self.watchdog.check_link(self.link.health(), now)
                if fault is None:
                    fault = self.watchdog.check_frames(self.frame_health(), now)
            except Exception as exc:  # noqa: BLE001 - anything unexpected is a fault, never a pass
                fault = Fault(FAULT_LINK_ERROR, f"{type(exc).__name__}: {exc}", now)
        if fault is not None:
            self.trip(fault)
        return self._fault

    def trip(self, fault: Fault) -> None:
        """Latch ``fault`` (first one wins) and command the safe hold."""
        with self._lock:
            first = self._fault is None
            if first:
                # hold first, publish after: whoever sees the fault must find the link latched and
                # the hold command sent (not the policy's last command still standing)
                try:
                    self.link.safe_hold(fault.reason)
                except Exception:  # noqa: BLE001
                    log.exception("safe hold failed")
                self._fault = fault
        if first:
            log.error("watchdog: %s", fault.reason)
            if self.on_fault is not None:
                self.on_fault(fault)

    def _run(self) -> None:
        period = 1.0 / self.watchdog.config.poll_hz
        last = time.monotonic()
        while not self._stop.wait(period):
            now = time.monotonic()
            self.max_poll_gap = max(self.max_poll_gap, now - last)
            last = now
            if self._fault is None:
                self.check_now()


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)
