"""Sensor stresses of the stress suite that the simulator has no knob for: lighting drift.

``DriftingLightPourEnv`` is ``Pour-v0`` whose tactile frames drift in brightness over the episode
(an LED warming up, daylight through a window): a global gain and offset ramp plus a slow
sinusoid, the same on both sensors, applied after the sensor model so the physics is untouched.
It is built by the stress runner as ``"tactilereflex_gym.experiments.stress_envs:DriftingLightPourEnv"``.
"""

from __future__ import annotations

import math

import numpy as np

from tactilereflex_gym.envs.pour_env import PourEnv

ERR_DRIFT = "light_drift_grey={value!r} must be a finite number of grey levels in [0, 100]"


def drift_offset(t: float, episode_s: float, amplitude_grey: float) -> float:
    """Brightness offset (grey levels) at time ``t``: a ramp to ``amplitude_grey`` over the episode
    plus a quarter-amplitude sinusoid of period ``episode_s / 3``."""
    frac = min(max(t / max(episode_s, 1e-9), 0.0), 1.0)
    return amplitude_grey * (frac + 0.25 * math.sin(2 * math.pi * 3 * frac))


class DriftingLightPourEnv(PourEnv):
    """``PourEnv`` with a lighting drift of ``light_drift_grey`` grey levels on the tactile frames."""

    def __init__(self, light_drift_grey: float = 20.0, **kwargs) -> None:
        if not (isinstance(light_drift_grey, (int, float)) and math.isfinite(light_drift_grey)
                and 0 <= light_drift_grey <= 100):
            raise ValueError(ERR_DRIFT.format(value=light_drift_grey))
        self.light_drift_grey = float(light_drift_grey)
        super().__init__(**kwargs)
        self._init_kwargs["light_drift_grey"] = light_drift_grey

    def _render_tactile(self) -> None:
        super()._render_tactile()
        if self._frames is None:
            return
        off = drift_offset(self.world.time, self.episode_s, self.light_drift_grey)
        self._frames = tuple(
            np.clip(f.astype(np.float32) + off, 0, 255).astype(np.uint8) for f in self._frames
        )
