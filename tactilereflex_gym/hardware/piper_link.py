"""The Piper behind one small class: ``piper_sdk`` V2 on python-can, with liveness on a monotonic clock.

:class:`PiperLink` is the only code that talks to the SDK. Tests may replace it by any object with
the same methods. Facts about piper_sdk 0.6.2 that shape it:

* the SDK keeps one singleton per channel name; :meth:`PiperLink.disconnect` removes it;
* ``DisconnectPort`` leaves the monitor and FPS threads running and, on a quiet bus, the read thread
  blocked in ``recv()``; the link stops and joins all three (:func:`shutdown_sdk`, the one function
  that touches the SDK's private members);
* ``isOk()`` is useless on virtual buses, so liveness is the age of the last well-formed joint and
  gripper feedback frame, stamped with ``time.monotonic()`` by a tap on the SDK's receive callback;
* the SDK raises on float or out-of-range effort and silently drops out-of-range feedback, so all
  values go through :mod:`tactilereflex_gym.hardware.units`;
* a gripper frame whose opening lies outside the physical stroke (``protocol.stroke_plausible``) is
  dropped like a malformed one and reported in :class:`LinkHealth`: the safe hold must never send
  an opening the fingers cannot be at (100 mm would open a holding gripper, -20 mm close it fully).
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
import warnings
from dataclasses import dataclass, field

import can
import numpy as np

from tactilereflex_gym.hardware import protocol as P
from tactilereflex_gym.hardware.units import (
    effort_to_sdk,
    joint_from_sdk,
    joint_to_sdk,
    stroke_from_sdk,
    stroke_to_sdk,
)

log = logging.getLogger(__name__)

CAN_UP_HINT = "sudo ip link set {channel} up type can bitrate 1000000"
ERR_CAN_OPEN = (
    "cannot open CAN channel {channel!r} (bus type {bustype!r}): {reason}. Check the USB-CAN adapter and "
    "its wiring to the arm, then bring the interface up: `" + CAN_UP_HINT + "` (see docs/real_robot.md)."
)
ERR_NO_FEEDBACK = (
    "no feedback from the Piper on CAN channel {channel!r} within {timeout:.1f} s (missing frame ids: "
    "{missing}). Is the arm powered and its CAN cable connected? Is the bus up (`" + CAN_UP_HINT + "`)?"
)
ERR_NOT_ENABLED = (
    "the Piper on {channel!r} did not report enabled motors within {timeout:.1f} s (arm enabled: {arm}, "
    "gripper enabled: {gripper}); check the e-stop button and the arm's power supply."
)
ERR_NOT_CONNECTED = "PiperLink on {channel!r} is not connected: call connect() first"
ERR_LATCHED = "PiperLink on {channel!r} is latched in safe hold ({reason}); motion commands are refused"
ERR_HOME_TIMEOUT = "the Piper did not reach home within {timeout:.1f} s (max joint error {err:.3f} rad)"

# python-can 4.x warns about the SDK's `bustype=`; the SDK is pinned, so the warning is noise here.
_BUSTYPE_WARNING = ".*bustype.*"


class NoFeedbackError(ConnectionError):
    """:meth:`PiperLink.connect` saw no feedback on some of the liveness ids (``.missing``)."""

    def __init__(self, message: str, missing: tuple[int, ...]) -> None:
        super().__init__(message)
        self.missing = tuple(missing)


@dataclass
class LinkHealth:
    """What the watchdog needs from the link at one instant (monotonic seconds)."""

    now: float
    feedback_age: float
    """Age of the oldest of the joint and gripper feedback ids (inf when one was never seen)."""
    missing_ids: tuple[int, ...]
    values_unchanged_s: float
    """Time since the joint/gripper feedback content last changed."""
    tracking_error_q: float
    """Max |commanded - measured| joint angle (rad); 0 before any command."""
    tracking_error_stroke: float
    gripper_stalled: bool
    gripper_status: int
    driver_status: tuple[int, ...]
    arm_status: int
    gripper_enabled: bool
    malformed_frames: int
    gripper_implausible_age: float = math.inf
    """Seconds since the last gripper frame whose opening was outside the stroke (inf: never)."""
    gripper_implausible_mm: float = math.nan
    """That frame's opening (mm)."""
    arm_error_code: int = 0
    """Error code of the arm status frame 0x2A1 (bytes 6-7; see ``protocol.arm_error_joints``)."""


