"""TactileReflex as a ``gymnasium.ActionWrapper`` beneath any policy (paper Sec. II-C, III).

The policy keeps the arm and states a grasp intent with a nominal effort; the wrapper turns
that intent into the paper's IDLE / CLOSING / HOLDING reflex and rewrites only the gripper part
of the action. See ``docs/wrapper.md`` for the gripper-command semantics and ``info["reflex"]``.
"""

from __future__ import annotations

import logging
import math
import pickle
import warnings
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from tactilereflex_gym.contract import (
    DEFAULT_CONTROL_HZ,
    ERR_NO_CONTRACT,
    GripperTactileContract,
    check_control_hz,
    control_hz_of,
    missing_contract_parts,
)
from tactilereflex_gym.reflex import ReflexController, ReflexParams, ReflexState, TactileProxies

logger = logging.getLogger(__name__)

ERR_ACTION_SPACE = (
    "{env}: the reflex wrapper needs a flat gymnasium.spaces.Box action of shape (n,) holding the "
    "contract's indices (arm_dim={arm_dim}, stroke_index={stroke}, effort_index={effort}); got {space}"
)
ERR_ACTION_SHAPE = (
    "action has shape {got}, expected {expected} (the env's action_space); reshape the policy output"
)
ERR_ARM_NOT_FINITE = (
    "arm command {arm} contains NaN or inf: the reflex never changes arm commands, fix the policy output "
    "(the gripper part may be NaN: it is then held at the last safe command)"
)
ERR_RESET_FRAMES = (
    "cannot take the tactile reference at reset: {fault} ({detail}). The env's tactile_frames() must return "
    "two uint8 (H, W) images of the same shape, without contact, right after reset()"
)
ERR_RESET_GRIPPER = (
    "gripper_state() after reset returned {value!r}: expected two finite numbers (stroke m, effort counts)"
)
ERR_MARGIN = "intent_margin={value!r} must be a finite number >= 0 metres"
ERR_STALE_LIMIT = "stale_limit={value!r} must be None (no check) or an integer >= 1"
WARN_DOUBLE_WRAP = (
    "{env} is already wrapped by a TactileReflexWrapper: two reflexes in series would each rewrite the "
    "gripper command; wrap the env once"
)
WARN_NO_CONTROL_HZ = (
    "{env} has no `control_hz` (nor `control_dt`) attribute; assuming {hz} Hz for telemetry time stamps and hold durations "
    "(pass control_hz= to the wrapper to silence this)"
)

# Fault codes reported in info["reflex"]["fault"] (several are joined with "+").
FAULT_COMMAND = "invalid_gripper_command"
FAULT_MISSING = "missing_frames"
FAULT_GARBAGE = "garbage_frames"
FAULT_MISMATCH = "mismatched_frames"
FAULT_FROZEN = "frozen_frames"
FAULT_PROXIES = "proxy_error"
FAULT_GRIPPER_STATE = "bad_gripper_state"
FAULT_REFLEX_OUTPUT = "reflex_output_not_finite"
FAULT_REFLEX = "reflex_core_fault"
"""The core held its last command (ReflexCommand.fault); should not happen behind the wrapper's checks."""

STATE_OFF = "OFF"
STATE_FROZEN = "FROZEN"

_NAN = float("nan")


