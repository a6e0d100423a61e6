"""What the live viewer runs, without any window: the env under the reflex (or pass-through), a
policy (demo replay, keyboard teleoperation or a saved one), the pause / step / reset keys, and
the overlay images (both tactile images and the strip plot) drawn into the viewer.

:mod:`tactilereflex_gym.apps.viewer` puts it into MuJoCo's interactive viewer; the tests drive it
directly. Keys are GLFW key codes, as MuJoCo's viewer hands them to its ``key_callback``.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tactilereflex_gym.contract import control_hz_of
from tactilereflex_gym.experiments.episode import EpisodeRecorder
from tactilereflex_gym.experiments.strip_plot import StripPlot
from tactilereflex_gym.experiments.trial import make_env
from tactilereflex_gym.experiments.video import tactile_pane
from tactilereflex_gym.wrappers.rerun_recorder import contact_masks

ERR_POLICY = (
    "--policy must be 'demo', 'teleop' or a path to a trajectory (.npz) or an SB3 bundle (folder or .zip); "
    "{path} does not exist"
)
ERR_NO_DEMO = "{env} has no demonstration to replay: use --policy teleop or a trajectory file"
ENV_CHOICES = ("TactileReflex/Pour-v0", "TactileReflex/GraspPerturb-v0")

# GLFW key codes (glfw.KEY_*); MuJoCo's viewer binds most letters to its own display toggles
# (W wireframe, S shadows, ...) even with its menus hidden, so the viewer's keys avoid letters.
KEY_SPACE, KEY_PERIOD, KEY_ENTER, KEY_BACKSPACE = 32, 46, 257, 259
KEY_RIGHT, KEY_LEFT, KEY_DOWN, KEY_UP = 262, 263, 264, 265
KEY_PAGE_UP, KEY_PAGE_DOWN, KEY_INSERT, KEY_DELETE, KEY_HOME, KEY_END = 266, 267, 260, 261, 268, 269
VIEWER_TELEOP_KEYS: dict[int, tuple[int, float]] = {
    KEY_UP: (0, +1.0), KEY_DOWN: (0, -1.0),
    KEY_LEFT: (1, +1.0), KEY_RIGHT: (1, -1.0),
    KEY_PAGE_UP: (2, +1.0), KEY_PAGE_DOWN: (2, -1.0),
    KEY_INSERT: (3, +1.0), KEY_DELETE: (3, -1.0),
    KEY_HOME: (4, +1.0), KEY_END: (4, -1.0),
}
"""Teleop key -> (twist axis, sign): arrows x/y, Page Up/Down z, Insert/Delete roll, Home/End pitch."""
KEY_HELP = (
    "Space  pause / run",
    ".  one step (paused)",
    "Backspace  reset",
    "teleop: arrows  x / y",
    "PgUp / PgDn  z",
    "Ins / Del  roll, Home / End  pitch",
    "Enter  close / open the grip",
)


def overlay_layout(width: int, height: int) -> dict[str, tuple[int, int, int, int]]:
    """Pane rectangles ``(left, bottom, width, height)`` in viewport pixels (OpenGL: origin at the
    bottom left): the two tactile images stacked at the right edge, the strip plot at the bottom
    left (the key help goes below the tactile column)."""
    tw = max(160, min(360, width // 4)) // 4 * 4
    th = tw * 3 // 4
    pw = max(320, min(720, width - tw - 8))
    ph = max(150, min(260, height // 3))
    return {
        "left": (width - tw, height - th, tw, th),
        "right": (width - tw, height - 2 * th - 4, tw, th),
        "plot": (0, 0, pw, ph),
    }


@dataclass
class ViewerOptions:
    """The ``tactilereflex view`` options."""

    env_id: str = "TactileReflex/Pour-v0"
    cup: str = "soft"
    volume_ml: float = 45.0
    policy: str = "demo"
    reflex: bool = True
    seed: int = 0
    params: str | None = None
    effort: float = 1200.0
    """Nominal grasp effort of the teleop's close intent (counts)."""


def _teleop_key_name(key: int) -> str:
    return f"key{key}"


