"""The paper's Phase 3 "no reflex" baseline: grasp with the reflex, then freeze the gripper.

The reflex closes and holds for ``hold_s``; the steady-state command (e_grasp, p_grasp) of that
hold is then sent unchanged for the rest of the grasp. Proxies keep being computed and logged, and
frames with contact-gated slip (eq. 7) are counted as FROZEN_SLIP.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium

from tactilereflex_gym.reflex import ReflexParams, ReflexState
from tactilereflex_gym.wrappers.reflex_wrapper import STATE_FROZEN, TactileReflexWrapper

ERR_HOLD_S = "hold_s={value!r} must be a finite number of seconds > 0"


class FrozenEffortWrapper(TactileReflexWrapper):
    """Reflex grasp, ``hold_s`` of reflex holding, then the gripper frozen at (p_grasp, e_grasp).

    An open intent (see :class:`TactileReflexWrapper`) ends the frozen grasp and opens; a later
    close intent grasps and freezes again. ``info["reflex"]`` adds ``e_grasp``, ``p_grasp``,
    ``frozen`` and ``frozen_slip``; ``state`` reads ``"FROZEN"`` while frozen.
    """

    def __init__(
        self,
        env: gymnasium.Env,
        params: ReflexParams | str | Path | None = "soft",
        hold_s: float = 2.0,
        channels: str = "D",
        intent_margin: float = 0.002,
        stale_limit: int | None = 3,
        control_hz: float | None = None,
    ) -> None:
        if (
            isinstance(hold_s, bool)
            or not isinstance(hold_s, (int, float))
            or not math.isfinite(hold_s)
            or hold_s <= 0
        ):
            raise ValueError(ERR_HOLD_S.format(value=hold_s))
        # the first RecordConstructorArgs call wins: record this class's own arguments
        gymnasium.utils.RecordConstructorArgs.__init__(
            self,
            params=params,
            hold_s=hold_s,
            channels=channels,
            intent_margin=intent_margin,
            stale_limit=stale_limit,
            control_hz=control_hz,
        )
        super().__init__(
            env,
            params=params,
            channels=channels,
            enabled=True,
            intent_margin=intent_margin,
            stale_limit=stale_limit,
            control_hz=control_hz,
        )
        self.hold_s = float(hold_s)
        self.hold_steps = max(1, int(round(self.hold_s * self.control_hz)))

    def _clear_episode(self) -> None:
        super()._clear_episode()
        self._frozen: tuple[float, float] | None = None
        self._held_steps = 0

    def _cycle(self, reading: Any, measured: tuple[float, float], policy: tuple[float, float]):
        if self._frozen is not None:
            p_cmd, e_cmd = policy
            if e_cmd <= 0 or p_cmd > self._frozen[0] + self.intent_margin:
                self._leave_grasp()
                self._controller.step(reading, measured[0], grasp=False)
                return policy, ReflexState.IDLE.name, None
            return self._frozen, STATE_FROZEN, None
        sent, label, cmd = super()._cycle(reading, measured, policy)
        if label == ReflexState.HOLDING.name:
            self._held_steps += 1
            if self._held_steps >= self.hold_steps:
                self._frozen = (float(sent[0]), float(sent[1]))
        else:
            self._held_steps = 0
        return sent, label, cmd

    def _leave_grasp(self) -> None:
        super()._leave_grasp()
        self._frozen = None
        self._held_steps = 0

    def _state_label(self) -> str:
        return STATE_FROZEN if self._frozen is not None else super()._state_label()

    def _extra_record(self) -> dict[str, Any]:
        frozen = self._frozen
        return {
            "frozen": frozen is not None,
            "p_grasp": None if frozen is None else frozen[0],
            "e_grasp": None if frozen is None else frozen[1],
        }