@dataclass
class Feedback:
    q: np.ndarray
    stroke: float
    effort: float
    gripper_status: int
    ages: dict[int, float] = field(default_factory=dict)


class PiperLink:
    """Connect, enable, command and read an AgileX Piper through ``piper_sdk`` (V2 interface)."""

    def __init__(
        self,
        channel: str = "can0",
        bustype: str = "socketcan",
        connect_timeout: float = 1.0,
        speed_percent: int = 30,
        judge_flag: bool | None = None,
    ) -> None:
        """``bustype`` is python-can's interface name (``socketcan`` on hardware, ``virtual`` in tests)."""
        self.channel = channel
        self.bustype = bustype
        self.connect_timeout = float(connect_timeout)
        self.speed_percent = int(speed_percent)
        self.judge_flag = (bustype == "socketcan") if judge_flag is None else judge_flag
        self._sdk = None
        self._sdk_callback = None
        self._cmd_lock = threading.RLock()
        self._last_seen: dict[int, float] = {}
        self._last_data: dict[int, bytes] = {}
        self._last_change = time.monotonic()
        self._malformed = 0
        self._counts: dict[int, int] = {}
        self._implausible_t = -math.inf
        self._implausible_counts = 0
        self._latched: str | None = None
        self.q_cmd: np.ndarray | None = None
        self.stroke_cmd: float | None = None
        self.effort_cmd: float = 0.0

    # ------------------------------------------------------------------ lifecycle
    @property
    def connected(self) -> bool:
        return self._sdk is not None

    def connect(self) -> None:
        """Open the bus, start the SDK threads and wait for joint and gripper feedback."""
        if self._sdk is not None:
            return
        from piper_sdk import C_PiperInterface_V2

        log.info("connecting to Piper on %s (%s)", self.channel, self.bustype)
        sdk = C_PiperInterface_V2(self.channel, judge_flag=False, can_auto_init=False)
        missing = missing_sdk_internals(sdk)
        if missing:  # before any thread starts: without these members disconnect() would leak them
            with contextlib.suppress(Exception):  # best effort: forget the singleton
                shutdown_sdk(sdk, self.channel)
            raise RuntimeError(ERR_SDK_INTERNALS.format(version=installed_sdk_version(), missing=", ".join(missing),
                                                        tested=PIPER_SDK_TESTED))
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=_BUSTYPE_WARNING, category=DeprecationWarning)
                sdk.CreateCanBus(self.channel, bustype=self.bustype, judge_flag=self.judge_flag)
        except Exception as exc:  # noqa: BLE001 - the SDK wraps everything in ConnectionError
            shutdown_sdk(sdk, self.channel)
            raise ConnectionError(
                ERR_CAN_OPEN.format(channel=self.channel, bustype=self.bustype,
                                    reason=str(exc.__cause__ or exc.__context__ or exc).rstrip("."))
            ) from exc
        wrapper = sdk.GetCanBus()
        if wrapper is None or getattr(wrapper, "recv_bus", None) is None or getattr(wrapper, "send_bus", None) is None:
            # C_STD_CAN.Init swallows can.CanError and leaves bus=None; ConnectPort would then spin
            shutdown_sdk(sdk, self.channel)
            raise ConnectionError(
                ERR_CAN_OPEN.format(channel=self.channel, bustype=self.bustype, reason="python-can could not open it")
            )
        self._sdk_callback = wrapper.callback_function
        wrapper.callback_function = self._on_frame
        self._sdk = sdk
        self._last_seen.clear()
        sdk.ConnectPort(piper_init=False)
        deadline = time.monotonic() + self.connect_timeout
        while time.monotonic() < deadline and self._missing_ids():
            time.sleep(0.01)
        missing = self._missing_ids()
        if missing:
            self.disconnect()
            raise NoFeedbackError(
                ERR_NO_FEEDBACK.format(
                    channel=self.channel, timeout=self.connect_timeout, missing=[hex(i) for i in missing]
                ),
                missing,
            )
        log.info("Piper on %s answers", self.channel)

    def firmware_version(self, timeout: float = 0.5) -> str | None:
        """The firmware text the arm answers a version query with (e.g. ``"S-V1.6-3"``), or None when
        it does not answer within ``timeout`` s (piper_sdk's query and parser, CAN id 0x4AF)."""
        sdk = self._require()
        sdk.SearchPiperFirmwareVersion()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            version = sdk.GetPiperFirmwareVersion()
            if isinstance(version, str):
                return version
            time.sleep(0.01)
        return None

    def enable(self, timeout: float = 2.0) -> None:
        """Enable all motors and the gripper, select CAN control in joint (MOVE J) mode."""
        sdk = self._require()
        # connect() saw a gripper frame, but the SDK may not have parsed it yet (its default is 0 =
        # closed): the opening comes from the link's own copy of that frame
        opening = self._last_good_stroke()
        opening = _in_stroke(self.feedback().stroke if opening is None else opening)
        log.info("enabling Piper on %s", self.channel)
        deadline = time.monotonic() + timeout
        while True:
            with self._cmd_lock:
                sdk.EnableArm(7)
                sdk.ModeCtrl(0x01, 0x01, self.speed_percent, 0x00)
                # hold the current opening with zero effort: enabling must not squeeze anything
                sdk.GripperCtrl(stroke_to_sdk(opening), 0, P.GRIPPER_CODE_ENABLE, 0)
            time.sleep(0.03)
            arm_ok, grip_ok = self._enabled_bits()
            if arm_ok and grip_ok:
                break
            if time.monotonic() > deadline:
                raise RuntimeError(
                    ERR_NOT_ENABLED.format(channel=self.channel, timeout=timeout, arm=arm_ok, gripper=grip_ok)
                )
        self.q_cmd = self.feedback().q.copy()
        self.stroke_cmd, self.effort_cmd = opening, 0.0
        log.info("Piper on %s enabled (CAN control, MOVE J, speed %d%%)", self.channel, self.speed_percent)

    def home(self, q_home: np.ndarray, stroke: float, effort: float = 0.0, timeout: float = 10.0,
             tol: float = 0.01) -> None:
        """Move to ``q_home`` (rad) and open the gripper to ``stroke`` (m); blocks until reached."""
        log.info("homing Piper on %s to %s", self.channel, np.round(q_home, 3).tolist())
        deadline = time.monotonic() + timeout
        while True:
            self.send_joints(q_home)
            self.send_gripper(stroke, effort)
            time.sleep(0.02)
            fb = self.feedback()
            err = float(np.max(np.abs(fb.q - np.asarray(q_home))))
            if err < tol and abs(fb.stroke - stroke) < 1e-3:
                return
            if time.monotonic() > deadline:
                raise RuntimeError(ERR_HOME_TIMEOUT.format(timeout=timeout, err=err))

    def disconnect(self) -> None:
        """Stop the SDK threads, close the bus and drop the SDK singleton; the arm keeps its last target."""
        sdk, self._sdk = self._sdk, None
        if sdk is None:
            return
        log.info("disconnecting from Piper on %s", self.channel)
        shutdown_sdk(sdk, self.channel)

    def __enter__(self) -> PiperLink:
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()

    # ------------------------------------------------------------------ commands
    def send_joints(self, q: np.ndarray) -> None:
        """Command absolute joint targets (rad, already clipped by the caller)."""
        sdk = self._require()
        with self._cmd_lock:
            if self._latched:
                raise RuntimeError(ERR_LATCHED.format(channel=self.channel, reason=self._latched))
            counts = [joint_to_sdk(v) for v in q]
            sdk.JointCtrl(*counts)
            self.q_cmd = np.asarray(q, float).copy()

    def send_gripper(self, stroke: float, effort: float) -> None:
        """Command the gripper opening (m) and effort (counts, already clipped by the caller)."""
        sdk = self._require()
        with self._cmd_lock:
            if self._latched:
                raise RuntimeError(ERR_LATCHED.format(channel=self.channel, reason=self._latched))
            sdk.GripperCtrl(stroke_to_sdk(stroke), effort_to_sdk(effort), P.GRIPPER_CODE_ENABLE, 0)
            self.stroke_cmd, self.effort_cmd = float(stroke), float(effort)

    def safe_hold(self, reason: str, fault: bool = True) -> tuple[float, float]:
        """Latch: refuse further motion, hold the gripper where it is without raising effort.

        Joint targets are not re-sent (the arm stays at its last target). The gripper keeps its last
        commanded opening but never wider than the last plausible measured one (clipped to the
        0-70 mm stroke), at the last commanded effort: never more squeeze, never wider, and not less
        either (a held object must not drop because a camera failed). Returns the (stroke, effort)
        sent. Safe to call repeatedly and from any thread.
        """
        with self._cmd_lock:
            first = self._latched is None
            self._latched = self._latched or reason
            # the opening from the last plausible gripper frame this link accepted, not the SDK's
            # parsed state: that can still be a default 0 (= fully closed) when the gripper frames
            # stop or go bad early. The measurement may be stale (frozen or silent feedback while
            # the fingers close): the last command, when narrower, is where they are going anyway, and
            # re-sending the measured opening would open them again, maybe off a just-grasped
            # object. With neither a measurement nor a command the gripper is left alone.
            measured = self._last_good_stroke()
            commanded = self.stroke_cmd if self.stroke_cmd is not None and math.isfinite(self.stroke_cmd) else None
            known = [v for v in (measured, commanded) if v is not None]
            stroke = _in_stroke(min(known)) if known else None
            effort = max(self.effort_cmd, 0.0) if math.isfinite(self.effort_cmd) else 0.0
            if stroke is None:
                if first:
                    log.warning("safe hold on %s: no gripper measurement or command yet; gripper not commanded",
                                self.channel)
                return math.nan, effort
            if self._sdk is not None:
                try:
                    self._sdk.GripperCtrl(stroke_to_sdk(stroke), effort_to_sdk(effort), P.GRIPPER_CODE_ENABLE, 0)
                except Exception:  # noqa: BLE001 - a dead bus must not stop the hold from latching
                    log.exception("could not send the safe-hold gripper command")
            self.stroke_cmd, self.effort_cmd = stroke, effort
            if first:
                log.log(logging.WARNING if fault else logging.INFO, "Piper on %s in safe hold: %s (gripper %.4f m "
                        "at effort %d)", self.channel, reason, stroke, effort_to_sdk(effort))
            return stroke, effort

    @property
    def latched(self) -> str | None:
        return self._latched

    def clear_latch(self) -> None:
        with self._cmd_lock:
            if self._latched:
                log.info("safe-hold latch on %s cleared (was: %s)", self.channel, self._latched)
            self._latched = None

    # ------------------------------------------------------------------ feedback
    def feedback(self) -> Feedback:
        sdk = self._require()
        j = sdk.GetArmJointMsgs().joint_state
        g = sdk.GetArmGripperMsgs().gripper_state
        q = np.array([joint_from_sdk(getattr(j, f"joint_{i}")) for i in range(1, 7)])
        now = time.monotonic()
        ages = {arb: now - self._last_seen.get(arb, -math.inf) for arb in P.LIVENESS_IDS}
        return Feedback(q=q, stroke=stroke_from_sdk(g.grippers_angle), effort=float(g.grippers_effort),
                        gripper_status=int(g.status_code), ages=ages)

    def health(self) -> LinkHealth:
        now = time.monotonic()
        fb = self.feedback()
        missing = self._missing_ids()
        age = max(fb.ages.values())
        err_q = float(np.max(np.abs(self.q_cmd - fb.q))) if self.q_cmd is not None else 0.0
        err_s = abs(self.stroke_cmd - fb.stroke) if self.stroke_cmd is not None else 0.0
        stalled = self.effort_cmd > 0 and fb.effort >= 0.8 * self.effort_cmd
        driver = tuple(self._raw_byte(arb, 5) for arb in P.ID_DRIVER_LOW)
        return LinkHealth(
            now=now, feedback_age=age, missing_ids=missing, values_unchanged_s=now - self._last_change,
            tracking_error_q=err_q, tracking_error_stroke=err_s, gripper_stalled=stalled,
            gripper_status=fb.gripper_status, driver_status=driver, arm_status=self._raw_byte(P.ID_ARM_STATUS, 1),
            gripper_enabled=bool(fb.gripper_status & (1 << P.BIT_ENABLED)), malformed_frames=self._malformed,
            gripper_implausible_age=now - self._implausible_t,
            gripper_implausible_mm=self._implausible_counts / 1000.0,
            arm_error_code=self._arm_error_code(),
        )

    def frame_counts(self) -> dict[int, int]:
        """Well-formed feedback frames received so far, per CAN id (for rate measurements)."""
        return dict(self._counts)

    def last_frame(self, arb: int) -> bytes | None:
        """The last well-formed feedback frame with id ``arb`` (None before the first)."""
        return self._last_data.get(arb)

    # ------------------------------------------------------------------ internals
    def _require(self):
        if self._sdk is None:
            raise RuntimeError(ERR_NOT_CONNECTED.format(channel=self.channel))
        return self._sdk

    def _missing_ids(self) -> tuple[int, ...]:
        return tuple(arb for arb in P.LIVENESS_IDS if arb not in self._last_seen)

    def _last_good_stroke(self) -> float | None:
        data = self._last_data.get(P.ID_GRIPPER_FEEDBACK)
        return stroke_from_sdk(P.unpack_gripper_feedback(data)[0]) if data is not None else None

    def _arm_error_code(self) -> int:
        data = self._last_data.get(P.ID_ARM_STATUS)
        return P.unpack_status(data)[6] if data is not None else 0

    def _raw_byte(self, arb: int, index: int) -> int:
        data = self._last_data.get(arb)
        return data[index] if data is not None and len(data) > index else 0

    def _enabled_bits(self) -> tuple[bool, bool]:
        arm = all(self._raw_byte(arb, 5) & (1 << P.BIT_ENABLED) for arb in P.ID_DRIVER_LOW)
        return bool(arm), bool(self._raw_byte(P.ID_GRIPPER_FEEDBACK, 6) & (1 << P.BIT_ENABLED))

    def _on_frame(self, msg: can.Message) -> None:
        """Runs in the SDK's read thread for every received frame, before the SDK parses it."""
        arb, data = msg.arbitration_id, bytes(msg.data)
        if arb in P.FEEDBACK_IDS:
            if len(data) != 8 or not _plausible(arb, data):
                self._malformed += 1
                return  # neither the SDK nor the liveness clock sees a malformed frame
            now = time.monotonic()
            if arb == P.ID_GRIPPER_FEEDBACK:
                counts = P.unpack_gripper_feedback(data)[0]
                if not P.stroke_plausible(counts):
                    # not where the fingers can be: kept from the SDK, the liveness clock and the
                    # safe hold's last measured opening, and reported to the watchdog
                    self._implausible_t, self._implausible_counts = now, counts
                    return
            if arb in P.LIVENESS_IDS and self._last_data.get(arb) != data:
                self._last_change = now
            self._last_seen[arb] = now
            self._last_data[arb] = data
            self._counts[arb] = self._counts.get(arb, 0) + 1
        if self._sdk_callback is not None:
            self._sdk_callback(msg)


