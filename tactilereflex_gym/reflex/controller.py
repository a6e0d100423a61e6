"""IDLE / CLOSING / HOLDING state machine with the three reflex channels (paper Algorithm 1).

In HOLDING, per cycle: background CoP tracking; R2 anti-slip (raw S_y per sensor, contact gate)
or else R3 weight-adaptive release (dual contact, CoP reference initialised, quiet EMA shear,
dC_y < theta_c); then R1 force-protect (EMA max F_n > F_lim), which can override both.
Effort is clamped to [e_floor, e_max] (e_floor: e_init, or the policy's nominal effort at grasp
start), stroke to [p_min, p_hold]; force-protect alone may go below a nominal effort above e_init,
down to e_init, so a policy that asks for too hard a grip is still overridden.

Fails closed: an invalid reading (None: dead link; implausible frames; non-finite values) or a
non-finite measured stroke never tightens the grip; the last command is held and
``ReflexCommand.fault`` says why.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from enum import Enum
from typing import Any

from tactilereflex_gym.reflex.params import ReflexParams
from tactilereflex_gym.reflex.proxies import ProxyReading

CHANNEL_SETS: dict[str, tuple[str, ...]] = {
    "A": ("slip",),
    "B": ("slip", "protect"),
    "C": ("slip", "release"),
    "D": ("slip", "release", "protect"),
}
"""Ablation configurations of paper Table III (``tab:ablation``)."""

ERR_CHANNELS = "unknown channel set {value!r}: choose one of {choices} (A slip, B slip+protect, C slip+release, D full)"
ERR_NOMINAL_EFFORT = "nominal_effort={value!r} must be a finite effort in [0, e_max={e_max}] counts"
ERR_READING_TYPE = "step() needs a ProxyReading from TactileProxies.update() (or None for a dead sensor link), got {kind}"

FAULT_NO_READING = "no tactile reading (sensor link down): holding the last command"
FAULT_INVALID_READING = "implausible tactile frame(s): holding the last command"
FAULT_NONFINITE = "non-finite proxy value: holding the last command"
FAULT_POSITION = "measured stroke position is not finite: not closing"


class ReflexState(str, Enum):
    IDLE = "IDLE"
    CLOSING = "CLOSING"
    HOLDING = "HOLDING"


@dataclass(frozen=True)
class ReflexCommand:
    """One cycle's gripper command and everything a log or plot needs."""

    effort: float
    """Effort counts to send."""
    position: float
    """Stroke position to send (m)."""
    state: ReflexState
    fired: tuple[str, ...]
    """Channels that acted this cycle, in evaluation order ("slip" | "release", then "protect")."""
    slip: tuple[bool, bool] = (False, False)
    """Per-sensor slip detection (L, R) of eq. (8), whether or not R2 is enabled."""
    dcy: float | None = None
    """dC_y = C_y_hat - C_y_bar (px), after background tracking; None without dual contact."""
    cop_ref: float | None = None
    """C_y_bar (px) after this cycle's updates."""
    p_hold: float | None = None
    slip_tightening: float = 0.0
    """Current anti-slip stroke reduction below p_hold (m), <= dp_max."""
    reading: ProxyReading | None = None
    fault: str | None = None
    e_floor: float | None = None
    """Effort floor of this grasp (e_init, or the nominal effort given at grasp start); only
    force-protect goes below it (down to e_init)."""

    def to_dict(self) -> dict[str, Any]:
        """Flat JSON-able dict for logs (proxy values prefixed as in ``ProxyReading.to_dict``)."""
        out: dict[str, Any] = {
            "effort": self.effort,
            "position": self.position,
            "state": self.state.value,
            "fired": list(self.fired),
            "slip_left": self.slip[0],
            "slip_right": self.slip[1],
            "dcy": self.dcy,
            "cop_ref": self.cop_ref,
            "p_hold": self.p_hold,
            "slip_tightening": self.slip_tightening,
            "fault": self.fault,
            "e_floor": self.e_floor,
        }
        if self.reading is not None:
            out.update(self.reading.to_dict())
        return out


