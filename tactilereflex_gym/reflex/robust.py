"""The improved controller ("R"): Algorithm 1 plus an image-independent squeeze ceiling and co-fire hold.

Configs A-D (:class:`~tactilereflex_gym.reflex.controller.ReflexController`) stay exactly the paper's
Algorithm 1 and the default. The improved controller is selected by name beside them
(``channels="R"`` in the wrapper and supervisor). On the current simulator R is worse than D on
the stress suite (docs/robust.md): its commanded squeeze bound, calibrated from the *measured*
static-hold squeeze, is a tenth of a millimetre on a rigid cup and lets the grip press with about
1 N, so it drops it. Use D. Its parts, and the ablation names that run other combinations:

* ``squeeze`` (in ``R``; alone: ``Rs``): the stroke is never commanded deeper than ``squeeze_lim``
  below the closing stop (p_hold). F_n is only as good as the contact the policy makes (an
  off-centre or tilted grasp reads a fraction of a centred one's F_n at the same force), and an arm
  that shakes the cup shears the gel as a slip would, so anti-slip walks the effort to e_max while
  F_n stays under F_lim and force-protect never takes it back. The Piper's gripper is a position
  servo with an effort limit: bounding the commanded squeeze bounds the force through the cup
  wall's own stiffness, whatever the image reads. ``squeeze_lim`` is the calibration's static
  hold, like F_lim: P99.9 of (stroke at the closing stop - measured stroke) over its static-hold
  frames (:func:`tactilereflex_gym.reflex.calibration.calibrate_thresholds`); nothing is typed in.
* ``cofire`` (in ``R``): when anti-slip (R2) and force-protect (R1) fire in the same cycle, neither
  moves the effort or the stroke. Algorithm 1 lets R1 win (net ``de_slip - de_prot``), which at
  90 ml walks the grip down while the cup pivots (the saw-tooth is mostly such co-fires, not an
  alternation). With the squeeze bound carrying the no-crush guarantee physically, a co-fire is
  no reason to let a slipping cup go; R1 alone still lowers the effort and R2 alone still raises
  it, exactly as in Algorithm 1.
* ``arbitration`` (ablation ``Rsa``, ``Re``, ``Ra``): force-protect right after an anti-slip raise
  takes back that raise (``de_slip``) instead of ``de_prot`` (ends a slip / protect alternation).
  Evaluated and not kept: the alternation is rare; the co-fire is what matters.
* ``effort`` (ablation ``Re``): the commanded effort never exceeds ``e_lim`` (P99.9 of the measured
  effort over the static hold) and an EMA of the measured effort above it lowers the effort as
  force-protect would. Evaluated and not kept: the static hold's effort is below what heavier
  pours and off-centre grasps need.

Inputs beyond Algorithm 1's: the measured stroke (Algorithm 1 already takes it for p_hold) and,
for ``effort``, the measured effort; both are ``gripper_state()`` of every env, the real Piper's
CAN feedback included, under the supervisor's fail-safe when missing, stale or garbage.
"""

from __future__ import annotations

import math

from tactilereflex_gym.reflex.controller import (
    CHANNEL_SETS,
    ERR_CHANNELS,
    ReflexCommand,
    ReflexController,
    slip_flags,
)
from tactilereflex_gym.reflex.params import ReflexParams
from tactilereflex_gym.reflex.proxies import ProxyReading

COMPONENTS = ("effort", "squeeze", "arbitration", "cofire")
"""What the improved controller adds to Algorithm 1 (module docstring)."""

ROBUST_VARIANTS: dict[str, tuple[str, ...]] = {
    "R": ("squeeze", "cofire"),
    "Rs": ("squeeze",),
    "Rsa": ("squeeze", "arbitration"),
    "Re": ("effort", "arbitration"),
    "Ra": ("arbitration",),
}
"""Improved-controller names beside configs A-D: ``R`` (what was kept: squeeze bound and co-fire hold)
and the ablation's variants (module docstring). All run the full channel set D."""

CONTROLLER_NAMES = (*CHANNEL_SETS, *ROBUST_VARIANTS)
"""Every name the supervisor / wrapper accept as ``channels``."""

ERR_NOT_CALIBRATED = (
    "controller {name!r} needs the calibrated grip ceiling ({missing}) in its reflex parameters: thresholds come "
    "from the calibration, never typed in. Recalibrate with this version (`tactilereflex calibrate`, which "
    "records the gripper state) and load that params.json"
)
ERR_COMPONENTS = "unknown improved-controller component(s) {bad}: choose from {choices}"

FIRED_CEILING = "ceiling"
"""Name in ``fired`` of a cycle where the image-independent ceiling lowered the effort."""


def uncalibrated_ceiling(params: ReflexParams) -> list[str]:
    """Names of the grip-ceiling thresholds ``params`` lacks (empty when calibrated)."""
    return [n for n in ("e_lim", "squeeze_lim") if getattr(params, n) is None]