def _plausible(arb: int, data: bytes) -> bool:
    # the SDK's own abnormal-data filter limits (it drops such frames silently)
    if arb in P.ID_JOINT_FEEDBACK:
        return all(abs(v) <= P.SDK_JOINT_LIMIT for v in P.unpack_pair(data))
    if arb == P.ID_GRIPPER_FEEDBACK:
        return abs(P.unpack_gripper_feedback(data)[0]) <= P.SDK_STROKE_LIMIT
    return True


def _in_stroke(stroke: float) -> float:
    """An opening (m) clipped to the gripper's physical stroke."""
    return min(max(float(stroke), 0.0), stroke_from_sdk(P.GRIPPER_STROKE_MAX))


PIPER_SDK_TESTED = "0.6.2"
"""piper_sdk version whose internals :func:`shutdown_sdk` relies on (tests/test_hardware_link.py checks
that the installed one still has them)."""
SDK_PRIVATE_MEMBERS = ("read_can_stop_event", "can_deal_th", "can_monitor_stop_event", "can_monitor_th",
                       "fps_counter")
"""Name-mangled members of ``C_PiperInterface_V2`` that :func:`shutdown_sdk` reads, besides its class-level
singleton registry ``_instances`` / ``_lock``."""
ERR_SDK_INTERNALS = (
    "piper_sdk {version}: C_PiperInterface_V2 lacks {missing}, which the link needs to stop the SDK's threads "
    "(tested with piper_sdk {tested}); install piper_sdk=={tested} or update tactilereflex_gym/hardware/piper_link.py"
)