def _finite(*values: float | None) -> bool:
    return all(v is None or math.isfinite(v) for v in values)


def reading_fault(reading: ProxyReading | None) -> str | None:
    """Why the controller must not act on ``reading`` (a ``FAULT_*`` text), or None when it may.

    Raises ``TypeError`` for anything that is neither a ``ProxyReading`` nor None.
    """
    if reading is None:
        return FAULT_NO_READING
    if not isinstance(reading, ProxyReading):
        raise TypeError(ERR_READING_TYPE.format(kind=type(reading).__name__))
    if not reading.valid:
        return FAULT_INVALID_READING
    lt, rt = reading.left, reading.right
    # per sensor as well as the aggregates: an aggregate taken with Python's max() can hide a NaN
    if not _finite(lt.fn_raw, rt.fn_raw, lt.sy_raw, rt.sy_raw, reading.fn_ema_max, reading.sy_ema_max,
                   reading.cop_y_mean, lt.fn_ema, rt.fn_ema, lt.sy_ema, rt.sy_ema):
        return FAULT_NONFINITE
    return None


def slip_flags(reading: ProxyReading, theta_s: float) -> tuple[bool, bool]:
    """Per-sensor slip (L, R) of eq. (8): raw S_y at or above ``theta_s`` on a sensor in contact."""
    return tuple(bool(s.in_contact and s.sy_raw >= theta_s) for s in (reading.left, reading.right))


