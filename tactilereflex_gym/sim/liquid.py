"""Lumped water model: quasi-static free surface in a cylindrical cup, first-order outflow over the
lip, and a ballistic stream that lands in the target container or on the table.

The water is a mass point welded to the cup whose mass and centre of mass (cup frame) are rewritten
from the cup's current tilt and fill every few physics steps, so the gravitational torque on the
grasp follows the real liquid's static COM. Sloshing is not modelled (docs/simulator.md).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

WATER_DENSITY = 1000.0  # kg/m^3
OUTFLOW_TAU = 0.1
"""Time constant (s) of the flow over the lip of the volume above the tilted cup's capacity."""
STREAM_SPEED = 0.25
"""Speed (m/s) at which water leaves the lip along the cup axis (a thin lip sheet flow)."""
GRAVITY = 9.81
_THETA = np.radians(np.arange(0.0, 180.1, 2.0))
_FILL = np.linspace(0.0, 1.0, 51)
_THETA_STEP = float(_THETA[1])

ERR_VOLUME = "volume_ml={volume!r} must be a finite number in [0, {cap:.1f}] ml (the cup's capacity)"


@functools.lru_cache(maxsize=8)
def surface_tables(radius: float, height: float, n: int = 28) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(com_u, com_z, cap_frac): COM of the water (m, along the low-lip direction and the cup axis)
    per (tilt, fill fraction) and the fraction of the cup that stays filled at each tilt."""
    g = (np.arange(n) + 0.5) / n
    x, y, z = np.meshgrid(2 * g - 1, 2 * g - 1, g, indexing="ij")
    inside = x**2 + y**2 <= 1.0
    px, pz = x[inside] * radius, z[inside] * height
    # Points of one grid layer tie in height; a fixed shuffle keeps partial layers unbiased.
    perm = np.random.default_rng(0).permutation(px.size)
    px, pz = px[perm], pz[perm]
    m = px.size
    com_u = np.zeros((_THETA.size, _FILL.size))
    com_z = np.zeros_like(com_u)
    cap = np.zeros(_THETA.size)
    idx = np.clip((_FILL * m).astype(int), 1, m)
    for i, th in enumerate(_THETA):
        # Height above an arbitrary datum along world-up, w = -sin(th) u + cos(th) z (cup frame).
        h = -math.sin(th) * px + math.cos(th) * pz
        order = np.argsort(h, kind="stable")
        cu = np.cumsum(px[order])
        cz = np.cumsum(pz[order])
        com_u[i] = cu[idx - 1] / idx
        com_z[i] = cz[idx - 1] / idx
        h_lip = -math.sin(th) * radius + math.cos(th) * height
        cap[i] = np.count_nonzero(h <= h_lip) / m
    return com_u, com_z, cap


@functools.lru_cache(maxsize=8)
def _table_lists(radius: float, height: float) -> tuple[list[list[float]], list[list[float]], list[float]]:
    com_u, com_z, cap = surface_tables(radius, height)
    return com_u.tolist(), com_z.tolist(), cap.tolist()


@dataclass
class PourTally:
    poured_ml: float = 0.0
    spilled_ml: float = 0.0


class LiquidModel:
    """State and update of the water in one cup."""

    def __init__(self, radius: float, height: float, volume_ml: float) -> None:
        self.radius = radius
        self.height = height
        self.cyl_volume = math.pi * radius**2 * height
        cap_ml = self.cyl_volume * 1e6
        if not (isinstance(volume_ml, (int, float)) and math.isfinite(volume_ml) and 0 <= volume_ml <= cap_ml):
            raise ValueError(ERR_VOLUME.format(volume=volume_ml, cap=cap_ml))
        self.com_u, self.com_z, self.cap = surface_tables(round(radius, 6), round(height, 6))
        # The same tables as Python floats: the update reads a few entries every few physics
        # steps, and list indexing is several times cheaper than numpy scalar indexing.
        self._com_u_rows, self._com_z_rows, self._cap_list = _table_lists(round(radius, 6), round(height, 6))
        self.initial_ml = float(volume_ml)
        self.reset()

    def reset(self) -> None:
        self.volume = self.initial_ml * 1e-6
        self.tally = PourTally()

    @property
    def remaining_ml(self) -> float:
        return self.volume * 1e6

    @property
    def mass(self) -> float:
        return self.volume * WATER_DENSITY

    def tilt_and_dir(self, cup_mat: np.ndarray) -> tuple[float, tuple[float, float]]:
        """Tilt (rad) of the cup axis from world-up and the unit low-lip direction in the cup frame."""
        wx, wy, wz = float(cup_mat[2, 0]), float(cup_mat[2, 1]), float(cup_mat[2, 2])  # world up, cup frame
        theta = math.acos(max(-1.0, min(1.0, wz)))
        n = math.hypot(wx, wy)
        u = (-wx / n, -wy / n) if n > 1e-9 else (1.0, 0.0)
        return theta, u

    @staticmethod
    def _bilinear(table: list[list[float]], theta: float, f: float) -> float:
        ti = min(max(theta, 0.0), math.pi) / _THETA_STEP
        i = min(int(ti), _THETA.size - 2)
        a = ti - i
        fj = min(max(f, 0.0), 1.0) * (_FILL.size - 1)
        j = min(int(fj), _FILL.size - 2)
        b = fj - j
        r0, r1 = table[i], table[i + 1]
        return (1 - a) * ((1 - b) * r0[j] + b * r0[j + 1]) + a * ((1 - b) * r1[j] + b * r1[j + 1])

    def com(self, cup_mat: np.ndarray, tilt: tuple[float, tuple[float, float]] | None = None) -> np.ndarray:
        """Centre of mass of the water in the cup frame (m); ``tilt``: ``tilt_and_dir(cup_mat)``
        when the caller already has it."""
        theta, u = self.tilt_and_dir(cup_mat) if tilt is None else tilt
        f = self.volume / self.cyl_volume
        cu = self._bilinear(self._com_u_rows, theta, f)
        cz = self._bilinear(self._com_z_rows, theta, f)
        return np.array([cu * u[0], cu * u[1], max(cz, 1e-5)])

    def capacity(self, cup_mat: np.ndarray) -> float:
        theta, _ = self.tilt_and_dir(cup_mat)
        return self._capacity_at(theta)

    def _capacity_at(self, theta: float) -> float:
        ti = min(max(theta, 0.0), math.pi) / _THETA_STEP
        i = min(int(ti), _THETA.size - 2)
        a = ti - i
        return ((1 - a) * self._cap_list[i] + a * self._cap_list[i + 1]) * self.cyl_volume

    def update(
        self,
        dt: float,
        cup_pos: np.ndarray,
        cup_mat: np.ndarray,
        target_center: np.ndarray,
        target_radius: float,
        target_rim_z: float,
        tilt: tuple[float, tuple[float, float]] | None = None,
    ) -> float:
        """Let the volume above the tilted capacity flow out for ``dt`` s; returns ml that left.
        ``tilt``: ``tilt_and_dir(cup_mat)`` when the caller already has it."""
        if tilt is None:
            tilt = self.tilt_and_dir(cup_mat)
        excess = self.volume - self._capacity_at(tilt[0])
        if excess <= 0.0:
            return 0.0
        out = excess * (1.0 - math.exp(-dt / OUTFLOW_TAU))
        self.volume -= out
        out_ml = out * 1e6
        if self._lands_in_target(cup_pos, cup_mat, target_center, target_radius, target_rim_z, tilt[1]):
            self.tally.poured_ml += out_ml
        else:
            self.tally.spilled_ml += out_ml
        return out_ml

    def lip_point(self, cup_pos: np.ndarray, cup_mat: np.ndarray, u: tuple[float, float] | None = None) -> np.ndarray:
        """World position of the lowest point of the lip (where water leaves); ``u``: the low-lip
        direction of ``tilt_and_dir(cup_mat)`` when the caller already has it."""
        if u is None:
            _, u = self.tilt_and_dir(cup_mat)
        local = np.array([self.radius * u[0], self.radius * u[1], self.height])
        return cup_pos + cup_mat @ local

    def _lands_in_target(self, cup_pos, cup_mat, center, radius, rim_z, u=None) -> bool:
        p = self.lip_point(cup_pos, cup_mat, u)
        v = STREAM_SPEED * cup_mat[:, 2]  # along the cup axis, out of the mouth
        dz = p[2] - rim_z
        if dz < 0.0:
            return bool(np.hypot(p[0] - center[0], p[1] - center[1]) < radius)
        # Fall time to the rim plane: dz + vz t - g t^2 / 2 = 0.
        vz = v[2]
        t = (vz + math.sqrt(vz * vz + 2 * GRAVITY * dz)) / GRAVITY
        x, y = p[0] + v[0] * t, p[1] + v[1] * t
        return bool(np.hypot(x - center[0], y - center[1]) < radius)
