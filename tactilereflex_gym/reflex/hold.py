"""Hold strategies of the grasp supervisor: what replaces Algorithm 1 while a grasp is held.

The supervisor asks its strategy each cycle of a grasp whether a fixed command is in force
(the supervisor is then FROZEN: that command is sent and the controller is not stepped), and
shows it every reflex cycle it ran. :class:`ReflexHold` never freezes (the reflex acts
throughout); :class:`FrozenHold` is the paper's Phase 3 "no reflex" baseline.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

from tactilereflex_gym.reflex.controller import ReflexState

ERR_HOLD_STEPS = "hold_steps={value!r} must be an integer >= 1 (reflex HOLDING cycles before the freeze)"
ERR_HOLD_S = "hold_s={value!r} must be a finite number of seconds > 0"
ERR_HOLD_RATE = "control_hz={value!r}: the hold time needs a finite control rate > 0 (cycles per second)"


class HoldStrategy(Protocol):
    """What a :class:`~tactilereflex_gym.reflex.supervisor.GraspSupervisor` sends while it holds."""

    def reset(self) -> None:
        """Forget the grasp (the grasp ended, or a new episode)."""

    def frozen_command(self) -> tuple[float, float] | None:
        """The (stroke, effort) that replaces Algorithm 1 from now on, or None while the reflex acts."""

    def observe(self, state: ReflexState, sent: tuple[float, float]) -> None:
        """One reflex cycle ran: the controller's ``state`` after it and the command it produced."""

    def record(self) -> dict[str, Any]:
        """Extra fields for the cycle's record (``info["reflex"]``); empty when there are none."""


class ReflexHold:
    """Algorithm 1 for the whole grasp (the TactileReflex default)."""

    def reset(self) -> None:
        pass

    def frozen_command(self) -> tuple[float, float] | None:
        return None

    def observe(self, state: ReflexState, sent: tuple[float, float]) -> None:
        pass

    def record(self) -> dict[str, Any]:
        return {}


def _positive(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value) and value > 0


class FrozenHold:
    """The reflex closes and holds for ``hold_steps`` HOLDING cycles; the command of the last of them,
    (p_grasp, e_grasp), is then sent unchanged until the grasp ends (paper Phase 3 baseline).

    Record fields: ``frozen`` (bool), ``p_grasp``, ``e_grasp`` (None until frozen).
    """

    def __init__(self, hold_steps: int) -> None:
        if isinstance(hold_steps, bool) or not isinstance(hold_steps, int) or hold_steps < 1:
            raise ValueError(ERR_HOLD_STEPS.format(value=hold_steps))
        self.hold_steps = hold_steps
        self.reset()

    @classmethod
    def after(cls, hold_s: float, control_hz: float) -> FrozenHold:
        """Freeze after ``hold_s`` seconds of reflex holding at ``control_hz`` cycles per second."""
        if not _positive(hold_s):
            raise ValueError(ERR_HOLD_S.format(value=hold_s))
        if not _positive(control_hz):
            raise ValueError(ERR_HOLD_RATE.format(value=control_hz))
        return cls(max(1, int(round(float(hold_s) * float(control_hz)))))

    def reset(self) -> None:
        self._frozen: tuple[float, float] | None = None
        self._held = 0

    def frozen_command(self) -> tuple[float, float] | None:
        return self._frozen

    def observe(self, state: ReflexState, sent: tuple[float, float]) -> None:
        # only consecutive reflex HOLDING cycles count; fail-safe cycles run no reflex and are not shown
        if state is ReflexState.HOLDING:
            self._held += 1
            if self._held >= self.hold_steps:
                self._frozen = (float(sent[0]), float(sent[1]))
        else:
            self._held = 0

    def record(self) -> dict[str, Any]:
        frozen = self._frozen
        return {
            "frozen": frozen is not None,
            "p_grasp": None if frozen is None else frozen[0],
            "e_grasp": None if frozen is None else frozen[1],
        }
