"""TactileReflex as a ``gymnasium.ActionWrapper`` beneath any policy (paper Sec. II-C, III).

The policy keeps the arm and states a grasp intent with a nominal effort. The wrapper is an
adapter: it slices the gripper command out of the action, hands it with the env's latest tactile
frames and gripper state to the :class:`~tactilereflex_gym.reflex.supervisor.GraspSupervisor` (the
one state machine: intent decoding, IDLE / CLOSING / HOLDING, fail-safe, counters), writes the
supervisor's command back and reports its record as ``info["reflex"]``. See ``docs/wrapper.md``.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable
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
from tactilereflex_gym.reflex import ReflexParams
from tactilereflex_gym.reflex.faults import FAULT_GRIPPER_STATE
from tactilereflex_gym.reflex.hold import HoldStrategy
from tactilereflex_gym.reflex.sensing import SensingError
from tactilereflex_gym.reflex.supervisor import GraspSupervisor
from tactilereflex_gym.wrappers.safety_cost import add_safety_info, yield_force_of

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
WARN_DOUBLE_WRAP = (
    "{env} is already wrapped by a TactileReflexWrapper: two reflexes in series would each rewrite the "
    "gripper command; wrap the env once"
)
ERR_NO_PARAMS = (
    "no reflex parameters given and {env} ships no calibration for its tactile sensors: thresholds come "
    "from the noise-statistics calibration of the sensors in use. Pass params= a calibration file "
    "(`tactilereflex calibrate`; on the robot `tactilereflex calibrate --real`), or a preset name "
    "('soft'/'hard': the paper's Table V from its MC-Tac sensors) to opt into those explicitly"
)
WARN_NO_CONTROL_HZ = (
    "{env} has no `control_hz` (nor `control_dt`) attribute; assuming {hz} Hz for telemetry time stamps and hold durations "
    "(pass control_hz= to the wrapper to silence this)"
)


class TactileReflexWrapper(gymnasium.ActionWrapper, gymnasium.utils.RecordConstructorArgs):
    """Route every gripper command of any policy through the TactileReflex grasp supervisor.

    Args:
        env: an env whose unwrapped instance declares the gripper/tactile contract
            (:mod:`tactilereflex_gym.contract`).
        params: a calibration (``ReflexParams`` or a parameters file), or a preset name
            (``"soft"``/``"hard"``: the paper's Table V, measured on its MC-Tac sensors, an explicit
            choice). ``None`` (default): the env's own calibration (``default_reflex_params()``; the
            MuJoCo envs ship one per cup and resolution); an env without one (the real robot) is
            refused with :data:`ERR_NO_PARAMS`.
        channels: reflex channel set ``"A"`` (slip), ``"B"`` (+protect), ``"C"`` (+release), ``"D"`` (all).
        enabled: ``False`` gives pass-through: the policy's command is sent unchanged but the proxies
            are still computed and logged, so comparisons share one code path.
        intent_margin: how far (m) the commanded stroke must lie below the measured opening (close
            intent) or above the hold position (open intent) to count as an intent.
        stale_limit: bit-identical consecutive frame pairs tolerated before the camera is taken as
            frozen (fail-safe); ``None`` disables the check (noise-free simulated sensors).
        control_hz: control rate; defaults to the env's ``control_hz`` (or ``1 / control_dt``) attribute.
        hold: builds the supervisor's hold strategy from the control rate (Hz); default Algorithm 1
            for the whole grasp (:class:`FrozenEffortWrapper` passes the frozen-effort baseline).
    """

    def __init__(
        self,
        env: gymnasium.Env,
        params: ReflexParams | str | Path | None = None,
        channels: str = "D",
        enabled: bool = True,
        intent_margin: float = 0.002,
        stale_limit: int | None = 3,
        control_hz: float | None = None,
        hold: Callable[[float], HoldStrategy] | None = None,
    ) -> None:
        gymnasium.utils.RecordConstructorArgs.__init__(
            self,
            params=params,
            channels=channels,
            enabled=enabled,
            intent_margin=intent_margin,
            stale_limit=stale_limit,
            control_hz=control_hz,
            **({} if hold is None else {"hold": hold}),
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
        self.control_hz = self._resolve_control_hz(base, control_hz)
        self.supervisor = GraspSupervisor(
            self._resolve_params(base, params),
            channels,
            stroke_range=self.contract.stroke_range,
            effort_range=self.contract.effort_range,
            enabled=enabled,
            intent_margin=intent_margin,
            stale_limit=stale_limit,
            hold=None if hold is None else hold(self.control_hz),
        )
        self._latest_frames: Any = None
        self._latest_frames_error = ""
        self._latest_measured: Any = None
        self._record: dict[str, Any] = {}

    # ------------------------------------------------------------------ configuration (the supervisor's)
    @property
    def params(self) -> ReflexParams:
        """The supervisor's reflex parameters."""
        return self.supervisor.params

    @property
    def channels(self) -> str:
        """The reflex channel set as given (``"A"``-``"D"``)."""
        return self.supervisor.channels

    @property
    def enabled(self) -> bool:
        """False in pass-through mode (state OFF)."""
        return self.supervisor.enabled

    @property
    def intent_margin(self) -> float:
        """Stroke margin (m) of the close and open intents."""
        return self.supervisor.intent_margin

    @property
    def stale_limit(self) -> int | None:
        """Bit-identical frame repeats tolerated before the fail-safe (None: no check)."""
        return self.supervisor.stale_limit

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
    def _resolve_params(base: Any, params: ReflexParams | str | Path | None) -> ReflexParams | str | Path:
        if params is not None:
            return params
        default = getattr(base, "default_reflex_params", None)
        found = default() if callable(default) else None
        if found is None:
            raise ValueError(ERR_NO_PARAMS.format(env=type(base).__name__))
        return found

    @staticmethod
    def _resolve_control_hz(base: Any, control_hz: float | None) -> float:
        hz = check_control_hz(control_hz) if control_hz is not None else control_hz_of(base, default=None)
        if hz is None:
            warnings.warn(
                WARN_NO_CONTROL_HZ.format(env=type(base).__name__, hz=DEFAULT_CONTROL_HZ), stacklevel=3
            )
            hz = DEFAULT_CONTROL_HZ
        return hz

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the env, clear all reflex state and re-take I_ref from the reset frames."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._record = {}
        self._fetch_sensing()
        try:
            self.supervisor.reset(self._latest_frames, self._latest_measured, self._latest_frames_error)
        except SensingError as exc:
            if exc.fault == FAULT_GRIPPER_STATE:
                raise RuntimeError(ERR_RESET_GRIPPER.format(value=self._latest_measured)) from exc
            raise RuntimeError(ERR_RESET_FRAMES.format(fault=exc.fault, detail=exc.detail)) from exc
        return obs, info

    def step(self, action):
        """Run one reflex cycle on the latest frames, send the rewritten action, report ``info["reflex"]``."""
        sent = self.action(action)
        obs, reward, terminated, truncated, info = self.env.step(sent)
        self._fetch_sensing()
        info = dict(info)
        info["reflex"] = dict(self._record)
        params = self.supervisor.params
        # the yield is drawn per episode (domain randomisation): read it each step
        add_safety_info(info, self._record, yield_force_of(self.env), params.f_lim, params.e_lim)
        return obs, reward, terminated, truncated, info

    def action(self, action: Any) -> np.ndarray:
        """The policy's action with the gripper part rewritten by the supervisor (arm values untouched)."""
        c = self.contract
        out = np.array(action, dtype=self.action_space.dtype, copy=True)
        if out.shape != self.action_space.shape:
            raise ValueError(ERR_ACTION_SHAPE.format(got=out.shape, expected=self.action_space.shape))
        arm = out[: c.arm_dim]
        if not np.all(np.isfinite(arm)):
            raise ValueError(ERR_ARM_NOT_FINITE.format(arm=arm.tolist()))
        policy = (float(out[c.stroke_index]), float(out[c.effort_index]))
        cycle = self.supervisor.step(policy, self._latest_frames, self._latest_measured)
        out[c.stroke_index], out[c.effort_index] = cycle.sent
        self._record = {"step": cycle.step, "t": cycle.step / self.control_hz, **cycle.to_record()}
        return out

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

    def close(self) -> None:
        """Close the env and stop the supervisor's worker threads."""
        self.supervisor.close()
        super().close()

    @property
    def reflex_info(self) -> dict[str, Any]:
        """The latest ``info["reflex"]`` record (a copy)."""
        return dict(self._record)