class RobustReflexController(ReflexController):
    """Algorithm 1 (channels D) with the ``components`` of :data:`COMPONENTS` (module docstring)."""

    def __init__(self, params: ReflexParams | None = None, components: tuple[str, ...] = ROBUST_VARIANTS["R"],
                 name: str = "R") -> None:
        bad = [c for c in components if c not in COMPONENTS]
        if bad:
            raise ValueError(ERR_COMPONENTS.format(bad=bad, choices=COMPONENTS))
        params = params if params is not None else ReflexParams()
        need = [n for c, n in (("effort", "e_lim"), ("squeeze", "squeeze_lim")) if c in components]
        missing = [n for n in uncalibrated_ceiling(params) if n in need]
        if missing:
            raise ValueError(ERR_NOT_CALIBRATED.format(name=name, missing=", ".join(missing)))
        self.components = tuple(components)
        self.name = name
        super().__init__(params, channels="D")

    def reset(self) -> None:
        super().reset()
        self._raised = False
        self._effort_ema: float | None = None
        self._measured_position = math.nan
        self._measured_effort: float | None = None

    def step(self, reading: ProxyReading | None, measured_position: float, grasp: bool = True,
             nominal_effort: float | None = None, measured_effort: float | None = None) -> ReflexCommand:
        self._measured_position = float(measured_position)
        self._measured_effort = None if measured_effort is None else abs(float(measured_effort))
        return super().step(reading, measured_position, grasp=grasp, nominal_effort=nominal_effort)

    def _grip_over_ceiling(self) -> bool:
        """The gripper's report says the grip is beyond the calibrated static hold."""
        p = self.params
        over = False
        if "effort" in self.components:
            e = self._measured_effort
            if e is not None and math.isfinite(e):
                self._effort_ema = e if self._effort_ema is None else (1 - p.alpha) * self._effort_ema + p.alpha * e
            over = self._effort_ema is not None and self._effort_ema > p.e_lim
        return bool(over)

    def _closing(self, reading: ProxyReading | None, measured_position: float, fault: str | None) -> ReflexCommand:
        if "effort" in self.components and self.e_floor > self.params.e_lim:
            # a policy's nominal effort above the ceiling is refused from the first closing cycle
            self.e_floor = self.params.e_lim
            self.effort = min(self.effort, self.params.e_lim)
        return super()._closing(reading, measured_position, fault)

    def _holding(self, reading: ProxyReading | None, fault: str | None) -> ReflexCommand:
        p = self.params
        assert self.p_hold is not None
        if fault is not None:
            return self._cmd(reading=reading, fault=fault)
        assert reading is not None
        clamp_effort, clamp_squeeze = "effort" in self.components, "squeeze" in self.components
        cy = reading.cop_y_mean
        dcy = self._track_cop(cy)
        slip = slip_flags(reading, p.theta_s)
        e, pos = self.effort, self.position
        floor = min(self.e_floor, e)
        e_top = min(p.e_max, p.e_lim) if clamp_effort else p.e_max
        fired: list[str] = []
        raised = False
        if slip[0] or slip[1]:
            raised = e < e_top
            e = min(e + p.de_slip, e_top)
            pos = max(pos - p.dp_slip, p.p_min, self.p_hold - p.dp_max)
            pos = min(pos, self.position)
            fired.append("slip")
        elif (reading.dual_contact and dcy is not None and reading.sy_ema_max < p.theta_q and dcy < p.theta_c):
            e = max(e - p.de_rel, floor)
            pos = min(pos + p.dp_rel, self.p_hold)
            assert cy is not None and self.cop_ref is not None
            self.cop_ref = (1 - p.alpha_rel) * self.cop_ref + p.alpha_rel * cy
            fired.append("release")
        protect = reading.fn_ema_max > p.f_lim
        over = clamp_effort and self._grip_over_ceiling()
        if protect and (slip[0] or slip[1]) and not over and "cofire" in self.components:
            # R1 and R2 in one cycle: lowering would let a slipping cup go, raising would press on
            # past F_lim; neither acts on the effort, and the squeeze bound caps the force
            e, pos = self.effort, self.position
            fired.append("protect")
        elif protect or over:
            floor = min(floor, p.e_init)
            # after a raise the conflict is settled by taking that raise back, not by more (saw-tooth)
            undo = "arbitration" in self.components and self._raised and not raised
            e = max(e - (p.de_slip if undo else p.de_prot), floor)
            pos = min(pos + p.dp_prot, self.p_hold)
            fired.append("protect" if protect else FIRED_CEILING)
        if clamp_effort:
            e = min(e, p.e_lim)
        if clamp_squeeze:
            # the stroke bounds the force through the wall's own stiffness, whatever the image reads
            pos = max(pos, self.p_hold - p.squeeze_lim)
        self._raised = raised
        self.effort = min(max(e, floor), p.e_max)
        self.position = min(max(pos, p.p_min), self.p_hold)
        return self._cmd(fired=fired, slip=slip, dcy=dcy, reading=reading)


def make_controller(params: ReflexParams, channels: str | tuple[str, ...] = "D") -> ReflexController:
    """The controller a name selects: A-D (or a channel tuple) -> Algorithm 1; a name of
    :data:`ROBUST_VARIANTS` (``R``, ``Rsa``, ``Re``, ``Ra``) -> the improved controller."""
    if isinstance(channels, str) and channels in ROBUST_VARIANTS:
        return RobustReflexController(params, ROBUST_VARIANTS[channels], name=channels)
    if isinstance(channels, str) and channels not in CHANNEL_SETS:
        raise ValueError(ERR_CHANNELS.format(value=channels, choices=list(CONTROLLER_NAMES)))
    return ReflexController(params, channels=channels)
