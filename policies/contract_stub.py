"""A tiny, fast env that honours the sim/real env contract (docs/interfaces.md section 2).

It exists so the policy and learning code (and its tests) can run without MuJoCo: the arm
follows joint targets with a first-order lag, the "cup" slips when the effort is too low for the
current tilt and deforms irreversibly when it is too high, and the tactile images show a contact
blob whose brightness grows with effort. It is a stand-in, not a model of the pouring physics.
"""

from __future__ import annotations

from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tactilereflex_gym.contract import (
    EFFORT_MAX,
    PIPER_JOINT_LIMITS_RAD,
    STROKE_MAX_M,
    GripperTactileContract,
)

from .trajectory import JointTrajectory

# the Piper's limits, as in the MuJoCo and real envs, so that a policy moves between them unchanged
_Q_LOW, _Q_HIGH = np.asarray(PIPER_JOINT_LIMITS_RAD, float).T
TILT_JOINT = 5
"""Joint whose angle is the pour tilt in this stub."""
SLIP_DROP_PX = 12.0
"""Accumulated slip (image rows) after which the stub's cup falls out."""
CUP_WIDTH_M = 0.04
"""The closing stroke stops at the cup (minus a little squeeze)."""


class ContractStubEnv(gym.Env):
    """Contract-compliant stand-in for ``TactileReflex/Pour-v0`` (joint arm mode only)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        tactile_size: tuple[int, int] = (48, 64),
        policy_tactile_size: tuple[int, int] | None = None,
        control_hz: float = 12.0,
        episode_s: float = 8.0,
        randomize: bool = True,
    ) -> None:
        self.gripper_tactile_contract = GripperTactileContract()
        self.arm_mode = "joint"
        self.control_hz = float(control_hz)
        self.tactile_size = tuple(tactile_size)
        self.policy_tactile_size = tuple(policy_tactile_size) if policy_tactile_size else None
        self.episode_s = float(episode_s)
        self.randomize = randomize
        h, w = self.policy_tactile_size or self.tactile_size
        self.action_space = spaces.Box(
            low=np.concatenate([_Q_LOW, [0.0, 0.0]]).astype(np.float32),
            high=np.concatenate([_Q_HIGH, [STROKE_MAX_M, EFFORT_MAX]]).astype(np.float32),
        )
        self.observation_space = spaces.Dict(
            {
                "arm_qpos": spaces.Box(_Q_LOW.astype(np.float32), _Q_HIGH.astype(np.float32)),
                "gripper": spaces.Box(
                    np.array([0.0, 0.0], np.float32), np.array([STROKE_MAX_M, EFFORT_MAX], np.float32)
                ),
                "tactile": spaces.Box(0, 255, (2, h, w), np.uint8),
            }
        )
        self._q = np.zeros(6)
        self._stroke = STROKE_MAX_M
        self._effort = 0.0
        self._k = 0
        self._mass = 1.0
        self._frames = (np.zeros(self.tactile_size, np.uint8),) * 2

    @staticmethod
    def demo_trajectory(control_hz: float = 12.0) -> JointTrajectory:
        """Grasp, lift, tilt, pour, return: the stub's demonstration."""
        t = np.array([0.0, 1.0, 2.0, 3.5, 5.0, 6.5, 7.5])
        q = np.zeros((t.size, 6))
        q[:, 1] = [0.5, 0.5, 0.8, 0.8, 0.8, 0.8, 0.5]
        q[:, TILT_JOINT] = [0.0, 0.0, 0.0, 1.6, 1.6, 0.0, 0.0]
        stroke = np.array([STROKE_MAX_M, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        effort = np.array([0.0, 1200.0, 1200.0, 1200.0, 1200.0, 1200.0, 1200.0])
        return JointTrajectory(t, q, stroke, effort, meta={"source": "ContractStubEnv"})

    def default_reflex_params(self) -> str:
        """The paper's soft-cup preset: these contact blobs are not a sensor model with noise of its own to
        calibrate, and were drawn to the preset's scale (the wrapper uses this when given no params)."""
        return "soft"

    def tactile_frames(self) -> tuple[np.ndarray, np.ndarray]:
        return self._frames

    def gripper_state(self) -> tuple[float, float]:
        return float(self._stroke), float(self._effort)

    def _render_tactile(self) -> None:
        h, w = self.tactile_size
        yy, xx = np.mgrid[0:h, 0:w]
        contact = self._in_contact()
        amp = 120.0 * min(self._effort / EFFORT_MAX, 1.0) if contact else 0.0
        blob = amp * np.exp(-(((yy - h / 2) / (h / 5)) ** 2 + ((xx - w / 2) / (w / 5)) ** 2))
        # An object-fixed texture that moves with the slip, so optical flow sees it.
        shift = int(round(self._slip_px))
        texture = np.roll(self._texture, shift, axis=0) * (blob > 2.0)
        frames = []
        for _ in range(2):
            img = 100.0 + blob + texture + self.np_random.normal(0.0, 2.0, (h, w))
            frames.append(np.clip(img, 0, 255).astype(np.uint8))
        self._frames = (frames[0], frames[1])

    def _in_contact(self) -> bool:
        return bool(self._stroke <= CUP_WIDTH_M + 5e-4 and not self._dropped)

    def _obs(self) -> dict[str, np.ndarray]:
        left, right = self._frames
        if self.policy_tactile_size:
            ph, pw = self.policy_tactile_size
            left = cv2.resize(left, (pw, ph), interpolation=cv2.INTER_AREA)
            right = cv2.resize(right, (pw, ph), interpolation=cv2.INTER_AREA)
        return {
            "arm_qpos": self._q.astype(np.float32),
            "gripper": np.array([self._stroke, self._effort], np.float32),
            "tactile": np.stack([left, right]),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._q = np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0])
        self._stroke, self._effort, self._k = STROKE_MAX_M, 0.0, 0
        self._mass = float(self.np_random.uniform(0.7, 1.3)) if self.randomize else 1.0
        self._held, self._deformed, self._dropped, self._poured = False, False, False, 0.0
        self._slip_px = 0.0
        h, w = self.tactile_size
        self._texture = cv2.GaussianBlur(self.np_random.uniform(-40.0, 40.0, (h, w)), (0, 0), 1.5)
        self._render_tactile()
        return self._obs(), self._info(0.0)

    def _info(self, reward: float) -> dict[str, Any]:
        return {
            "is_success": bool(self._poured >= 1.0 and not (self._deformed or self._dropped)),
            "deformed": self._deformed,
            "dropped": self._dropped,
            "water_poured_ml": 45.0 * min(self._poured, 1.0),
            "time": self._k / self.control_hz,
            "reward_terms": {"progress": reward},
        }

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (8,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be 8 finite values; got {a!r}")
        a = np.clip(a, self.action_space.low, self.action_space.high)
        self._q += 0.5 * (a[:6] - self._q)
        self._stroke += 0.5 * (a[6] - self._stroke)
        if not self._dropped:
            squeeze = 0.002 * float(a[7]) / EFFORT_MAX
            self._stroke = max(self._stroke, CUP_WIDTH_M - squeeze)
        self._effort = float(a[7]) if self._in_contact() else 0.0
        self._k += 1
        tilt = abs(self._q[TILT_JOINT])
        if self._in_contact() and self._effort > 0:
            self._held = True
        need = 800.0 * self._mass * (1.0 + tilt)  # grip needed grows with the tilt torque
        if self._held and not self._dropped and self._effort < need and tilt > 0.3:
            self._slip_px += 0.5 + 2.0 * (need - self._effort) / need
            if self._slip_px > SLIP_DROP_PX:
                self._dropped = True
        if self._effort > 3600.0:
            self._deformed = True
        reward = 0.0
        if self._held and not self._dropped and tilt > 1.2:
            reward = 0.1
            self._poured += 1.0 / (1.0 * self.control_hz)
        self._render_tactile()
        terminated = bool(self._dropped or self._deformed)
        truncated = self._k >= int(self.episode_s * self.control_hz)
        return self._obs(), reward - (1.0 if terminated else 0.0), terminated, truncated, self._info(reward)
