"""Haptic-free teleoperation: a person moves the end effector; the reflex minds the grip force.

Any 6-DoF input that can be read as a :class:`TeleopCommand` (a twist in [-1, 1]^6 plus a grip
toggle) drives :class:`SixDofTeleop`; :class:`KeyboardTeleop` reads it from keys. The operator only
says "close" or "open": the gripper command is (0 m, nominal effort) or (fully open, 0) and the
TactileReflexWrapper beneath turns "close" into closing, holding, anti-slip and force-protect.

The arm part is an ``ee_delta`` action (env ``arm_mode="ee_delta"``): the twist scaled by the env's
per-step bounds, so full deflection is the largest step the env allows.
"""

from __future__ import annotations

import os
import select
import sys
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from tactilereflex_gym.contract import STROKE_MAX_M

ERR_ARM_MODE = (
    "teleoperation sends end-effector steps: make the env with arm_mode='ee_delta' (got {mode!r})"
)
ERR_TWIST = "teleop twist must be 6 finite values in [-1, 1] (vx vy vz wx wy wz); got {twist!r}"
ERR_EFFORT = "nominal grasp effort must be in (0, 5000] counts; got {effort!r}"
ERR_NOT_A_TTY = "KeyboardTeleop needs an interactive terminal on stdin (or pass a key source)"

DEFAULT_KEYMAP: dict[str, tuple[int, float]] = {
    "w": (0, +1.0),
    "s": (0, -1.0),
    "a": (1, +1.0),
    "d": (1, -1.0),
    "r": (2, +1.0),
    "f": (2, -1.0),
    "u": (3, +1.0),
    "o": (3, -1.0),
    "i": (4, +1.0),
    "k": (4, -1.0),
    "j": (5, +1.0),
    "l": (5, -1.0),
}
"""key -> (twist axis, sign): w/s x, a/d y, r/f z, u/o roll, i/k pitch, j/l yaw."""
GRIP_KEY = " "
QUIT_KEY = "q"


@dataclass
class TeleopCommand:
    """One reading of a 6-DoF input device."""

    twist: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """Normalised [vx, vy, vz, wx, wy, wz] in [-1, 1]."""
    toggle_grip: bool = False
    quit: bool = False


class SixDofTeleop:
    """Policy from any command source: ``source() -> TeleopCommand`` is called once per step."""

    def __init__(
        self,
        source: Callable[[], TeleopCommand],
        action_high: np.ndarray | None = None,
        nominal_effort: float = 1200.0,
    ) -> None:
        if not (0 < nominal_effort <= 5000):
            raise ValueError(ERR_EFFORT.format(effort=nominal_effort))
        self.source = source
        self.nominal_effort = float(nominal_effort)
        self.action_high = None if action_high is None else np.asarray(action_high, dtype=np.float64)
        self.grip_closed = False
        self.quit_requested = False

    @classmethod
    def for_env(cls, env, source: Callable[[], TeleopCommand], **kwargs) -> SixDofTeleop:
        """Check the env's arm mode and take its per-step end-effector bounds."""
        mode = getattr(env.unwrapped, "arm_mode", None)
        if mode != "ee_delta":
            raise ValueError(ERR_ARM_MODE.format(mode=mode))
        return cls(source, action_high=env.action_space.high, **kwargs)

    def reset(self, *, seed: int | None = None) -> None:
        self.grip_closed = False
        self.quit_requested = False

    def act(self, obs=None, info=None) -> np.ndarray:
        cmd = self.source()
        twist = np.asarray(cmd.twist, dtype=np.float64).reshape(-1)
        if twist.shape != (6,) or not np.all(np.isfinite(twist)):
            raise ValueError(ERR_TWIST.format(twist=cmd.twist))
        twist = np.clip(twist, -1.0, 1.0)
        if cmd.toggle_grip:
            self.grip_closed = not self.grip_closed
        self.quit_requested = self.quit_requested or cmd.quit
        scale = self.action_high[:6] if self.action_high is not None else np.ones(6)
        grip = (0.0, self.nominal_effort) if self.grip_closed else (STROKE_MAX_M, 0.0)
        return np.concatenate([twist * scale, grip]).astype(np.float32)

    __call__ = act

    @property
    def finished(self) -> bool:
        return self.quit_requested


def keys_to_command(keys: Iterable[str], keymap: dict[str, tuple[int, float]] = DEFAULT_KEYMAP) -> TeleopCommand:
    """Keys pressed during one control step -> command (each press of an axis key = full deflection)."""
    cmd = TeleopCommand()
    for key in keys:
        k = key.lower()
        if k in keymap:
            axis, sign = keymap[k]
            cmd.twist[axis] = np.clip(cmd.twist[axis] + sign, -1.0, 1.0)
        elif key == GRIP_KEY:
            cmd.toggle_grip = not cmd.toggle_grip
        elif k == QUIT_KEY:
            cmd.quit = True
    return cmd


class QueueKeySource:
    """Keys pushed by code (tests, a GUI callback); each step drains what was pushed."""

    def __init__(self) -> None:
        self._keys: deque[str] = deque()

    def push(self, keys: str) -> None:
        self._keys.extend(keys)

    def read(self) -> list[str]:
        out = list(self._keys)
        self._keys.clear()
        return out


class TerminalKeySource:
    """Non-blocking single-key reads from the terminal (cbreak mode; restored by :meth:`close`)."""

    def __init__(self, stream=None) -> None:
        import termios
        import tty

        self.stream = stream or sys.stdin
        if not self.stream.isatty():
            raise RuntimeError(ERR_NOT_A_TTY)
        self._fd = self.stream.fileno()
        self._saved = termios.tcgetattr(self._fd)
        tty.setcbreak(self._fd)

    def read(self) -> list[str]:
        keys = []
        while select.select([self._fd], [], [], 0.0)[0]:
            keys.append(os.read(self._fd, 1).decode(errors="ignore"))
        return keys

    def close(self) -> None:
        import termios

        termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)


class KeyboardTeleop(SixDofTeleop):
    """Keyboard teleoperation (see :data:`DEFAULT_KEYMAP`; space toggles the grip, q quits)."""

    def __init__(self, key_source=None, keymap: dict[str, tuple[int, float]] | None = None, **kwargs) -> None:
        self.key_source = key_source if key_source is not None else TerminalKeySource()
        self.keymap = keymap or DEFAULT_KEYMAP
        super().__init__(lambda: keys_to_command(self.key_source.read(), self.keymap), **kwargs)

    @classmethod
    def for_env(cls, env, key_source=None, **kwargs) -> KeyboardTeleop:
        mode = getattr(env.unwrapped, "arm_mode", None)
        if mode != "ee_delta":
            raise ValueError(ERR_ARM_MODE.format(mode=mode))
        return cls(key_source=key_source, action_high=env.action_space.high, **kwargs)
