"""A light, MuJoCo-free env that declares the gripper/tactile contract, with synthetic gel images.

For tests, benchmarks and examples of the reflex wrapper. A compliant object of width ``width_m``
sits between the fingers; the fingers squeeze it until the effort balances the object's spring
(the indentation, and so the tactile contact patch, grows with the commanded effort). After
``liftoff_s`` the object's weight, plus the pulls and presses of ``perturbations``, loads the grip;
whatever exceeds the friction capacity makes the object slide, which moves the object-fixed
texture in the tactile images (the shear the reflex sees). It is a toy, not a calibrated model.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from tactilereflex_gym.contract import EFFORT_MAX, STROKE_MAX_M, GripperTactileContract
from tactilereflex_gym.reflex.synthetic import ContactPatch, SyntheticSensor

FRAME_FAULTS = (None, "missing", "raise", "mismatched", "nan", "frozen", "constant")
ERR_FRAME_FAULT = "frame_fault={value!r}: choose one of {choices}"

DEFAULT_PERTURBATIONS: tuple[tuple[float, float, float], ...] = (
    (3.0, 4.0, 0.5),  # pull downward (N)
    (5.0, 5.5, -0.4),  # press from below: the load drops
    (6.0, 6.5, 0.8),  # push
)
"""(t_start, t_end, extra downward load N) after liftoff."""


class SyntheticGraspEnv(gymnasium.Env):
    """Parallel gripper on a compliant object with two synthetic tactile sensors.

    Records every action it receives in ``received_actions``. ``frame_fault`` (one of
    ``FRAME_FAULTS``) makes ``tactile_frames()`` misbehave like a broken camera; ``gripper_fault``
    ``"nan"`` makes ``gripper_state()`` report NaN like a dead link.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        frame_shape: tuple[int, int] = (120, 160),
        control_hz: float = 12.0,
        duration_s: float = 8.0,
        width_m: float = 0.04,
        stiffness: float = 1.0e6,
        yield_m: float = 0.0035,
        mass_kg: float = 0.05,
        friction: float = 0.2,
        liftoff_s: float = 2.0,
        perturbations: tuple[tuple[float, float, float], ...] = DEFAULT_PERTURBATIONS,
        noise_std: float = 2.0,
        drop_m: float = 0.008,
    ) -> None:
        self.frame_shape = tuple(frame_shape)
        self.control_hz = float(control_hz)
        self.dt = 1.0 / self.control_hz
        self.max_steps = int(round(duration_s * self.control_hz))
        self.width_m = width_m
        self.stiffness = stiffness  # effort counts per metre of indentation
        self.yield_m = yield_m
        self.mass_kg = mass_kg
        self.friction = friction
        self.liftoff_s = liftoff_s
        self.perturbations = tuple(perturbations)
        self.noise_std = noise_std
        self.drop_m = drop_m
        self.finger_speed = 0.03  # m/s
        self.slip_gain = 0.02  # m/s of slide per N of load above the friction capacity
        self.px_per_m = self.frame_shape[0] / 0.018  # gel height 18 mm
        self.cop_px_per_n = 6.0

        self.gripper_tactile_contract = GripperTactileContract()
        h, w = self.frame_shape
        lo = np.concatenate([np.full(6, -np.pi), [0.0, 0.0]]).astype(np.float32)
        hi = np.concatenate([np.full(6, np.pi), [STROKE_MAX_M, EFFORT_MAX]]).astype(np.float32)
        self.action_space = spaces.Box(lo, hi, dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "arm_qpos": spaces.Box(-np.pi, np.pi, (6,), np.float32),
                "gripper": spaces.Box(np.float32([0.0, 0.0]), np.float32([STROKE_MAX_M, EFFORT_MAX])),
                "tactile": spaces.Box(0, 255, (2, h, w), np.uint8),
            }
        )
        self.frame_fault: str | None = None
        self.gripper_fault: str | None = None
        self.received_actions: list[np.ndarray] = []
        self._sensors: tuple[SyntheticSensor, SyntheticSensor] | None = None
        self._frames: tuple[np.ndarray, np.ndarray] | None = None
        self._frozen: tuple[np.ndarray, np.ndarray] | None = None

    # ------------------------------------------------------------------ contract
    def default_reflex_params(self) -> str:
        """The paper's soft-cup preset: these synthetic gel images are not a sensor model with noise of its own to
        calibrate, and were drawn to the preset's scale (the wrapper uses this when given no params)."""
        return "soft"

    def tactile_frames(self) -> Any:
        """Latest (left, right) frames, or a broken camera's output when ``frame_fault`` is set."""
        if self.frame_fault not in FRAME_FAULTS:
            raise ValueError(ERR_FRAME_FAULT.format(value=self.frame_fault, choices=FRAME_FAULTS))
        left, right = self._frames
        if self.frame_fault is None:
            self._frozen = None
            return left, right
        if self.frame_fault == "missing":
            return None
        if self.frame_fault == "raise":
            raise RuntimeError("tactile camera read timed out")
        if self.frame_fault == "mismatched":
            return left, right[:-8, :]
        if self.frame_fault == "nan":
            return left, np.full(right.shape, np.nan)
        if self.frame_fault == "constant":
            return left, np.zeros_like(right)
        if self._frozen is None:
            self._frozen = (left.copy(), right.copy())
        return self._frozen

    def gripper_state(self) -> tuple[float, float]:
        if self.gripper_fault == "nan":
            return float("nan"), float("nan")
        return float(self.stroke), float(self.effort_meas)

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        seeds = self.np_random.integers(0, 2**31 - 1, size=2)
        self._sensors = tuple(
            SyntheticSensor(self.frame_shape, seed=int(s), noise_std=self.noise_std) for s in seeds
        )
        self.t = 0.0
        self.steps = 0
        self.stroke = STROKE_MAX_M
        self.effort_meas = 0.0
        self.arm = np.zeros(6, np.float32)
        self.slide_m = 0.0
        self.slip_speed = 0.0
        self.normal_n = 0.0
        self.max_indent = 0.0
        self.dropped = False
        self.received_actions = []
        self._render()
        return self._obs(), self._info()

    def step(self, action: np.ndarray):
        a = np.asarray(action, dtype=np.float64)
        self.received_actions.append(np.array(action, copy=True))
        self.arm = np.clip(a[:6], -np.pi, np.pi).astype(np.float32)
        p_cmd = float(np.clip(a[6], 0.0, STROKE_MAX_M))
        e_cmd = float(np.clip(a[7], 0.0, EFFORT_MAX))
        self._move_fingers(p_cmd, e_cmd)
        self._move_object()
        self.t += self.dt
        self.steps += 1
        self._render()
        info = self._info()
        return self._obs(), 0.0, self.dropped, self.steps >= self.max_steps, info

    # ------------------------------------------------------------------ toy physics
    def _move_fingers(self, p_cmd: float, e_cmd: float) -> None:
        reach = self.finger_speed * self.dt
        free = self.stroke + float(np.clip(p_cmd - self.stroke, -reach, reach))
        if self.dropped or free >= self.width_m:
            self.stroke, indent = free, 0.0
        else:
            # the motor squeezes towards the target until its effort balances the object's spring
            indent = min(self.width_m - free, e_cmd / self.stiffness)
            self.stroke = self.width_m - indent
        self.effort_meas = self.stiffness * indent
        self.normal_n = self.effort_meas / 1000.0
        self.max_indent = max(self.max_indent, indent)

    def load_n(self, t: float) -> float:
        """Downward load on the grip (N) at time ``t``: zero while the support carries the object."""
        if t < self.liftoff_s:
            return 0.0
        extra = sum(f for t0, t1, f in self.perturbations if t0 <= t < t1)
        return self.mass_kg * 9.81 + extra

    def _move_object(self) -> None:
        load = self.load_n(self.t)
        capacity = 2.0 * self.friction * self.normal_n
        excess = load - capacity
        self.slip_speed = self.slip_gain * excess if excess > 0 and not self.dropped else 0.0
        self.slide_m += self.slip_speed * self.dt
        if self.slide_m > self.drop_m:
            self.dropped = True

    def _render(self) -> None:
        frames = []
        for sensor in self._sensors:
            patch = None
            if self.normal_n > 0 and not self.dropped:
                rel = self.normal_n / 1.2
                h, w = self.frame_shape
                cy = h / 2 + self.cop_px_per_n * self.load_n(self.t)
                patch = ContactPatch(
                    cx=w / 2, cy=cy, ax=0.18 * w * rel**0.25, ay=0.18 * h * rel**0.25, depth=30.0 * rel**0.7
                )
            frames.append(sensor.render(patch, texture_offset=self.slide_m * self.px_per_m))
        self._frames = (frames[0], frames[1])

    def _obs(self) -> dict[str, np.ndarray]:
        return {
            "arm_qpos": self.arm.copy(),
            "gripper": np.float32([self.stroke, self.effort_meas]),
            "tactile": np.stack(self._frames),
        }

    def _info(self) -> dict[str, Any]:
        deformed = self.max_indent > self.yield_m
        return {
            "is_success": bool(not self.dropped and not deformed),
            "dropped": bool(self.dropped),
            "deformed": bool(deformed),
            "time": self.t,
            "slip_speed": self.slip_speed,
            "pad_normal_force": np.float32([self.normal_n, self.normal_n]),
        }
