"""The paper's Phase 3 "no reflex" baseline: grasp with the reflex, then freeze the gripper.

The reflex closes and holds for ``hold_s``; the steady-state command (e_grasp, p_grasp) of that
hold is then sent unchanged for the rest of the grasp. Proxies keep being computed and logged, and
frames with contact-gated slip (eq. 7) are counted as FROZEN_SLIP. The behaviour is the grasp
supervisor's :class:`~tactilereflex_gym.reflex.hold.FrozenHold` strategy; this class only configures
the reflex wrapper with it.
"""

from __future__ import annotations

import functools
from pathlib import Path

import gymnasium

from tactilereflex_gym.reflex import ReflexParams
from tactilereflex_gym.reflex.hold import ERR_HOLD_S, FrozenHold
from tactilereflex_gym.wrappers.reflex_wrapper import TactileReflexWrapper

__all__ = ["ERR_HOLD_S", "FrozenEffortWrapper"]


class FrozenEffortWrapper(TactileReflexWrapper):
    """Reflex grasp, ``hold_s`` of reflex holding, then the gripper frozen at (p_grasp, e_grasp).

    An open intent (see :class:`TactileReflexWrapper`) ends the frozen grasp and opens; a later
    close intent grasps and freezes again. ``info["reflex"]`` adds ``e_grasp``, ``p_grasp``,
    ``frozen`` and ``frozen_slip``; ``state`` reads ``"FROZEN"`` while frozen.
    """

    def __init__(
        self,
        env: gymnasium.Env,
        params: ReflexParams | str | Path | None = None,
        hold_s: float = 2.0,
        channels: str = "D",
        intent_margin: float = 0.002,
        stale_limit: int | None = 3,
        control_hz: float | None = None,
    ) -> None:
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
            hold=functools.partial(FrozenHold.after, hold_s),
        )
        self.hold_s = float(hold_s)

    @property
    def hold_steps(self) -> int:
        """Reflex HOLDING cycles before the freeze (``hold_s`` at the control rate, at least 1)."""
        return self.supervisor.hold.hold_steps