class ReflexController:
    """Algorithm 1. ``channels`` is an ablation set name (A-D) or an iterable of channel names."""

    def __init__(self, params: ReflexParams | None = None, channels: str | tuple[str, ...] = "D") -> None:
        self.params = params if params is not None else ReflexParams()
        if isinstance(channels, str):
            if channels not in CHANNEL_SETS:
                raise ValueError(ERR_CHANNELS.format(value=channels, choices=sorted(CHANNEL_SETS)))
            self.channels = CHANNEL_SETS[channels]
        else:
            chans = tuple(channels)
            if not chans or any(c not in CHANNEL_SETS["D"] for c in chans):
                raise ValueError(ERR_CHANNELS.format(value=channels, choices=sorted(CHANNEL_SETS)))
            self.channels = chans
        self.reset()

    def reset(self) -> None:
        """Back to IDLE, forgetting the grasp (p_hold, CoP reference, effort)."""
        p = self.params
        self.state = ReflexState.IDLE
        self.effort = p.e_init
        self.position = p.p_open
        self.e_floor = p.e_init
        self.p_hold: float | None = None
        self.cop_ref: float | None = None

    # ----------------------------------------------------------------- helpers
    def _cmd(self, fired=(), slip=(False, False), dcy=None, reading=None, fault=None) -> ReflexCommand:
        tight = 0.0 if self.p_hold is None else max(0.0, self.p_hold - self.position)
        return ReflexCommand(
            effort=self.effort,
            position=self.position,
            state=self.state,
            fired=tuple(fired),
            slip=slip,
            dcy=dcy,
            cop_ref=self.cop_ref,
            p_hold=self.p_hold,
            slip_tightening=tight,
            reading=reading,
            fault=fault,
            e_floor=self.e_floor,
        )

    # ----------------------------------------------------------------- step
    def step(
        self,
        reading: ProxyReading | None,
        measured_position: float,
        grasp: bool = True,
        nominal_effort: float | None = None,
        measured_effort: float | None = None,
    ) -> ReflexCommand:
        """One control cycle. ``grasp=False`` returns to IDLE (the caller passes its own command).

        ``measured_effort`` (the gripper's reported effort) is not used by Algorithm 1; the improved
        controller (:mod:`tactilereflex_gym.reflex.robust`) reads it."""
        p = self.params
        fault = reading_fault(reading)
        if not grasp:
            self.reset()
            return self._cmd(reading=reading, fault=fault)
        if self.state is ReflexState.IDLE:
            if nominal_effort is not None:
                if not (isinstance(nominal_effort, numbers.Real) and not isinstance(nominal_effort, bool)
                        and math.isfinite(nominal_effort)
                        and 0 <= nominal_effort <= p.e_max):
                    raise ValueError(ERR_NOMINAL_EFFORT.format(value=nominal_effort, e_max=p.e_max))
            if not math.isfinite(measured_position):
                return self._cmd(reading=reading, fault=FAULT_POSITION)
            self.state = ReflexState.CLOSING
            self.e_floor = p.e_init if nominal_effort is None else float(nominal_effort)
            self.effort = self.e_floor
            self.position = min(max(float(measured_position), p.p_min), p.p_open)
        if self.state is ReflexState.CLOSING:
            return self._closing(reading, measured_position, fault)
        return self._holding(reading, fault)

    def _closing(self, reading: ProxyReading | None, measured_position: float, fault: str | None) -> ReflexCommand:
        p = self.params
        if fault is not None:
            return self._cmd(reading=reading, fault=fault)  # hold the stroke, do not close further
        assert reading is not None
        if min(reading.left.fn_raw, reading.right.fn_raw) >= p.f_stop:
            if not math.isfinite(measured_position):
                return self._cmd(reading=reading, fault=FAULT_POSITION)
            self.state = ReflexState.HOLDING
            self.p_hold = min(max(float(measured_position), p.p_min), p.p_open)
            self.position = self.p_hold
            self.effort = self.e_floor
            self.cop_ref = reading.cop_y_mean
            return self._cmd(reading=reading)
        self.position = max(self.position - p.close_step, p.p_min)
        return self._cmd(reading=reading)

    def _track_cop(self, cy: float | None) -> float | None:
        """Advance the slow CoP reference with ``cy`` and return dC_y (None without a CoP, and on
        the frame that initialises the reference)."""
        if cy is None:
            return None
        if self.cop_ref is None:
            self.cop_ref = cy  # initialised now; release needs it tracked from the next frame
            return None
        a = self.params.alpha_bg
        self.cop_ref = (1 - a) * self.cop_ref + a * cy
        return cy - self.cop_ref

    def _holding(self, reading: ProxyReading | None, fault: str | None) -> ReflexCommand:
        p = self.params
        assert self.p_hold is not None
        if fault is not None:
            return self._cmd(reading=reading, fault=fault)
        assert reading is not None
        cy = reading.cop_y_mean
        dcy = self._track_cop(cy)
        slip = slip_flags(reading, p.theta_s)
        e, pos = self.effort, self.position
        # R1 may have taken the effort below a nominal effort above e_init: only R2 raises it again
        floor = min(self.e_floor, e)
        fired: list[str] = []
        if (slip[0] or slip[1]) and "slip" in self.channels:
            e = min(e + p.de_slip, p.e_max)
            # the tightening budget is measured from p_hold, so loosening by R1/R3 frees it again
            pos = max(pos - p.dp_slip, p.p_min, self.p_hold - p.dp_max)
            pos = min(pos, self.position)  # never loosen through the budget clamp
            fired.append("slip")
        elif (
            "release" in self.channels
            and reading.dual_contact
            and dcy is not None
            and reading.sy_ema_max < p.theta_q
            and dcy < p.theta_c
        ):
            e = max(e - p.de_rel, floor)
            pos = min(pos + p.dp_rel, self.p_hold)
            assert cy is not None and self.cop_ref is not None
            self.cop_ref = (1 - p.alpha_rel) * self.cop_ref + p.alpha_rel * cy
            fired.append("release")
        if "protect" in self.channels and reading.fn_ema_max > p.f_lim:
            # a policy's nominal effort above e_init is an intent, not a licence to crush: R1 may go
            # below it, down to e_init (the paper's floor), while F_n stays over the limit
            floor = min(floor, p.e_init)
            e = max(e - p.de_prot, floor)
            pos = min(pos + p.dp_prot, self.p_hold)
            fired.append("protect")
        self.effort = min(max(e, floor), p.e_max)
        self.position = min(max(pos, p.p_min), self.p_hold)
        return self._cmd(fired=fired, slip=slip, dcy=dcy, reading=reading)
