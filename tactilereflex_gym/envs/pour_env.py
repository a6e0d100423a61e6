"""``TactileReflex/Pour-v0``: grasp, lift, tilt, pour, return (paper Phase 3)."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from tactilereflex_gym.envs.sim_base import TactileReflexSimEnv

ERR_SPEED = "speed={value!r} must be a finite trajectory speed factor in [0.25, 4]"
ERR_VOLUME = "volume_ml={value!r} must be a finite number in [0, {cap:.0f}] ml for the {cup} cup"
TRAJECTORY_FILE = "pour_trajectory.npz"


@functools.lru_cache(maxsize=1)
def _load_demo() -> dict:
    with np.load(Path(__file__).resolve().parents[1] / "data" / TRAJECTORY_FILE, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


class PourEnv(TactileReflexSimEnv):
    """The episode starts with the open gripper around the cup on its support block; the target
    container sits where the demonstration pours. Replay ``demo_trajectory()`` (joint targets and
    gripper intents at the control rate) or run any policy."""

    def __init__(self, cup="soft", volume_ml: float = 45.0, speed: float = 1.0, **kwargs) -> None:
        if not (isinstance(speed, (int, float)) and math.isfinite(speed) and 0.25 <= speed <= 4):
            raise ValueError(ERR_SPEED.format(value=speed))
        from tactilereflex_gym.sim.cup import cup_spec

        spec = cup_spec(cup)
        if not (isinstance(volume_ml, (int, float)) and math.isfinite(volume_ml) and 0 <= volume_ml <= spec.capacity_ml):
            raise ValueError(ERR_VOLUME.format(value=volume_ml, cap=spec.capacity_ml, cup=spec.kind))
        self.speed = float(speed)
        demo = _load_demo()
        kwargs.setdefault("target_pos", demo["target_pos"])
        kwargs.setdefault("episode_s", float(demo["t"][-1]) / self.speed + 1.0)
        super().__init__(cup=cup, volume_ml=volume_ml, **kwargs)
        self._init_kwargs["speed"] = speed

    def demo_trajectory(self) -> dict:
        """Demonstration sampled at this env's control rate: ``t`` (s), ``q`` (N, 6) joint targets,
        ``grasp`` (N,) bool intent, ``stroke`` / ``effort`` (N,) a plain gripper command for replay
        without the reflex, ``phase`` (N,) labels (copies: the caller may change them)."""
        demo, _ = self._sampled_demo()
        return {k: v.copy() for k, v in demo.items()}

    def demo_action(self, k: int) -> np.ndarray:
        """Action ``k`` of the plain demonstration replay (joint mode); the last one after the end."""
        _, actions = self._sampled_demo()
        return actions[min(k, len(actions) - 1)].copy()

    def _sampled_demo(self) -> tuple[dict, np.ndarray]:
        """The demonstration at this env's speed and control rate, and its (N, 8) replay actions,
        sampled once per (speed, control period): replaying it step by step stays linear."""
        key = (self.speed, self.control_dt)
        cached = getattr(self, "_demo_cache", None)
        if cached is None or cached[0] != key:
            demo = _load_demo()
            t_src = demo["t"] / self.speed
            t = np.arange(0.0, t_src[-1] + 1e-9, self.control_dt)
            idx = np.clip(np.searchsorted(t_src, t, side="right") - 1, 0, t_src.size - 1)
            q = np.stack([np.interp(t, t_src, demo["q"][:, j]) for j in range(6)], axis=1)
            sampled = {"t": t, "q": q, "grasp": demo["grasp"][idx], "stroke": self._cup_stroke(demo["stroke"][idx]),
                       "effort": demo["effort"][idx], "phase": demo["phase"][idx]}
            actions = np.concatenate([q, sampled["stroke"][:, None], sampled["effort"][:, None]], axis=1)
            cached = self._demo_cache = (key, sampled, actions.astype(np.float32))
        return cached[1], cached[2]

    def _cup_stroke(self, stroke: np.ndarray) -> np.ndarray:
        """The demonstration's stroke for this env's cup: it was made for the soft cup and closes
        2 mm inside its outer wall; on a cup of another diameter it closes by the same margin inside
        that cup's wall (the soft cup's stroke never reaches a narrower cup, and the reflex never
        closes further than the policy asks)."""
        from tactilereflex_gym.sim.cup import SOFT_CUP

        shift = 2 * (self.world.nominal_spec.radius - SOFT_CUP.radius)
        if shift == 0.0:
            return stroke
        closed = stroke < float(stroke.max())
        return np.where(closed, stroke + shift, stroke)

    def timeline(self):
        if getattr(self, "_timeline", None) is None:
            self._timeline = self._phase_timeline()
        return self._timeline

    def _phase_timeline(self) -> list[tuple[float, float, str]]:
        demo = _load_demo()
        t = demo["t"] / self.speed
        out, start = [], 0
        for i in range(1, t.size + 1):
            if i == t.size or demo["phase"][i] != demo["phase"][start]:
                out.append((float(t[start]), float(t[min(i, t.size - 1)]), str(demo["phase"][start])))
                start = i
        return out
