"""The grasp supervisor: one state machine from a policy's gripper intent to the command sent.

Each cycle takes the policy's gripper command ``(p_cmd, e_cmd)``, the latest tactile frame pair and
the measured gripper state ``(stroke m, effort counts)``, and returns the command to send:

* sensing checks: frame pair, stale frames, the proxies' reading, the gripper state (fault codes of
  :mod:`tactilereflex_gym.reflex.faults`);
* intent decoding (IDLE -> CLOSING on a close intent, CLOSING / HOLDING -> IDLE on an open intent)
  and the paper's Algorithm 1 (:class:`~tactilereflex_gym.reflex.controller.ReflexController`,
  whose IDLE / CLOSING / HOLDING is the supervisor's);
* a hold strategy (:mod:`tactilereflex_gym.reflex.hold`) that may freeze the held command (FROZEN);
* the fail-safe: on bad sensing never more squeeze than the last command, while a valid open
  intent still opens; an invalid policy command holds the last command;
* the episode counters and the per-cycle record the wrapper logs as ``info["reflex"]``.

Framework-free: no gymnasium; :class:`tactilereflex_gym.wrappers.TactileReflexWrapper` adapts it to
an env, the real calibration drives its CLOSING directly.
"""

from __future__ import annotations

import logging
import math
import pickle
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from tactilereflex_gym.contract import GripperTactileContract
from tactilereflex_gym.reflex.controller import (
    ReflexCommand,
    ReflexController,
    ReflexState,
    reading_fault,
    slip_flags,
)
from tactilereflex_gym.reflex.faults import (
    FAULT_COMMAND,
    FAULT_FROZEN,
    FAULT_GARBAGE,
    FAULT_MISSING,
    FAULT_PROXIES,
    FAULT_REFLEX,
    FAULT_REFLEX_OUTPUT,
)
from tactilereflex_gym.reflex.hold import HoldStrategy, ReflexHold
from tactilereflex_gym.reflex.params import ReflexParams
from tactilereflex_gym.reflex.proxies import ProxyReading, TactileProxies
from tactilereflex_gym.reflex.record import EpisodeCounters, proxy_fields
from tactilereflex_gym.reflex.robust import make_controller
from tactilereflex_gym.reflex.sensing import SensingError, StaleFrames, check_frames, check_gripper_state

logger = logging.getLogger(__name__)

ERR_MARGIN = "intent_margin={value!r} must be a finite number >= 0 metres"
ERR_STALE_LIMIT = "stale_limit={value!r} must be None (no check) or an integer >= 1"
ERR_RANGE = "{name}={value!r} must be a (low, high) pair of finite numbers with low < high"

_DEFAULT_CONTRACT = GripperTactileContract()


class SupervisorState(str, Enum):
    """What the supervisor does with the gripper (``info["reflex"]["state"]``)."""

    OFF = "OFF"
    """Pass-through (``enabled=False``): the policy's command is sent, the proxies still run."""
    IDLE = "IDLE"
    """No grasp: the policy's command is sent unchanged."""
    CLOSING = "CLOSING"
    """Algorithm 1 closes by ``close_step`` per cycle until both sensors reach F_stop."""
    HOLDING = "HOLDING"
    """Algorithm 1 owns the gripper: anti-slip, weight-adaptive release, force protection."""
    FROZEN = "FROZEN"
    """Holding on the hold strategy's fixed command instead of Algorithm 1."""