def installed_sdk_version() -> str:
    """Version of the installed piper_sdk distribution ("unknown" when it is not installed as one)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("piper_sdk")
    except PackageNotFoundError:
        return "unknown"


def _sdk_private(sdk, name: str):
    return getattr(sdk, "_C_PiperInterface_V2__" + name, None)


def missing_sdk_internals(sdk) -> list[str]:
    """The members :func:`shutdown_sdk` needs that this piper_sdk instance lacks (empty when all are there)."""
    cls = type(sdk)
    missing = [name for name in SDK_PRIVATE_MEMBERS if not hasattr(sdk, "_C_PiperInterface_V2__" + name)]
    missing += [name for name in ("_instances", "_lock") if not hasattr(cls, name)]
    return missing


def shutdown_sdk(sdk, channel: str, timeout: float = 1.0) -> None:
    """Stop every thread piper_sdk started for ``sdk``, close its bus and forget its singleton.

    The only code that reaches into piper_sdk's private members (:data:`SDK_PRIVATE_MEMBERS`, tested
    with :data:`PIPER_SDK_TESTED`). Why: ``DisconnectPort`` (0.6.2) sets the read thread's stop event
    but never joins it (it checks ``hasattr(self, 'can_deal_th')``, a name that does not exist), never
    stops the CAN monitor thread nor the FPS counter thread, and the SDK keeps one instance per channel
    name in ``C_PiperInterface_V2._instances`` forever, so the next connect on that channel would get
    the stopped instance back. Safe to call on an instance whose threads never started.
    """
    wrapper = sdk.GetCanBus()
    bus = getattr(wrapper, "recv_bus", None)
    stop_read = _sdk_private(sdk, "read_can_stop_event")
    if stop_read is not None:
        stop_read.set()
    reader = _sdk_private(sdk, "can_deal_th")
    queue = getattr(bus, "queue", None)
    if reader is not None and reader.is_alive() and queue is not None:
        # virtual bus: wake the reader blocked in recv(timeout=1 s) so that it sees the stop event now
        queue.put(can.Message(arbitration_id=0x7FF, data=b"", is_rx=True))
    if reader is not None:
        reader.join(timeout)
    try:
        sdk.DisconnectPort()
    except Exception:  # noqa: BLE001
        log.exception("DisconnectPort failed on %s", channel)
    if reader is not None and reader.is_alive():
        reader.join(timeout)  # socketcan: closing the socket ends the blocked recv
    stop_monitor = _sdk_private(sdk, "can_monitor_stop_event")
    if stop_monitor is not None:
        stop_monitor.set()
    monitor = _sdk_private(sdk, "can_monitor_th")
    if monitor is not None:
        monitor.join(timeout)
    fps = _sdk_private(sdk, "fps_counter")
    if fps is not None:
        fps.stop()
    for name, th in (("read", reader), ("monitor", monitor)):
        if th is not None and th.is_alive():
            log.warning("piper_sdk %s thread on %s did not stop", name, channel)
    cls = type(sdk)
    with cls._lock:
        if cls._instances.get(channel) is sdk:
            del cls._instances[channel]
