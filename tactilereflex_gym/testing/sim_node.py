"""A simulated AgileX Piper on a python-can bus: answers ``piper_sdk`` like the real arm.

It listens for enable/mode/e-stop, joint and gripper commands, moves joints and gripper at
bounded speeds, stalls the gripper on an object of a given width with the commanded effort, and
publishes feedback at about 200 Hz. Faults can be injected (silence, dropped ids, frozen values,
error bits, malformed frames) to exercise the watchdog.

Use the ``virtual`` interface in tests and dry runs; the node is just another bus on the channel::

    with SimulatedPiperNode("tr_test_1") as node:
        ...  # C_PiperInterface_V2 on the same virtual channel talks to it
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from dataclasses import dataclass, field, replace

import can
import numpy as np

from tactilereflex_gym.contract import PIPER_JOINT_LIMITS_RAD
from tactilereflex_gym.hardware import protocol as P
from tactilereflex_gym.hardware.units import joint_to_sdk, stroke_to_sdk

log = logging.getLogger(__name__)

ERR_NODE_RUNNING = "SimulatedPiperNode on {channel!r} is already running"


@dataclass
class NodeState:
    """Physical state of the simulated arm (SI units) and what it last received."""

    q: np.ndarray = field(default_factory=lambda: np.zeros(6))
    q_target: np.ndarray = field(default_factory=lambda: np.zeros(6))
    stroke: float = 0.07
    stroke_target: float = 0.07
    effort_cmd: int = 0
    effort: int = 0
    gripper_enabled: bool = False
    arm_enabled: bool = False
    ctrl_mode: int = 0
    move_mode: int = 0
    estop: bool = False
    stalled: bool = False
    n_joint_cmds: int = 0
    n_gripper_cmds: int = 0
    last_joint_cmd_raw: tuple[int, ...] = (0, 0, 0, 0, 0, 0)
    last_gripper_cmd_raw: tuple[int, int, int, int] = (0, 0, 0, 0)

    def copy(self) -> NodeState:
        return replace(self, q=self.q.copy(), q_target=self.q_target.copy())


@dataclass
class Faults:
    """Injected faults; all off by default."""

    silent: bool = False
    dropped_ids: frozenset[int] = frozenset()
    frozen: bool = False
    gripper_status_bits: int = 0
    driver_status_bits: int = 0
    arm_status: int = 0
    malformed_ids: frozenset[int] = frozenset()
    gripper_stroke: float | None = None
    """Report this opening (m) in the gripper frames instead of the real one (a bad reading)."""
    arm_error_code: int = 0
    """0x2A1 bytes 6-7 (angle-limit bits 8-13, joint communication-fault bits 0-5)."""


class SimulatedPiperNode:
    """Simulated Piper answering on ``channel`` of python-can ``interface`` (default ``virtual``)."""

    def __init__(
        self,
        channel: str,
        interface: str = "virtual",
        feedback_hz: float = 200.0,
        joint_speed: float = 1.5,
        gripper_speed: float = 0.1,
        object_width: float | None = None,
        gripper_compliance: float = 2e-7,
        initial_q: np.ndarray | None = None,
        slow_divider: int = 10,
        firmware: str = "S-V1.6-3",
    ) -> None:
        """``joint_speed`` rad/s, ``gripper_speed`` m/s; ``object_width`` m (None: nothing in the hand);
        ``gripper_compliance`` m per effort count of squeeze past first contact; status and driver
        frames go out every ``slow_divider``-th cycle (the arm sends them at a lower rate too);
        ``firmware`` is the version text the node answers a firmware query (0x4AF) with."""
        self.channel = channel
        self.interface = interface
        self.period = 1.0 / float(feedback_hz)
        self.joint_speed = float(joint_speed)
        self.gripper_speed = float(gripper_speed)
        self.gripper_compliance = float(gripper_compliance)
        self.firmware = str(firmware)
        self._firmware_queries = 0
        self._object_width = object_width
        self._lock = threading.Lock()
        self._state = NodeState()
        if initial_q is not None:
            self._state.q = np.asarray(initial_q, float).copy()
            self._state.q_target = self._state.q.copy()
        self._faults = Faults()
        self._frozen_frames: dict[int, bytes] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._bus: can.BusABC | None = None
        self.frames_sent = 0
        self.slow_divider = max(1, int(slow_divider))
        self._cycle = 0

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> SimulatedPiperNode:
        if self._thread is not None:
            raise RuntimeError(ERR_NODE_RUNNING.format(channel=self.channel))
        self._bus = can.Bus(interface=self.interface, channel=self.channel, receive_own_messages=False)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"piper-node-{self.channel}", daemon=True)
        self._thread.start()
        log.info("simulated Piper node started on %s (%s)", self.channel, self.interface)
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    def __enter__(self) -> SimulatedPiperNode:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ------------------------------------------------------------------ inspection / scene
    def snapshot(self) -> NodeState:
        with self._lock:
            return self._state.copy()

    def set_object_width(self, width: float | None) -> None:
        """Put an object of ``width`` m between the fingers (None removes it)."""
        with self._lock:
            self._object_width = width

    @property
    def object_width(self) -> float | None:
        return self._object_width

    # ------------------------------------------------------------------ fault injection
    def inject(self, **faults) -> None:
        """Set fault fields (see :class:`Faults`), e.g. ``inject(silent=True)``."""
        with self._lock:
            if faults.get("frozen") and not self._faults.frozen:
                self._frozen_frames = {}
            for key in ("dropped_ids", "malformed_ids"):
                if key in faults:
                    faults[key] = frozenset(faults[key])
            self._faults = replace(self._faults, **faults)

    def clear_faults(self) -> None:
        with self._lock:
            self._faults = Faults()

    # ------------------------------------------------------------------ internals
    def _run(self) -> None:
        bus = self._bus
        next_tick = time.monotonic()
        last = next_tick
        while not self._stop.is_set():
            now = time.monotonic()
            timeout = next_tick - now
            if timeout > 0:
                try:
                    msg = bus.recv(timeout=min(timeout, 0.02))
                except can.CanError:
                    break
                if msg is not None:
                    self._handle(msg)
                continue
            dt, last = now - last, now
            next_tick += self.period
            if next_tick < now - 10 * self.period:  # fell far behind (loaded machine): do not burst
                next_tick = now + self.period
            with self._lock:
                self._integrate(min(dt, 0.05))
                frames = self._feedback_frames()
            for arb, data in frames:
                try:
                    bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
                    self.frames_sent += 1
                except can.CanError:
                    pass

    def _handle(self, msg: can.Message) -> None:
        arb, data = msg.arbitration_id, bytes(msg.data)
        if arb == P.ID_FIRMWARE and data[:1] == b"\x01":
            self._answer_firmware()
            return
        if len(data) < 8 and arb in (*P.ID_JOINT_CTRL, P.ID_GRIPPER_CTRL):
            return  # a real driver ignores short frames
        with self._lock:
            s = self._state
            if arb == P.ID_MOTOR_ENABLE and len(data) >= 2:
                motor, flag = data[0], data[1]
                if motor in (7, 0xFF):
                    s.arm_enabled = flag == 0x02
                    s.gripper_enabled = flag == 0x02
                elif 1 <= motor <= 6:
                    s.arm_enabled = flag == 0x02
            elif arb == P.ID_MOTION_CTRL_2 and len(data) >= 2:
                s.ctrl_mode, s.move_mode = data[0], data[1]
            elif arb == P.ID_MOTION_CTRL_1 and len(data) >= 1:
                if data[0] == 0x01:
                    s.estop = True
                    s.q_target = s.q.copy()
                elif data[0] == 0x02:
                    s.estop = False
            elif arb in P.ID_JOINT_CTRL:
                i = P.ID_JOINT_CTRL.index(arb)
                a, b = P.unpack_pair(data)
                raw = list(s.last_joint_cmd_raw)
                raw[2 * i : 2 * i + 2] = [a, b]
                s.last_joint_cmd_raw = tuple(raw)
                s.n_joint_cmds += 1
                if s.arm_enabled and s.ctrl_mode == 0x01 and not s.estop:
                    s.q_target[2 * i] = a / (180_000.0 / np.pi)
                    s.q_target[2 * i + 1] = b / (180_000.0 / np.pi)
            elif arb == P.ID_GRIPPER_CTRL:
                stroke, effort, code, zero = P.unpack_gripper_ctrl(data)
                s.last_gripper_cmd_raw = (stroke, effort, code, zero)
                s.n_gripper_cmds += 1
                s.gripper_enabled = code in (P.GRIPPER_CODE_ENABLE, P.GRIPPER_CODE_ENABLE_CLEAR)
                if s.gripper_enabled:
                    s.stroke_target = min(max(stroke / 1e6, 0.0), 0.07)
                    s.effort_cmd = min(max(effort, 0), 5000)

    def _answer_firmware(self) -> None:
        # the arm answers in 8-byte ASCII chunks on the query's id (piper_sdk concatenates them)
        self._firmware_queries += 1
        text = self.firmware.encode("ascii", errors="replace")
        for i in range(0, len(text), 8):
            chunk = text[i : i + 8].ljust(8, b"\x00")
            with contextlib.suppress(can.CanError):
                self._bus.send(can.Message(arbitration_id=P.ID_FIRMWARE, data=chunk, is_extended_id=False))

    def _integrate(self, dt: float) -> None:
        s = self._state
        if s.arm_enabled and not s.estop:
            step = self.joint_speed * dt
            s.q = s.q + np.clip(s.q_target - s.q, -step, step)
            lim = np.asarray(PIPER_JOINT_LIMITS_RAD)
            s.q = np.clip(s.q, lim[:, 0], lim[:, 1])
        if not s.gripper_enabled:
            s.effort, s.stalled = 0, False
            return
        width = self._object_width
        # squeezing compresses the object a little, in proportion to the commanded effort
        floor = -1.0 if width is None else width - self.gripper_compliance * s.effort_cmd
        target = max(s.stroke_target, floor)
        step = self.gripper_speed * dt
        s.stroke = float(s.stroke + np.clip(target - s.stroke, -step, step))
        s.stalled = width is not None and s.stroke_target < width and s.stroke <= width + 1e-6
        moving = abs(target - s.stroke) > 1e-6
        if s.stalled:
            s.effort = s.effort_cmd
        else:
            s.effort = min(s.effort_cmd, 150) if moving else 0

    def _feedback_frames(self) -> list[tuple[int, bytes]]:
        f, s = self._faults, self._state
        if f.silent:
            return []
        status = (1 << P.BIT_ENABLED if s.gripper_enabled else 0) | (1 << P.BIT_HOMED_OR_STALL)
        status |= f.gripper_status_bits
        q_counts = [joint_to_sdk(v) for v in s.q]
        frames = [
            (P.ID_JOINT_FEEDBACK[0], P.pack_pair(q_counts[0], q_counts[1])),
            (P.ID_JOINT_FEEDBACK[1], P.pack_pair(q_counts[2], q_counts[3])),
            (P.ID_JOINT_FEEDBACK[2], P.pack_pair(q_counts[4], q_counts[5])),
            (P.ID_GRIPPER_FEEDBACK, P.pack_gripper_feedback(
                stroke_to_sdk(s.stroke if f.gripper_stroke is None else f.gripper_stroke), s.effort, status)),
        ]
        self._cycle += 1
        if self._cycle % self.slow_divider == 1 or self.slow_divider == 1:
            moving = bool(np.any(np.abs(s.q_target - s.q) > 1e-4))
            arm_status = f.arm_status or (0x01 if s.estop else 0x00)
            frames.append((P.ID_ARM_STATUS, P.pack_status(s.ctrl_mode, arm_status, s.move_mode, int(moving),
                                                        f.arm_error_code)))
            drv = (1 << P.BIT_ENABLED if s.arm_enabled else 0) | f.driver_status_bits
            frames += [(arb, P.pack_driver_low(drv)) for arb in P.ID_DRIVER_LOW]
        if f.frozen:
            for arb, data in frames:
                self._frozen_frames.setdefault(arb, data)
            frames = [(arb, self._frozen_frames[arb]) for arb, _ in frames]
        elif self._frozen_frames:
            self._frozen_frames = {}
        out = []
        for arb, data in frames:
            if arb in f.dropped_ids:
                continue
            if arb in f.malformed_ids:
                data = data[:3]  # truncated: wrong DLC
            out.append((arb, data))
        return out