@dataclass(frozen=True)
class SupervisorStep:
    """One supervised cycle: what was asked, what is sent, and why."""

    step: int
    """Cycle index since reset (0 for the first cycle)."""
    state: SupervisorState
    """The state this cycle acted in (CLOSING on the cycle that reaches the policy's stroke without
    contact; the supervisor is IDLE from the next cycle)."""
    channels: str | tuple[str, ...]
    enabled: bool
    policy: tuple[float, float]
    """The policy's (stroke m, effort counts)."""
    sent: tuple[float, float]
    """The command to send: finite and inside the gripper's ranges."""
    measured: tuple[float, float]
    """The measured (stroke, effort) as checked (NaN when unusable)."""
    faults: tuple[str, ...]
    fired: tuple[str, ...]
    """Reflex channels that acted ("slip" | "release", then "protect")."""
    intervened: bool
    """``sent`` differs from ``policy``."""
    reading: ProxyReading | None
    proxies: dict[str, Any]
    """:func:`~tactilereflex_gym.reflex.record.proxy_fields` of ``reading``."""
    slip: tuple[bool, bool]
    """Eq. (8) per sensor (L, R), evaluated in every state."""
    frozen_slip: bool
    """Slip while FROZEN (the paper's FROZEN_SLIP)."""
    dcy: float | None
    cop_ref: float | None
    p_hold: float | None
    slip_tightening: float | None
    e_nominal: float | None
    """The policy's nominal effort of the current (or last) grasp: this grasp's e_init."""
    hold: dict[str, Any]
    """The hold strategy's record fields."""
    counters: dict[str, Any]
    """Episode counters after this cycle."""

    @property
    def fault(self) -> str:
        """The fault codes joined by ``+`` (``""`` without fault)."""
        return "+".join(self.faults)

    def to_record(self) -> dict[str, Any]:
        """The flat record of this cycle (``info["reflex"]`` without ``step`` and ``t``)."""
        return {
            "state": self.state.value,
            "channels": self.channels,
            "enabled": self.enabled,
            "fired": self.fired,
            "intervened": self.intervened,
            "fault": self.fault,
            "policy_cmd": self.policy,
            "sent_cmd": self.sent,
            "measured": self.measured,
            "proxies": self.proxies,
            "slip": self.slip,
            "frozen_slip": self.frozen_slip,
            "dcy": self.dcy,
            "cop_ref": self.cop_ref,
            "p_hold": self.p_hold,
            "slip_tightening": self.slip_tightening,
            "e_nominal": self.e_nominal,
            **self.hold,
            **self.counters,
        }


def _opt(v: float | None) -> float | None:
    return None if v is None else float(v)


