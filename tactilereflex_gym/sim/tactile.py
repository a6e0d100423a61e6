"""Simulated camera-based tactile sensors (PLACEHOLDER interface, replaced by the tactile-sensor work).

The real implementation renders both gels from the MuJoCo contact state; this placeholder only
fixes the interface so the envs can be built against it.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass
class TactileConfig:
    width: int = 640
    height: int = 480
    noise_std: float = 2.0


class TactileSensorModel:
    """Renders the (left, right) tactile images from the contact state of ``model``/``data``."""

    def __init__(self, model: mujoco.MjModel, config: TactileConfig | None = None) -> None:
        self.model = model
        self.config = config or TactileConfig()
        self._rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        """Re-draw per-episode randomisation from the env's ``np_random``."""
        self._rng = rng

    def render(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        out = []
        for _ in range(2):
            img = 110.0 + self._rng.normal(0.0, c.noise_std, (c.height, c.width))
            out.append(np.clip(img, 0, 255).astype(np.uint8))
        return out[0], out[1]