class TactileReflexWrapper(gymnasium.ActionWrapper, gymnasium.utils.RecordConstructorArgs):
    """Route every gripper command of any policy through the TactileReflex controller.

    Args:
        env: an env whose unwrapped instance declares the gripper/tactile contract
            (:mod:`tactilereflex_gym.contract`).
        params: ``ReflexParams``, a preset name (``"soft"``/``"hard"``) or a parameters file.
        channels: reflex channel set ``"A"`` (slip), ``"B"`` (+protect), ``"C"`` (+release), ``"D"`` (all).
        enabled: ``False`` gives pass-through: the policy's command is sent unchanged but the proxies
            are still computed and logged, so comparisons share one code path.
        intent_margin: how far (m) the commanded stroke must lie below the measured opening (close
            intent) or above the hold position (open intent) to count as an intent.
        stale_limit: bit-identical consecutive frame pairs tolerated before the camera is taken as
            frozen (fail-safe); ``None`` disables the check (noise-free simulated sensors).
        control_hz: control rate; defaults to the env's ``control_hz`` (or ``1 / control_dt``) attribute.
    """

    def __init__(
        self,
        env: gymnasium.Env,
        params: ReflexParams | str | Path | None = "soft",
        channels: str = "D",
        enabled: bool = True,
        intent_margin: float = 0.002,
        stale_limit: int | None = 3,
        control_hz: float | None = None,
    ) -> None:
        gymnasium.utils.RecordConstructorArgs.__init__(
            self,
            params=params,
            channels=channels,
            enabled=enabled,
            intent_margin=intent_margin,
            stale_limit=stale_limit,
            control_hz=control_hz,
        )
        gymnasium.ActionWrapper.__init__(self, env)
        inner = env
        while isinstance(inner, gymnasium.Wrapper):
            if isinstance(inner, TactileReflexWrapper):
                warnings.warn(WARN_DOUBLE_WRAP.format(env=type(env.unwrapped).__name__), stacklevel=2)
                break
            inner = inner.env
        base = env.unwrapped
        missing = missing_contract_parts(base)
        if missing:
            raise TypeError(ERR_NO_CONTRACT.format(env=type(base).__name__, missing=", ".join(missing)))
        self.contract: GripperTactileContract = base.gripper_tactile_contract
        self._check_action_space(env)
        if not (
            isinstance(intent_margin, (int, float)) and math.isfinite(intent_margin) and intent_margin >= 0
        ):
            raise ValueError(ERR_MARGIN.format(value=intent_margin))
        if stale_limit is not None and (
            isinstance(stale_limit, bool) or not isinstance(stale_limit, int) or stale_limit < 1
        ):
            raise ValueError(ERR_STALE_LIMIT.format(value=stale_limit))
        self.params: ReflexParams = ReflexParams.resolve(params)
        self.channels = channels
        self.enabled = bool(enabled)
        self.intent_margin = float(intent_margin)
        self.stale_limit = stale_limit
        self.control_hz = self._resolve_control_hz(base, control_hz)
        self._proxies = TactileProxies(self.params)
        self._controller = ReflexController(self.params, channels=channels)
        self._clear_episode()

    # ------------------------------------------------------------------ construction helpers
    def _check_action_space(self, env: gymnasium.Env) -> None:
        c = self.contract
        space = env.action_space
        needed = max(c.arm_dim, c.stroke_index + 1, c.effort_index + 1)
        ok = (
            isinstance(space, gymnasium.spaces.Box)
            and len(space.shape) == 1
            and space.shape[0] >= needed
            and c.stroke_index != c.effort_index
            and c.stroke_index >= c.arm_dim
            and c.effort_index >= c.arm_dim
        )
        if not ok:
            raise TypeError(
                ERR_ACTION_SPACE.format(
                    env=type(env.unwrapped).__name__,
                    arm_dim=c.arm_dim,
                    stroke=c.stroke_index,
                    effort=c.effort_index,
                    space=space,
                )
            )

    @staticmethod
    def _resolve_control_hz(base: Any, control_hz: float | None) -> float:
        hz = check_control_hz(control_hz) if control_hz is not None else control_hz_of(base, default=None)
        if hz is None:
            warnings.warn(
                WARN_NO_CONTROL_HZ.format(env=type(base).__name__, hz=DEFAULT_CONTROL_HZ), stacklevel=3
            )
            hz = DEFAULT_CONTROL_HZ
        return hz

    def _clear_episode(self) -> None:
        self._state = ReflexState.IDLE
        self._p_hold: float | None = None
        self._e_nominal: float | None = None
        self._last_cmd = None
        self._last_sent = (float(self.contract.stroke_range[1]), 0.0)
        self._ref_shape: tuple[int, int] | None = None
        self._ref_frames: tuple[np.ndarray, np.ndarray] | None = None
        self._prev_frames: tuple[np.ndarray, np.ndarray] | None = None
        self._repeats = 0
        self._latest_frames: Any = None
        self._latest_frames_error = ""
        self._latest_measured: Any = None
        self._step = 0
        self._last_fault = ""
        self._record: dict[str, Any] = {}
        self._counters = {
            "n_steps": 0,
            "n_slip": 0,
            "n_release": 0,
            "n_protect": 0,
            "n_slip_frames": 0,
            "n_frozen_slip": 0,
            "n_faults": 0,
            "n_interventions": 0,
            "fn_peak": None,
            "effort_min": None,
            "effort_max": None,
        }

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the env, clear all reflex state and re-take I_ref from the reset frames."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._clear_episode()
        self._proxies.reset()
        self._controller.reset()
        self._fetch_sensing()
        frames, fault, detail = self._validated_frames(self._latest_frames, self._latest_frames_error, None)
        if fault:
            raise RuntimeError(ERR_RESET_FRAMES.format(fault=fault, detail=detail))
        left, right = frames
        self._proxies.set_reference(left, right)
        self._ref_shape = left.shape
        self._ref_frames = (left.copy(), right.copy())
        self._prev_frames = self._ref_frames
        measured, fault = self._validated_measured(self._latest_measured)
        if fault:
            raise RuntimeError(ERR_RESET_GRIPPER.format(value=self._latest_measured))
        lo_p, hi_p = self.contract.stroke_range
        lo_e, hi_e = self.contract.effort_range
        self._last_sent = (
            float(np.clip(measured[0], lo_p, hi_p)),
            float(np.clip(abs(measured[1]), lo_e, hi_e)),
        )
        return obs, info

    def step(self, action):
        """Run one reflex cycle on the latest frames, send the rewritten action, report ``info["reflex"]``."""
        sent = self.action(action)
        obs, reward, terminated, truncated, info = self.env.step(sent)
        self._fetch_sensing()
        info = dict(info)
        info["reflex"] = dict(self._record)
        return obs, reward, terminated, truncated, info

    def action(self, action: Any) -> np.ndarray:
        """The policy's action with the gripper part rewritten by the reflex (arm values untouched)."""
        c = self.contract
        out = np.array(action, dtype=self.action_space.dtype, copy=True)
        if out.shape != self.action_space.shape:
            raise ValueError(ERR_ACTION_SHAPE.format(got=out.shape, expected=self.action_space.shape))
        arm = out[: c.arm_dim]
        if not np.all(np.isfinite(arm)):
            raise ValueError(ERR_ARM_NOT_FINITE.format(arm=arm.tolist()))
        policy = (float(out[c.stroke_index]), float(out[c.effort_index]))

        faults: list[str] = []
        command_ok = self._command_valid(*policy)
        if not command_ok:
            faults.append(FAULT_COMMAND)
        frames, frame_fault, _ = self._validated_frames(
            self._latest_frames, self._latest_frames_error, self._ref_shape
        )
        measured, measured_fault = self._validated_measured(self._latest_measured)
        reading = None
        if not frame_fault:
            frame_fault = self._check_stale(frames)
        if not frame_fault:
            try:
                # I_ref may only follow the image while no grasp is under way
                refresh = not self.enabled or self._state == ReflexState.IDLE
                reading = self._proxies.update(*frames, refresh_reference=refresh)
            except Exception as exc:  # noqa: BLE001 - the safety layer fails closed on any proxy error
                logger.warning("tactile proxies failed (%s); holding the last safe gripper command", exc)
                frame_fault = FAULT_PROXIES
            else:
                frame_fault = _reading_fault(reading)
        faults += [f for f in (frame_fault, measured_fault) if f]
        sensing_ok = not frame_fault and not measured_fault

        cmd = None
        label: str
        if not command_ok:
            sent = self._last_sent
            label = self._state_label()
        elif not self.enabled:
            sent, label = policy, STATE_OFF
        elif not sensing_ok:
            sent, label = self._fail_safe(policy, measured)
        else:
            sent, label, cmd = self._cycle(reading, measured, policy)
            if cmd is not None and cmd.fault:
                faults.append(FAULT_REFLEX)
        sent = self._bounded(sent)
        if sent is None:
            faults.append(FAULT_REFLEX_OUTPUT)
            sent, label = self._last_sent, self._state_label()
        self._last_sent = sent

        out[c.stroke_index] = sent[0]
        out[c.effort_index] = sent[1]
        self._log(policy, sent, label, reading, cmd, measured, faults)
        return out

    # ------------------------------------------------------------------ the reflex cycle
    def _cycle(self, reading: Any, measured: tuple[float, float], policy: tuple[float, float]):
        """One reflex cycle on valid data: intent decoding + the core state machine."""
        p_cmd, e_cmd = policy
        meas_p = measured[0]
        m = self.intent_margin
        state = self._state
        if state == ReflexState.IDLE:
            both_touch = min(reading.left.fn_raw, reading.right.fn_raw) >= self.params.f_stop
            close = e_cmd > 0 and (p_cmd < meas_p - m or (both_touch and p_cmd <= meas_p + m))
            if not close:
                self._controller.step(reading, meas_p, grasp=False)
                return policy, ReflexState.IDLE.name, None
            self._e_nominal = min(e_cmd, self.params.e_max)
            cmd = self._controller.step(reading, meas_p, grasp=True, nominal_effort=self._e_nominal)
        else:
            open_ref = self._p_hold if state == ReflexState.HOLDING and self._p_hold is not None else meas_p
            if e_cmd <= 0 or p_cmd > open_ref + m:
                self._leave_grasp()
                self._controller.step(reading, meas_p, grasp=False)
                return policy, ReflexState.IDLE.name, None
            cmd = self._controller.step(reading, meas_p, grasp=True, nominal_effort=self._e_nominal)
        self._state = cmd.state
        self._last_cmd = cmd
        if cmd.state == ReflexState.HOLDING:
            self._p_hold = cmd.p_hold
        position = float(cmd.position)
        if cmd.state == ReflexState.CLOSING and position <= p_cmd:
            # the policy's stroke is the closing limit: the reflex never closes further than asked.
            # Reached without contact, the grasp ends (IDLE, pass-through) rather than letting the
            # core's target run on below it, which a later lower p_cmd would release as a jump.
            position = p_cmd
            self._leave_grasp()
        return (position, float(cmd.effort)), cmd.state.name, cmd

    def _leave_grasp(self) -> None:
        self._controller.reset()
        self._state = ReflexState.IDLE
        self._p_hold = None
        self._last_cmd = None

    def _fail_safe(self, policy: tuple[float, float], measured: Any) -> tuple[tuple[float, float], str]:
        """Bad sensing: never more squeeze than the last command; a valid open intent still opens."""
        p_last, e_last = self._last_sent
        p_cmd, e_cmd = policy
        if self._state != ReflexState.IDLE:
            ref = self._p_hold if self._p_hold is not None else p_last
            if e_cmd <= 0 or p_cmd > ref + self.intent_margin:
                self._leave_grasp()
        return (max(p_cmd, p_last), min(e_cmd, e_last)), self._state_label()

    def _state_label(self) -> str:
        return STATE_OFF if not self.enabled else self._state.name

    # ------------------------------------------------------------------ validation
    def _command_valid(self, p: float, e: float) -> bool:
        lo_p, hi_p = self.contract.stroke_range
        lo_e, hi_e = self.contract.effort_range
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
        lo_p, hi_p = self.contract.stroke_range
        lo_e, hi_e = self.contract.effort_range
        return float(np.clip(p, lo_p, hi_p)), float(np.clip(e, lo_e, hi_e))

    @staticmethod
    def _validated_frames(frames: Any, error: str, ref_shape: tuple[int, int] | None):
        """(frames, fault code, detail); fault code is "" for a usable pair."""
        if error:
            return None, FAULT_MISSING, error
        if frames is None or not isinstance(frames, (tuple, list)) or len(frames) != 2:
            return None, FAULT_MISSING, f"got {type(frames).__name__}, expected a (left, right) pair"
        left, right = frames
        for side, img in (("left", left), ("right", right)):
            if img is None:
                return None, FAULT_MISSING, f"{side} frame is None"
            if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim != 2 or img.size == 0:
                desc = f"{type(img).__name__} {getattr(img, 'dtype', '')} {getattr(img, 'shape', '')}"
                return None, FAULT_GARBAGE, f"{side} frame is {desc}, expected uint8 (H, W)"
        if left.shape != right.shape:
            return None, FAULT_MISMATCH, f"left {left.shape} vs right {right.shape}"
        if ref_shape is not None and left.shape != ref_shape:
            return None, FAULT_MISMATCH, f"frames {left.shape} vs reference {ref_shape}"
        return (left, right), "", ""

    def _check_stale(self, frames: tuple[np.ndarray, np.ndarray]) -> str:
        prev = self._prev_frames
        same = prev is not None and np.array_equal(prev[0], frames[0]) and np.array_equal(prev[1], frames[1])
        self._repeats = self._repeats + 1 if same else 0
        if not same:
            self._prev_frames = (frames[0].copy(), frames[1].copy())
        if self.stale_limit is not None and self._repeats >= self.stale_limit:
            if self._repeats == self.stale_limit:
                logger.warning(
                    "tactile frames unchanged for %d cycles: camera frozen, failing safe", self._repeats
                )
            return FAULT_FROZEN
        return ""

    @staticmethod
    def _validated_measured(measured: Any) -> tuple[tuple[float, float], str]:
        try:
            p, e = (float(v) for v in measured)
        except (TypeError, ValueError):
            return (_NAN, _NAN), FAULT_GRIPPER_STATE
        if not (math.isfinite(p) and math.isfinite(e)):
            return (p, e), FAULT_GRIPPER_STATE
        return (p, e), ""

    def _fetch_sensing(self) -> None:
        """Keep the env's latest frames and gripper state for the next ``action()``."""
        base = self.env.unwrapped
        try:
            self._latest_frames, self._latest_frames_error = base.tactile_frames(), ""
        except Exception as exc:  # noqa: BLE001 - a camera failure must fail safe, not crash the loop
            logger.warning("tactile_frames() failed: %r", exc)
            self._latest_frames, self._latest_frames_error = None, repr(exc)
        try:
            self._latest_measured = base.gripper_state()
        except Exception as exc:  # noqa: BLE001 - a dead link must fail safe, not crash the loop
            logger.warning("gripper_state() failed: %r", exc)
            self._latest_measured = None

    # ------------------------------------------------------------------ telemetry
    def _slip_flags(self, reading: Any) -> tuple[bool, bool]:
        """Eq. (7) contact-gated slip per sensor (for logging in every mode)."""
        if reading is None:
            return False, False
        th = self.params.theta_s
        return tuple(bool(s.in_contact and s.sy_raw >= th) for s in (reading.left, reading.right))

    def _log(self, policy, sent, label, reading, cmd, measured, faults) -> None:
        k = self._counters
        fired = tuple(cmd.fired) if cmd is not None else ()
        slip = self._slip_flags(reading)
        intervened = (
            abs(sent[0] - policy[0]) > 1e-9
            or abs(sent[1] - policy[1]) > 1e-6
            or not (math.isfinite(policy[0]) and math.isfinite(policy[1]))
        )
        k["n_steps"] += 1
        k["n_slip"] += "slip" in fired
        k["n_release"] += "release" in fired
        k["n_protect"] += "protect" in fired
        k["n_slip_frames"] += any(slip)
        frozen_slip = label == STATE_FROZEN and any(slip)
        k["n_frozen_slip"] += frozen_slip
        k["n_faults"] += bool(faults)
        fault = "+".join(faults)
        if fault and fault != self._last_fault:
            logger.warning("reflex fail-safe (%s): gripper held at no more squeeze than %s", fault, sent)
        self._last_fault = fault
        k["n_interventions"] += intervened
        proxies = _proxy_fields(reading)
        fns = [v for v in (proxies["fn_raw_l"], proxies["fn_raw_r"], k["fn_peak"]) if v is not None]
        k["fn_peak"] = max(fns) if fns else None
        grasping = label in (ReflexState.HOLDING.name, STATE_FROZEN) or (
            label == STATE_OFF and bool(proxies["dual_contact"])
        )
        if grasping:
            e = float(sent[1])
            k["effort_min"] = e if k["effort_min"] is None else min(k["effort_min"], e)
            k["effort_max"] = e if k["effort_max"] is None else max(k["effort_max"], e)

        def opt(v: Any) -> float | None:
            return None if v is None else float(v)

        self._record = {
            "step": self._step,
            "t": self._step / self.control_hz,
            "state": label,
            "channels": self.channels,
            "enabled": self.enabled,
            "fired": fired,
            "intervened": bool(intervened),
            "fault": fault,
            "policy_cmd": (float(policy[0]), float(policy[1])),
            "sent_cmd": (float(sent[0]), float(sent[1])),
            "measured": (float(measured[0]), float(measured[1])),
            "proxies": proxies,
            "slip": slip,
            "frozen_slip": bool(frozen_slip),
            "dcy": opt(getattr(cmd, "dcy", None)),
            "cop_ref": opt(getattr(cmd, "cop_ref", None)),
            "p_hold": opt(self._p_hold),
            "slip_tightening": opt(getattr(cmd, "slip_tightening", None)),
            "e_nominal": opt(self._e_nominal),
            **self._extra_record(),
            **k,
        }
        self._step += 1

    def _extra_record(self) -> dict[str, Any]:
        """Hook for subclasses to add fields to ``info["reflex"]``."""
        return {}

    def close(self) -> None:
        """Close the env and stop the proxies' worker threads."""
        self._proxies.close()
        super().close()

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
                self._prev_frames = None

    @property
    def reflex_info(self) -> dict[str, Any]:
        """The latest ``info["reflex"]`` record (a copy)."""
        return dict(self._record)


