"""Normalised actions for learning, without changing the env's own ``Box(8)`` action space.

SB3 wants actions in [-1, 1]. :class:`ActionMapping` turns a normalised ``u`` into the env action
and is shared by training (:class:`NormalizedActionWrapper`) and deployment (SB3Policy, BCPolicy):

* ``"absolute"``: affine map of [-1, 1] onto the env's action bounds (what gymnasium's
  ``RescaleAction(env, -1, 1)`` does), per step, no memory.
* ``"residual"``: residual learning around a demonstration :class:`JointTrajectory` q(t): the arm
  target is ``q_demo(t) + arm_residual * u[:6]`` (rad) and the stroke ``stroke_demo(t) +
  stroke_residual * u[6]`` (m; default 0: the demo's stroke already sits at the cup, and a wider
  stroke than the hold position reads as an open intent to the reflex wrapper). The demo's gripper
  intent decides open (effort 0) or closed; while closed the effort magnitude is the policy's own
  choice, ``(u[7] + 1) / 2 * e_max`` but at least ``min_effort`` (0 would be the open intent).
  The learner thus decides how hard to squeeze, the part the reflex rewrites when it is on.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .trajectory import ARM_DIM, JointTrajectory

ACTION_MODES = ("absolute", "residual")

ERR_ACTION_MODE = "unknown action mode {mode!r}: choose one of {choices}"
ERR_RESIDUAL_NEEDS_DEMO = (
    "action mode 'residual' needs a demonstration JointTrajectory (e.g. PourEnv.demo_trajectory()); "
    "pass demo=..., or use action_mode='absolute'"
)
ERR_ACTION_SHAPE = "normalised action must have shape (8,); got {shape}"
ERR_ENV_ACTION_SPACE = "env action space must be Box(8,) [arm 6, stroke m, effort counts]; got {space}"


class ActionMapping:
    """Normalised action ``u`` in [-1, 1]^8 -> env action, possibly time-indexed (residual mode)."""

    def __init__(
        self,
        low: np.ndarray,
        high: np.ndarray,
        mode: str = "absolute",
        demo: JointTrajectory | None = None,
        control_hz: float = 12.0,
        arm_residual: float = 0.05,
        stroke_residual: float = 0.0,
        min_effort: float = 50.0,
    ) -> None:
        if mode not in ACTION_MODES:
            raise ValueError(ERR_ACTION_MODE.format(mode=mode, choices=ACTION_MODES))
        if mode == "residual" and demo is None:
            raise ValueError(ERR_RESIDUAL_NEEDS_DEMO)
        self.low = np.asarray(low, dtype=np.float64).reshape(-1)
        self.high = np.asarray(high, dtype=np.float64).reshape(-1)
        if self.low.shape != (ARM_DIM + 2,) or self.high.shape != (ARM_DIM + 2,):
            raise ValueError(ERR_ENV_ACTION_SPACE.format(space=(self.low.shape, self.high.shape)))
        self.mode = mode
        self.demo = demo
        self.control_hz = float(control_hz)
        self.arm_residual = float(arm_residual)
        self.stroke_residual = float(stroke_residual)
        self.min_effort = float(min_effort)

    @classmethod
    def for_space(cls, space: spaces.Space, **kwargs) -> ActionMapping:
        if not isinstance(space, spaces.Box) or space.shape != (ARM_DIM + 2,):
            raise ValueError(ERR_ENV_ACTION_SPACE.format(space=space))
        return cls(space.low, space.high, **kwargs)

    def __call__(self, u: np.ndarray, step: int) -> np.ndarray:
        u = np.asarray(u, dtype=np.float64).reshape(-1)
        if u.shape != (ARM_DIM + 2,):
            raise ValueError(ERR_ACTION_SHAPE.format(shape=u.shape))
        # A NaN from a diverged network becomes the centre/demo command, not an arbitrary squeeze;
        # the effort component maps to 0 (= let go of nothing new, the reflex still holds on).
        u = np.clip(np.nan_to_num(u, nan=0.0), -1.0, 1.0)
        if self.mode == "absolute":
            a = self.low + (u + 1.0) * 0.5 * (self.high - self.low)
        else:
            q, stroke, effort = self.demo.sample(step / self.control_hz)
            a = np.empty(ARM_DIM + 2)
            a[:ARM_DIM] = q + self.arm_residual * u[:ARM_DIM]
            a[ARM_DIM] = stroke + self.stroke_residual * u[ARM_DIM]
            squeeze = max((u[ARM_DIM + 1] + 1.0) * 0.5 * self.high[ARM_DIM + 1], self.min_effort)
            a[ARM_DIM + 1] = squeeze if effort > 0 else 0.0
        return np.clip(a, self.low, self.high).astype(np.float32)

    def to_dict(self) -> dict:
        """JSON-able description (the demo is saved separately by the caller)."""
        return {
            "mode": self.mode,
            "low": self.low.tolist(),
            "high": self.high.tolist(),
            "control_hz": self.control_hz,
            "arm_residual": self.arm_residual,
            "stroke_residual": self.stroke_residual,
            "min_effort": self.min_effort,
        }

    @classmethod
    def from_dict(cls, d: dict, demo: JointTrajectory | None = None) -> ActionMapping:
        return cls(
            np.asarray(d["low"]),
            np.asarray(d["high"]),
            mode=d["mode"],
            demo=demo,
            control_hz=d.get("control_hz", 12.0),
            arm_residual=d.get("arm_residual", 0.05),
            stroke_residual=d.get("stroke_residual", 0.0),
            min_effort=d.get("min_effort", 50.0),
        )


class NormalizedActionWrapper(gym.ActionWrapper):
    """Exposes ``Box(-1, 1, (8,))`` to the learner and maps through :class:`ActionMapping`."""

    def __init__(self, env: gym.Env, mapping: ActionMapping) -> None:
        super().__init__(env)
        self.mapping = mapping
        self.action_space = spaces.Box(-1.0, 1.0, (ARM_DIM + 2,), np.float32)
        self._step = 0

    def reset(self, **kwargs):
        self._step = 0
        return self.env.reset(**kwargs)

    def action(self, action: np.ndarray) -> np.ndarray:
        return self.mapping(action, self._step)

    def step(self, action):
        out = super().step(action)
        self._step += 1
        return out