class ViewerSession:
    """One live session: :meth:`on_key` (any thread) queues key presses, :meth:`tick` (the main
    loop) applies them and steps the env unless paused; :meth:`overlay` draws the panes."""

    def __init__(self, opts: ViewerOptions, env_factory: Callable[..., Any] | None = None) -> None:
        from tactilereflex_gym.wrappers import TactileReflexWrapper

        self.opts = opts
        teleop = opts.policy == "teleop"
        kwargs: dict[str, Any] = {"cup": opts.cup}
        if opts.env_id.endswith("Pour-v0"):
            kwargs["volume_ml"] = opts.volume_ml
        if teleop:
            kwargs["arm_mode"] = "ee_delta"
        base = (env_factory or make_env)(opts.env_id, **kwargs)
        self.env = TactileReflexWrapper(base, params=opts.params, enabled=opts.reflex)
        self.hz = control_hz_of(self.env)
        self.params = self.env.params
        self.paused = False
        self.steps = 0
        self.episodes = 0
        self.last_info: dict[str, Any] = {}
        self.last_row: dict[str, float] = {}
        self._lock = threading.Lock()
        self._pending: list[int] = []
        self._teleop = None
        self._resettable = None
        self._policy = self._make_policy(opts.policy)
        self.plot = StripPlot(self.params, 640, 240, horizon_s=getattr(self.env.unwrapped, "episode_s", None))
        self.reset()

    # ------------------------------------------------------------------ policy
    def _make_policy(self, spec: str):
        if spec == "teleop":
            from tactilereflex_gym.policies.teleop import KeyboardTeleop, QueueKeySource

            keymap = {_teleop_key_name(k): v for k, v in VIEWER_TELEOP_KEYS.items()}
            self._keys = QueueKeySource()
            self._teleop = KeyboardTeleop.for_env(self.env, key_source=self._keys, keymap=keymap,
                                                  nominal_effort=self.opts.effort)
            return self._teleop.act
        if spec == "demo":
            return self._demo_policy()
        path = Path(spec)
        if not path.exists():
            raise FileNotFoundError(ERR_POLICY.format(path=path))
        if path.suffix == ".npz":
            from tactilereflex_gym.policies.trajectory import TrajectoryPolicy

            replay = TrajectoryPolicy(path, control_hz=self.hz)
            self._resettable = replay
            return replay.act
        from tactilereflex_gym.policies.sb3_policy import SB3Policy

        model = SB3Policy(path)
        self._resettable = model
        return model.act

    def _demo_policy(self):
        raw = self.env.unwrapped
        if callable(getattr(raw, "demo_trajectory", None)):
            from tactilereflex_gym.policies.trajectory import TrajectoryPolicy

            replay = TrajectoryPolicy(raw.demo_trajectory(), control_hz=self.hz)
            self._resettable = replay
            return replay.act
        if callable(getattr(raw, "home_arm_action", None)):
            from tactilereflex_gym.experiments.phase2_ablation import hold_policy

            return hold_policy(self.env, self.params)
        raise ValueError(ERR_NO_DEMO.format(env=type(raw).__name__))

    # ------------------------------------------------------------------ keys and stepping
    def on_key(self, key: int) -> None:
        """Queue one key press (called from the viewer's thread)."""
        with self._lock:
            self._pending.append(int(key))

    def reset(self) -> None:
        self.obs, info = self.env.reset(seed=int(self.opts.seed) + self.episodes)
        self.episodes += 1
        self.recorder = EpisodeRecorder()
        self.plot.reset()
        self.last_info = dict(info)
        self.last_row = {}
        if self._resettable is not None and hasattr(self._resettable, "reset"):
            self._resettable.reset()
        if self._teleop is not None:
            self._teleop.reset()

    def tick(self) -> bool:
        """Apply the queued keys, then step once unless paused (or step once on '.').
        Returns whether the env stepped."""
        with self._lock:
            keys, self._pending = self._pending, []
        step_once = False
        for key in keys:
            if key == KEY_SPACE:
                self.paused = not self.paused
            elif key == KEY_PERIOD:
                step_once = True
            elif key == KEY_BACKSPACE:
                self.reset()
            elif self._teleop is not None and key == KEY_ENTER:
                self._keys.push(" ")
            elif self._teleop is not None and key in VIEWER_TELEOP_KEYS:
                self._keys.push([_teleop_key_name(key)])  # one key name, not its characters
        if self.paused and not step_once:
            return False
        self.step()
        return True

    def step(self) -> dict[str, Any]:
        action = self._policy(self.obs, self.last_info)
        self.obs, _r, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        self.last_info = dict(info)
        self.last_row = self.recorder.record(info, action)
        self.plot.push(self.last_row)
        if terminated or truncated:
            self.paused = True  # the end stays on screen; Backspace starts the next episode
        return info

    # ------------------------------------------------------------------ display
    def status_lines(self) -> tuple[str, str]:
        """(labels, values) for the viewer's text overlay."""
        r = self.last_info.get("reflex", {}) if isinstance(self.last_info.get("reflex"), dict) else {}
        sent = r.get("sent_cmd", (math.nan, math.nan))
        policy = r.get("policy_cmd", (math.nan, math.nan))
        fired = ",".join(r.get("fired") or ()) or "-"
        labels = ["reflex", "state", "fired", "effort sent / policy", "t", "poured / spilled"]
        values = [
            ("ON (" + str(r.get("channels", "D")) + ")") if self.opts.reflex else "OFF (pass-through)",
            str(r.get("state", "-")) + ("  [paused]" if self.paused else ""),
            fired,
            f"{sent[1]:.0f} / {policy[1]:.0f}",
            f"{self.last_info.get('time', 0.0):.2f} s",
            f"{self.last_info.get('water_poured_ml', math.nan):.1f} / {self.last_info.get('water_spilled_ml', math.nan):.1f} ml",
        ]
        if self.opts.policy == "teleop" and self._teleop is not None:
            labels.append("grip intent")
            values.append("close" if self._teleop.grip_closed else "open")
        return "\n".join(labels), "\n".join(values)

    def overlay(self, width: int, height: int) -> list[tuple[tuple[int, int, int, int], np.ndarray]]:
        """(rectangle, RGB image) pairs of :func:`overlay_layout` at the current step."""
        lay = overlay_layout(width, height)
        left, right = self.env.unwrapped.tactile_frames()
        masks = contact_masks(self.env) if self.steps else None
        row = self.last_row
        out = []
        for i, (side, img) in enumerate((("left", left), ("right", right))):
            x, y, w, h = lay[side]
            s = side[0]
            label = f"{side}  F_n {row.get(f'fn_raw_{s}', math.nan):.1f}  S_y {row.get(f'sy_raw_{s}', math.nan):.2f}"
            out.append(((x, y, w, h), tactile_pane(img, (w, h), label, None if masks is None else masks[i])))
        x, y, w, h = lay["plot"]
        if (self.plot.width, self.plot.height) != (w, h):
            self.plot.width, self.plot.height = w, h
        out.append(((x, y, w, h), self.plot.render()))
        return out

    def close(self) -> None:
        self.env.close()