def _reading_fault(reading: Any) -> str:
    """Fault code of a ``ProxyReading`` the controller must not act on ("" when usable)."""
    if not reading.valid:
        return FAULT_GARBAGE
    values = (
        reading.left.fn_raw,
        reading.right.fn_raw,
        reading.left.sy_raw,
        reading.right.sy_raw,
        reading.fn_ema_max,
        reading.sy_ema_max,
    )
    if not all(math.isfinite(v) for v in values):
        return FAULT_GARBAGE
    return ""


def _proxy_fields(reading: Any) -> dict[str, Any]:
    """Flat per-sensor proxy values of a ``ProxyReading`` (None where undefined)."""
    if reading is None:
        nan = None
        return {
            "fn_raw_l": nan, "fn_raw_r": nan, "fn_ema_max": nan,
            "sy_raw_l": nan, "sy_raw_r": nan, "sy_ema_max": nan,
            "cop_y_l": nan, "cop_y_r": nan, "cop_y_mean": nan,
            "support_l": 0, "support_r": 0, "contact_l": False, "contact_r": False, "dual_contact": False,
        }  # fmt: skip

    def cop_y(s: Any) -> float:
        return None if s.cop is None else float(s.cop[1])

    left, right = reading.left, reading.right
    return {
        "fn_raw_l": float(left.fn_raw),
        "fn_raw_r": float(right.fn_raw),
        "fn_ema_max": float(reading.fn_ema_max),
        "sy_raw_l": float(left.sy_raw),
        "sy_raw_r": float(right.sy_raw),
        "sy_ema_max": float(reading.sy_ema_max),
        "cop_y_l": cop_y(left),
        "cop_y_r": cop_y(right),
        "cop_y_mean": None if reading.cop_y_mean is None else float(reading.cop_y_mean),
        "support_l": int(left.support),
        "support_r": int(right.support),
        "contact_l": bool(left.in_contact),
        "contact_r": bool(right.in_contact),
        "dual_contact": bool(reading.dual_contact),
    }
