"""A toy object between the simulated Piper's fingers, seen by two synthetic tactile sensors.

Couples :class:`~tactilereflex_gym.testing.sim_node.SimulatedPiperNode` (which stalls the gripper
on the object) to frames rendered with :mod:`tactilereflex_gym.reflex.synthetic`: the contact patch
grows with the gripper effort the node reports, and after :meth:`SyntheticGraspScene.liftoff` the
object's weight makes it slide whenever the grip's friction capacity is too small; the slide moves
the object-fixed texture in both images (the shear the reflex sees). It is a toy for dry runs and
tests, not a calibrated model (the MuJoCo envs are the simulator).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from tactilereflex_gym.reflex.synthetic import ContactPatch, SyntheticSensor
from tactilereflex_gym.testing.sim_node import SimulatedPiperNode


class SyntheticGraspScene:
    """Object of ``width`` m and ``mass_kg`` held by the simulated node's gripper."""

    def __init__(
        self,
        node: SimulatedPiperNode,
        shape: tuple[int, int] = (120, 160),
        seed: int = 0,
        width: float = 0.04,
        mass_kg: float = 0.1,
        friction: float = 0.3,
        stiffness: float = 1.0e6,
        slip_gain: float = 0.02,
        drop_m: float = 0.008,
        noise_std: float = 2.0,
    ) -> None:
        """``stiffness`` effort counts per metre of squeeze; ``slip_gain`` m/s of slide per N of excess load."""
        rng = np.random.default_rng(seed)
        s_left, s_right = (int(v) for v in rng.integers(0, 2**31 - 1, size=2))
        self.sensors = (SyntheticSensor(shape, seed=s_left, noise_std=noise_std),
                        SyntheticSensor(shape, seed=s_right, noise_std=noise_std))
        self.node = node
        self.shape = tuple(shape)
        self.width = width
        self.mass_kg = mass_kg
        self.friction = friction
        self.slip_gain = slip_gain
        self.drop_m = drop_m
        self.px_per_m = shape[0] / 0.018  # gel height 18 mm
        node.gripper_compliance = 1.0 / stiffness
        node.set_object_width(width)
        self._lock = threading.Lock()
        self._render_lock = (threading.Lock(), threading.Lock())
        self._t_last: float | None = None
        self._lifted = False
        self._lift_t: float | None = None
        self._press_n = 0.0
        self.jolt_s = 0.25
        self.jolt_speed = 0.002
        self.slide_m = 0.0
        self.slip_speed = 0.0
        self.normal_n = 0.0
        self.peak_normal_n = 0.0
        self.dropped = False

    def liftoff(self) -> None:
        """The support goes away: from now on the grip carries the object's weight.

        The load transfer jolts the object down for ``jolt_s`` at ``jolt_speed`` m/s even when the
        grip then holds (the transient slip the calibration's liftoff trials record).
        """
        with self._lock:
            self._lifted = True
            self._lift_t = None  # stamped by the next update, on the renderers' clock

    def support(self) -> None:
        """Put the support back under the object (the grip no longer carries it)."""
        with self._lock:
            self._lifted = False
            self._lift_t = None

    def press(self, force_n: float) -> None:
        """Push the object up from below with ``force_n`` (0 ends the press): the grip load drops."""
        with self._lock:
            self._press_n = float(force_n)

    @property
    def load_n(self) -> float:
        return max(self.mass_kg * 9.81 - self._press_n, 0.0) if self._lifted else 0.0

    def render_left(self, t: float) -> np.ndarray:
        return self._render(0, t)

    def render_right(self, t: float) -> np.ndarray:
        return self._render(1, t)

    def state(self) -> dict:
        with self._lock:
            return {"slide_mm": self.slide_m * 1000, "slip_speed_mm_s": self.slip_speed * 1000,
                    "normal_n": self.normal_n, "peak_normal_n": self.peak_normal_n, "dropped": self.dropped,
                    "lifted": self._lifted}

    def _update(self, t: float) -> tuple[float, float]:
        with self._lock:
            dt = 0.0 if self._t_last is None else min(max(t - self._t_last, 0.0), 0.1)
            self._t_last = max(t, self._t_last or t)
            s = self.node.snapshot()
            touching = not self.dropped and s.gripper_enabled and s.stroke <= self.width + 1e-6
            self.normal_n = s.effort / 1000.0 if touching else 0.0
            self.peak_normal_n = max(self.peak_normal_n, self.normal_n)
            if self._lifted and self._lift_t is None:
                self._lift_t = t
            excess = self.load_n - 2.0 * self.friction * self.normal_n
            self.slip_speed = self.slip_gain * excess if (excess > 0 and self._lifted and not self.dropped) else 0.0
            if self._lift_t is not None and t - self._lift_t < self.jolt_s and touching:
                self.slip_speed += self.jolt_speed
            self.slide_m += self.slip_speed * dt
            if self.slide_m > self.drop_m and not self.dropped:
                self.dropped = True
                self.node.set_object_width(None)
            return self.normal_n, self.slide_m

    def _render(self, side: int, t: float) -> np.ndarray:
        normal, slide = self._update(t)
        patch = None
        if normal > 0:
            h, w = self.shape
            rel = normal / 1.2
            cy = h / 2 + 6.0 * self.load_n
            patch = ContactPatch(cx=w / 2, cy=cy, ax=0.18 * w * rel**0.25, ay=0.18 * h * rel**0.25,
                                 depth=30.0 * rel**0.7)
        with self._render_lock[side]:  # each sensor's noise generator is not thread-safe
            return self.sensors[side].render(patch, texture_offset=slide * self.px_per_m)


def wait_until(predicate, timeout: float, poll: float = 0.005) -> bool:
    """Poll ``predicate`` until true or ``timeout`` s pass (helper for scripted sessions)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll)
    return bool(predicate())