def _check_range(name: str, value: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(ERR_RANGE.format(name=name, value=value)) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(ERR_RANGE.format(name=name, value=value))
    return lo, hi


def without_contact_stop(params: ReflexParams) -> ReflexParams:
    """``params`` with F_stop out of reach, so that CLOSING ends only when the caller stops it.

    For a caller that measures F_stop itself (the real calibration closes until the gripper
    stalls): the threshold is set above the largest F_n_raw an 8-bit frame can give
    (255 ** gamma, every pixel at full weight), and F_lim above it as the parameters require.
    """
    ceiling = 255.0**params.gamma
    return params.replace(f_stop=2.0 * ceiling, f_lim=4.0 * ceiling)


class GraspSupervisor:
    """Intent decoding, IDLE / CLOSING / HOLDING (/ FROZEN), fail-safe, stale frames and counters.

    Args:
        params: ``ReflexParams``, a preset name (``"soft"``/``"hard"``) or a parameters file.
        channels: reflex channel set ``"A"`` (slip), ``"B"`` (+protect), ``"C"`` (+release), ``"D"`` (all).
        stroke_range, effort_range: the gripper's command ranges (m, effort counts); every sent
            command lies inside them, a policy command outside them is invalid.
        enabled: ``False`` gives pass-through (OFF): the policy's command is sent unchanged but the
            proxies are still computed and counted.
        intent_margin: how far (m) the commanded stroke must lie below the measured opening (close
            intent) or above the hold position (open intent) to count as an intent.
        stale_limit: bit-identical consecutive frame pairs tolerated before the camera is taken as
            frozen; ``None`` disables the check (noise-free simulated sensors).
        hold: the hold strategy (default :class:`~tactilereflex_gym.reflex.hold.ReflexHold`, Algorithm 1
            throughout). The supervisor owns it: do not share one between supervisors.
    """

    def __init__(
        self,
        params: ReflexParams | str | Path | None = None,
        channels: str | tuple[str, ...] = "D",
        *,
        stroke_range: tuple[float, float] = _DEFAULT_CONTRACT.stroke_range,
        effort_range: tuple[float, float] = _DEFAULT_CONTRACT.effort_range,
        enabled: bool = True,
        intent_margin: float = 0.002,
        stale_limit: int | None = 3,
        hold: HoldStrategy | None = None,
    ) -> None:
        if not (
            isinstance(intent_margin, (int, float)) and math.isfinite(intent_margin) and intent_margin >= 0
        ):
            raise ValueError(ERR_MARGIN.format(value=intent_margin))
        if stale_limit is not None and (
            isinstance(stale_limit, bool) or not isinstance(stale_limit, int) or stale_limit < 1
        ):
            raise ValueError(ERR_STALE_LIMIT.format(value=stale_limit))
        self.params: ReflexParams = ReflexParams.resolve(params)
        self.controller: ReflexController = make_controller(self.params, channels)
        self.channels = channels
        self.stroke_range = _check_range("stroke_range", stroke_range)
        self.effort_range = _check_range("effort_range", effort_range)
        self.enabled = bool(enabled)
        self.intent_margin = float(intent_margin)
        self.stale_limit = stale_limit
        self.hold: HoldStrategy = hold if hold is not None else ReflexHold()
        self._proxies: TactileProxies | None = TactileProxies(self.params)
        self._stale = StaleFrames(stale_limit)
        self._clear_episode()

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> SupervisorState:
        """The current state (the controller's IDLE / CLOSING / HOLDING, or OFF / FROZEN)."""
        if not self.enabled:
            return SupervisorState.OFF
        if self.hold.frozen_command() is not None:
            return SupervisorState.FROZEN
        return SupervisorState(self.controller.state.value)

    @property
    def proxies(self) -> TactileProxies:
        """The tactile proxies the supervisor runs on each frame pair."""
        assert self._proxies is not None
        return self._proxies

    @property
    def last_sent(self) -> tuple[float, float]:
        """The command of the last cycle (after reset: the measured state, clipped to the ranges)."""
        return self._last_sent

    @property
    def counters(self) -> dict[str, Any]:
        """The episode counters so far (a copy)."""
        return dict(self._counters.values)

    def _clear_episode(self) -> None:
        self.controller.reset()
        self.hold.reset()
        self._e_nominal: float | None = None
        self._last_sent = (self.stroke_range[1], 0.0)
        self._ref_shape: tuple[int, int] | None = None
        self._ref_frames: tuple[np.ndarray, np.ndarray] | None = None
        self._stale.reset(None)
        self._step = 0
        self._last_fault = ""
        self._counters = EpisodeCounters()

    def reset(self, frames: Any, measured: Any, frames_error: str = "") -> None:
        """Start an episode: forget every grasp state and counter, take I_ref from ``frames``.

        ``frames`` must be a no-contact (left, right) uint8 pair and ``measured`` two finite
        numbers; otherwise :class:`~tactilereflex_gym.reflex.sensing.SensingError` (there is nothing
        to fail safe to yet). ``frames_error`` says why ``frames`` is missing, for that error.
        """
        self._clear_episode()
        self.proxies.reset()
        if frames_error:
            raise SensingError(FAULT_MISSING, frames_error)
        checked, fault, detail = check_frames(frames)
        if fault:
            raise SensingError(fault, detail)
        left, right = checked
        self.proxies.set_reference(left, right)
        self._ref_shape = left.shape
        self._ref_frames = (left.copy(), right.copy())
        self._stale.reset(self._ref_frames)
        (p, e), fault = check_gripper_state(measured)
        if fault:
            raise SensingError(fault, f"gripper state {measured!r}")
        lo_p, hi_p = self.stroke_range
        lo_e, hi_e = self.effort_range
        self._last_sent = (float(np.clip(p, lo_p, hi_p)), float(np.clip(abs(e), lo_e, hi_e)))

    def close(self) -> None:
        """Stop the proxies' worker thread."""
        if self._proxies is not None:
            self._proxies.close()

    # ------------------------------------------------------------------ the cycle
    def step(self, policy: tuple[float, float], frames: Any, measured: Any) -> SupervisorStep:
        """One cycle on the policy's ``(p_cmd, e_cmd)``, the latest frames and the measured state.

        ``frames`` is what the cameras gave (None when the read failed); ``measured`` the gripper's
        ``(stroke, effort)``. Bad values of either never raise: they are faults of the cycle.
        """
        policy = (float(policy[0]), float(policy[1]))
        faults: list[str] = []
        command_ok = self._command_valid(*policy)
        if not command_ok:
            faults.append(FAULT_COMMAND)
        checked, frame_fault, _ = check_frames(frames, self._ref_shape)
        measured, measured_fault = check_gripper_state(measured)
        reading = None
        if not frame_fault and self._stale.stale(checked):
            frame_fault = FAULT_FROZEN
        if not frame_fault:
            try:
                # I_ref may only follow the image while no grasp is under way
                refresh = not self.enabled or self.controller.state is ReflexState.IDLE
                reading = self.proxies.update(*checked, refresh_reference=refresh)
            except Exception as exc:  # noqa: BLE001 - the safety layer fails closed on any proxy error
                logger.warning("tactile proxies failed (%s); holding the last safe gripper command", exc)
                frame_fault = FAULT_PROXIES
            else:
                frame_fault = FAULT_GARBAGE if reading_fault(reading) else ""
        faults += [f for f in (frame_fault, measured_fault) if f]

        cmd = None
        if not command_ok:
            sent, state = self._last_sent, self.state
        elif not self.enabled:
            sent, state = policy, SupervisorState.OFF
        elif frame_fault or measured_fault:
            sent, state = self._fail_safe(policy)
        else:
            assert reading is not None
            sent, state, cmd = self._cycle(reading, measured, policy)
            if cmd is not None and cmd.fault:
                faults.append(FAULT_REFLEX)
        bounded = self._bounded(sent)
        if bounded is None:
            faults.append(FAULT_REFLEX_OUTPUT)
            bounded, state = self._last_sent, self.state
        self._last_sent = bounded
        return self._report(policy, bounded, state, reading, cmd, measured, tuple(faults))

    def _cycle(
        self, reading: ProxyReading, measured: tuple[float, float], policy: tuple[float, float]
    ) -> tuple[tuple[float, float], SupervisorState, ReflexCommand | None]:
        """A cycle on valid sensing: the hold strategy's frozen command, else intent decoding + Algorithm 1."""
        frozen = self.hold.frozen_command()
        if frozen is not None:
            if self._open_intent(policy, frozen[0]):
                self._leave_grasp()
                return policy, SupervisorState.IDLE, None
            return frozen, SupervisorState.FROZEN, None
        sent, state, cmd = self._reflex_cycle(reading, measured, policy)
        self.hold.observe(state, sent)
        return sent, SupervisorState(state.value), cmd

    def _reflex_cycle(
        self, reading: ProxyReading, measured: tuple[float, float], policy: tuple[float, float]
    ) -> tuple[tuple[float, float], ReflexState, ReflexCommand | None]:
        p_cmd, e_cmd = policy
        meas_p, meas_e = measured
        m = self.intent_margin
        c = self.controller
        if c.state is ReflexState.IDLE:
            both_touch = min(reading.left.fn_raw, reading.right.fn_raw) >= self.params.f_stop
            # the second condition lets a gently closing teleoperator hand over once both gels touch
            close = e_cmd > 0 and (p_cmd < meas_p - m or (both_touch and p_cmd <= meas_p + m))
            if not close:
                return policy, ReflexState.IDLE, None
            self._e_nominal = min(e_cmd, self.params.e_max)
            cmd = c.step(reading, meas_p, grasp=True, nominal_effort=self._e_nominal, measured_effort=meas_e)
        else:
            open_ref = c.p_hold if c.state is ReflexState.HOLDING and c.p_hold is not None else meas_p
            if self._open_intent(policy, open_ref):
                self._leave_grasp()
                return policy, ReflexState.IDLE, None
            cmd = c.step(reading, meas_p, grasp=True, measured_effort=meas_e)
        position = float(cmd.position)
        if cmd.state is ReflexState.CLOSING and position <= p_cmd:
            # the policy's stroke is the closing limit: the reflex never closes further than asked.
            # Reached without contact, the grasp ends (IDLE, pass-through) rather than letting the
            # core's target run on below it, which a later lower p_cmd would release as a jump.
            position = p_cmd
            self._leave_grasp()
        return (position, float(cmd.effort)), cmd.state, cmd

    def _open_intent(self, policy: tuple[float, float], hold_ref: float) -> bool:
        p_cmd, e_cmd = policy
        return e_cmd <= 0 or p_cmd > hold_ref + self.intent_margin

    def _leave_grasp(self) -> None:
        self.controller.reset()
        self.hold.reset()

    def _fail_safe(self, policy: tuple[float, float]) -> tuple[tuple[float, float], SupervisorState]:
        """Bad sensing: never more squeeze than the last command; a valid open intent still opens."""
        p_last, e_last = self._last_sent
        p_cmd, e_cmd = policy
        c = self.controller
        if c.state is not ReflexState.IDLE:
            # the hold stroke, not a frozen command, is the reference here (as the baseline always had it)
            ref = c.p_hold if c.p_hold is not None else p_last
            if self._open_intent(policy, ref):
                self._leave_grasp()
        return (max(p_cmd, p_last), min(e_cmd, e_last)), self.state

    # ------------------------------------------------------------------ validation
    def _command_valid(self, p: float, e: float) -> bool:
        lo_p, hi_p = self.stroke_range
        lo_e, hi_e = self.effort_range
        # float32 actions round the bounds; tolerate that much, nothing more
        tol_p = 1e-6 * max(1.0, abs(hi_p))
        tol_e = 1e-6 * max(1.0, abs(hi_e))
        return (
            math.isfinite(p)
            and math.isfinite(e)
            and lo_p - tol_p <= p <= hi_p + tol_p
            and lo_e - tol_e <= e <= hi_e + tol_e
        )

    def _bounded(self, sent: tuple[float, float]) -> tuple[float, float] | None:
        p, e = float(sent[0]), float(sent[1])
        if not (math.isfinite(p) and math.isfinite(e)):
            return None
        lo_p, hi_p = self.stroke_range
        lo_e, hi_e = self.effort_range
        return float(np.clip(p, lo_p, hi_p)), float(np.clip(e, lo_e, hi_e))

    # ------------------------------------------------------------------ record
    def _report(
        self,
        policy: tuple[float, float],
        sent: tuple[float, float],
        state: SupervisorState,
        reading: ProxyReading | None,
        cmd: ReflexCommand | None,
        measured: tuple[float, float],
        faults: tuple[str, ...],
    ) -> SupervisorStep:
        fired = tuple(cmd.fired) if cmd is not None else ()
        slip = slip_flags(reading, self.params.theta_s) if reading is not None else (False, False)
        intervened = (
            abs(sent[0] - policy[0]) > 1e-9
            or abs(sent[1] - policy[1]) > 1e-6
            or not (math.isfinite(policy[0]) and math.isfinite(policy[1]))
        )
        frozen_slip = state is SupervisorState.FROZEN and any(slip)
        fault = "+".join(faults)
        if fault and fault != self._last_fault:
            logger.warning("reflex fail-safe (%s): gripper held at no more squeeze than %s", fault, sent)
        self._last_fault = fault
        proxies = proxy_fields(reading)
        grasping = state in (SupervisorState.HOLDING, SupervisorState.FROZEN) or (
            state is SupervisorState.OFF and bool(proxies["dual_contact"])
        )
        counters = self._counters.count(
            fired=fired,
            slip=slip,
            frozen_slip=frozen_slip,
            faulted=bool(faults),
            intervened=intervened,
            proxies=proxies,
            grasp_effort=float(sent[1]) if grasping else None,
        )
        step = SupervisorStep(
            step=self._step,
            state=state,
            channels=self.channels,
            enabled=self.enabled,
            policy=policy,
            sent=(float(sent[0]), float(sent[1])),
            measured=(float(measured[0]), float(measured[1])),
            faults=faults,
            fired=fired,
            intervened=bool(intervened),
            reading=reading,
            proxies=proxies,
            slip=slip,
            frozen_slip=bool(frozen_slip),
            dcy=_opt(getattr(cmd, "dcy", None)),
            cop_ref=_opt(getattr(cmd, "cop_ref", None)),
            p_hold=_opt(self.controller.p_hold),
            slip_tightening=_opt(getattr(cmd, "slip_tightening", None)),
            e_nominal=_opt(self._e_nominal),
            hold=self.hold.record(),
            counters=counters,
        )
        self._step += 1
        return step

    # ------------------------------------------------------------------ pickling
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        try:
            pickle.dumps(self._proxies)
        except Exception:  # noqa: BLE001 - OpenCV flow objects and thread pools do not pickle
            state["_proxies"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if self._proxies is None:
            # rebuilt from the episode's reference frames; EMA and the previous frame restart
            self._proxies = TactileProxies(self.params)
            if self._ref_frames is not None:
                self._proxies.set_reference(*self._ref_frames)
                self._stale.forget()
