"""Simulated camera-based tactile sensors (MC-Tac-like) on both fingertips.

``TactileSensorModel.render(data)`` turns the MuJoCo contact state into two grayscale gel images:

1. per pad, a grid of rays from a pinhole behind the gel (``mj_multiRay``, object geom group only)
   gives the gap to the object surface and object-fixed surface coordinates of every hit;
2. the pad's normal force sets the gel indentation ``delta = k * Fn**n``; local depth is
   ``max(0, delta - (gap - min gap))`` (force-driven, so it does not depend on solver penetration);
3. brightness = gel background (speckle, optional markers) + depth brightness + directional shading
   + the object's surface texture where the gel is pressed, all warped by the gel's elastic shear
   (tangential load and twist, with partial slip near the friction limit); the texture is sampled
   at object-surface coordinates, so slip moves image content even at constant load;
4. vignetting, the camera's exposure (per sensor and episode), per-frame gain flicker and jitter,
   Gaussian pixel noise; uint8.

The images are a pure function of the MuJoCo states rendered since :meth:`reset` and of the seed
given to it: the only memory is the gel's shear state (play hysteresis and viscoelastic lag,
advanced by ``data.time``, and each contact's friction use for partial slip), besides the seeded
noise stream.
Parameters: :class:`~tactilereflex_gym.sim.tactile_config.TactileConfig` (units documented there).
"""

from __future__ import annotations

import math
import warnings

import cv2
import mujoco
import numpy as np

from tactilereflex_gym.sim.conventions import GEL_HALF_SIZE
from tactilereflex_gym.sim.tactile_config import ERR_CONFIG, RANDOMIZED_FIELDS, TactileConfig
from tactilereflex_gym.sim.tactile_contact import PadContact, PadContactProbe
from tactilereflex_gym.sim.tactile_patterns import (
    TEXELS_PER_FEATURE,
    TEXTURE_TEXELS,
    NoiseBank,
    gel_speckle,
    marker_layer,
    tileable_noise,
    vignette_gain,
)

__all__ = ["TactileConfig", "TactileSensorModel", "RANDOMIZED_FIELDS", "ERR_CONFIG", "ERR_RNG",
           "WARN_NONFINITE"]

ERR_RNG = "TactileSensorModel.reset needs a numpy Generator (the env's np_random), got {got!r}"
WARN_NONFINITE = (
    "non-finite MuJoCo contact state; rendering no-contact tactile images for this frame "
    "(the physics is probably unstable)"
)


# Mindlin's compliances of a circular contact of radius a on an elastic half-space, nu = 0.5 (an
# elastomer): shear (2 - nu) / (8 G a), twist 3 / (16 G a^3)
_MINDLIN_SHEAR = (2.0 - 0.5) / 8.0
_MINDLIN_TWIST = 3.0 / 16.0
# torsional friction limit of a Hertzian contact of radius a: T = mu P (3 pi / 16) a
_HERTZ_TORSION_LEVER = 3.0 * math.pi / 16.0


def _load_ratio(c: PadContact, radius: float) -> float:
    """How close the pad's contact is to sliding, 0-1: the ellipsoidal limit surface of a soft
    finger, |(F_t / (mu F_n), T / (mu F_n r_t))| with the torsional lever r_t = 3 pi a / 16 of a
    Hertzian contact of radius a (Howe and Cutkosky 1996)."""
    limit = c.friction * c.fn
    if not limit > 0.0:
        return 0.0
    q = math.hypot(float(c.ft[0]), float(c.ft[1])) / limit
    t = abs(c.tz) / (limit * _HERTZ_TORSION_LEVER * max(radius, 1e-6))
    return min(math.hypot(q, t), 1.0)


def partial_slip_factor(ratio_before: float, ratio_after: float) -> float:
    """Mindlin-Deresiewicz partial slip: the secant compliance of a load step that brings the contact
    from ``ratio_before`` to ``ratio_after`` of its friction limit, relative to the fully stuck
    (initial) compliance; 1 when the contact moves away from its limit (unloading is elastic).

    On first loading the stuck centre shrinks as the slip annulus grows, and the displacement
    follows delta = (3 / 2) delta_0 [1 - (1 - q)^(2/3)] (q = Q / (mu P); Johnson, Contact Mechanics,
    eq. 7.42): the tangent compliance is (1 - q)^(-1/3) times the stuck one, unbounded at the limit,
    so a secant over the step keeps a step that ends on the limit finite.
    """
    q0 = min(max(ratio_before, 0.0), 1.0)
    q1 = min(max(ratio_after, 0.0), 1.0)
    if q1 <= q0:
        return 1.0
    if q1 - q0 < 1e-9:
        return (1.0 - q1) ** (-1.0 / 3.0) if q1 < 1.0 else 1.0
    return 1.5 * ((1.0 - q0) ** (2.0 / 3.0) - (1.0 - q1) ** (2.0 / 3.0)) / (q1 - q0)


def _grid_for(pixels: int, requested: int) -> int:
    """Largest grid count <= requested (and <= pixels) that divides the pixel count."""
    n = max(1, min(requested, pixels))
    while pixels % n:
        n -= 1
    return n


def _solve_sym3(a00: float, a01: float, a02: float, a11: float, a12: float, a22: float,
                b: np.ndarray) -> np.ndarray:
    """x with A x = b for the symmetric positive definite 3x3 A = [[a00, a01, a02], [., a11, a12],
    [., ., a22]] (b: (3, k)), by the adjugate: np.linalg.solve costs tens of microseconds here."""
    c00, c01, c02 = a11 * a22 - a12 * a12, a02 * a12 - a01 * a22, a01 * a12 - a02 * a11
    c11, c12, c22 = a00 * a22 - a02 * a02, a01 * a02 - a00 * a12, a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    return np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]]) @ b / det


class TactileSensorModel:
    """Renders the (left, right) tactile images from the contact state of ``model``/``data``."""

    def __init__(self, model: mujoco.MjModel, config: TactileConfig | None = None) -> None:
        self.model = model
        self.config = config or TactileConfig()
        c = self.config
        self.width, self.height = int(c.width), int(c.height)
        gx, gy = c.grid()
        self.nx = _grid_for(self.width, gx)
        self.ny = _grid_for(self.height, gy)
        self.cx, self.cy = self.width // self.nx, self.height // self.ny
        hx, hy = GEL_HALF_SIZE
        self.px_per_m = self.width / (2 * hx)
        self.cell_m = 2 * hx / self.nx
        self.cell_area_m2 = self.cell_m * 2 * hy / self.ny
        self.texel_m = c.texture_size_m / TEXELS_PER_FEATURE
        self.probe = PadContactProbe(model, (self.nx, self.ny), c.ray_origin_depth_m, c.ray_cutoff_m,
                                     texture_period_m=TEXTURE_TEXELS * self.texel_m)
        # grid node positions in full-resolution pixels (the node is the centre of its cell)
        self.node_x = ((np.arange(self.nx) + 0.5) * self.cx - 0.5).astype(np.float32)
        self.node_y = ((np.arange(self.ny) + 0.5) * self.cy - 0.5).astype(np.float32)
        self.gpx, self.gpy = np.meshgrid(self.node_x, self.node_y)
        base_x, base_y = np.meshgrid(np.arange(self.width, dtype=np.float32),
                                     np.arange(self.height, dtype=np.float32))
        self.base_xy = np.stack([base_x, base_y], axis=-1)
        self._cell_ix, self._cell_iy = np.meshgrid(np.arange(self.nx, dtype=np.float32),
                                                   np.arange(self.ny, dtype=np.float32))
        # depth moments (sum, first and second) in one matrix product: [1, x, y, x^2, xy, y^2]
        gx64, gy64 = self.gpx.ravel().astype(np.float64), self.gpy.ravel().astype(np.float64)
        self._moment_design = np.stack([np.ones_like(gx64), gx64, gy64, gx64 * gx64, gx64 * gy64, gy64 * gy64], axis=1)
        self._affine_design = np.stack([self.gpx.ravel(), self.gpy.ravel(), np.ones(self.gpx.size)], axis=1)
        self.last_contacts: tuple[PadContact, PadContact] | None = None
        self.reset(np.random.default_rng(0))

    # ------------------------------------------------------------------ episode set-up
    def reset(self, np_random: np.random.Generator) -> None:
        """Re-draw the per-episode randomisation (sensor parameters, patterns, noise) from ``np_random``."""
        if not isinstance(np_random, np.random.Generator):
            raise TypeError(ERR_RNG.format(got=np_random))
        # two hand-made sensor units: each draws its own gel, LED and camera (identical when r = 0,
        # which draws nothing, so the noise stream below is the same either way)
        self.pad_params = (self.config.randomized(np_random), self.config.randomized(np_random))
        c = self.config   # what both units share (vignetting, markers, exposure spread)
        seed = int(np_random.integers(2**63 - 1))
        rng = np.random.default_rng(seed)
        self._rng = np.random.default_rng(rng.integers(2**63 - 1))
        h, w = self.height, self.width
        self.vignette = vignette_gain(h, w, c.vignette)
        self.textures, self.gels_v, self.noise = [], [], []
        # per pad, (x, y) tuples: the gel's tangential load after play, and the lagged one it shows
        self._load_state = [(0.0, 0.0), (0.0, 0.0)]
        self._twist_state = [0.0, 0.0]
        self._gel_load = [(0.0, 0.0), (0.0, 0.0)]
        self._gel_twist = [0.0, 0.0]
        self._shear_m = [(0.0, 0.0), (0.0, 0.0)]   # per pad, the gel surface's (x, y) displacement
        self._twist_rad = [0.0, 0.0]                # and its rotation about the gel normal
        self._load_ratio = [0.0, 0.0]               # how close each contact was to sliding
        self._last_time: float | None = None
        markers = marker_layer(h, w, c.marker_spacing_m * self.px_per_m, c.marker_radius_m * self.px_per_m)
        for p in self.pad_params:
            tile = tileable_noise(rng, TEXTURE_TEXELS, TEXELS_PER_FEATURE) * np.float32(p.texture_contrast_grey)
            # 2x2 copies of the periodic tile: coordinates shifted into [0, T) stay inside the image,
            # which keeps cv2.remap on its fast (no border handling) path
            self.textures.append(np.ascontiguousarray(np.tile(tile, (2, 2))))
            gel = (np.float32(p.background_grey)
                   + gel_speckle(rng, h, w, p.speckle_size_m * self.px_per_m) * np.float32(p.speckle_contrast_grey)
                   + markers * np.float32(p.marker_contrast_grey))
            # vignetting is camera-fixed; warping the vignetted gel (smooth gain) is a negligible error
            self.gels_v.append((gel * self.vignette).astype(np.float32))
            self.noise.append(NoiseBank(rng, h, w, p.noise_std_grey))
        # drawn after the patterns, so a change of the spread leaves the gels' patterns as they were
        r = c.exposure_spread
        self.exposure = tuple(float(x) for x in rng.uniform(1 - r, 1 + r, 2)) if r > 0 else (1.0, 1.0)

    @property
    def params(self) -> TactileConfig:
        """The left sensor's parameters of this episode (both sensors' when ``randomize`` is 0)."""
        return self.pad_params[0]

    @property
    def gel_shear_m(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The gel surface's elastic (x, y) displacement on each pad (left, right) after the last
        :meth:`render`, m: the shear the images show, before the twist and the jitter."""
        return self._shear_m[0], self._shear_m[1]

    @property
    def friction_use(self) -> tuple[float, float]:
        """How close each pad's contact (left, right) was to sliding at the last :meth:`render`, 0-1:
        the soft-finger limit surface's load ratio (0 without contact, 1 sliding)."""
        return self._load_ratio[0], self._load_ratio[1]

    @property
    def gel_twist_rad(self) -> tuple[float, float]:
        """The gel surface's elastic rotation about its normal on each pad (left, right), rad."""
        return self._twist_rad[0], self._twist_rad[1]

    # ------------------------------------------------------------------ rendering
    def render(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Both tactile images (left, right): uint8 (height, width), y along gravity when upright."""
        contacts = self.probe.read(data)
        self.last_contacts = contacts
        t = float(data.time)
        dt = None if self._last_time is None or t < self._last_time else t - self._last_time
        tau = self.config.shear_relaxation_s   # not randomised: the same gel compound in both units
        self._lag = 1.0 if dt is None or tau <= 0 else 1.0 - math.exp(-dt / tau)
        self._last_time = t
        return self._render_pad(contacts[0], 0), self._render_pad(contacts[1], 1)

    def _up(self, grid: np.ndarray, roi: tuple[int, int, int, int], extrapolate: bool) -> np.ndarray:
        """Bilinear upsampling of grid cells ``roi`` = (row0, row1, col0, col1) to full resolution
        (``grid`` is (ny, nx) or (ny, nx, channels)); a view, not necessarily contiguous.

        The border is padded by one node (linear extrapolation or replication) so that edge pixels
        interpolate instead of clamping; integer cell sizes keep node centres exact.
        """
        if extrapolate:
            g = np.empty((self.ny + 2, self.nx + 2) + grid.shape[2:], np.float32)
            g[1:-1, 1:-1] = grid
            g[1:-1, 0] = 2 * grid[:, 0] - grid[:, 1]
            g[1:-1, -1] = 2 * grid[:, -1] - grid[:, -2]
            g[0] = 2 * g[1] - g[2]
            g[-1] = 2 * g[-2] - g[-3]
        else:
            g = cv2.copyMakeBorder(grid.astype(np.float32), 1, 1, 1, 1, cv2.BORDER_REPLICATE)
        r0, r1, c0, c1 = roi
        sub = g[r0:r1 + 2, c0:c1 + 2]
        big = cv2.resize(sub, ((c1 - c0 + 2) * self.cx, (r1 - r0 + 2) * self.cy), interpolation=cv2.INTER_LINEAR)
        return big[self.cy:self.cy + (r1 - r0) * self.cy, self.cx:self.cx + (c1 - c0) * self.cx]

    def _pixels(self, roi: tuple[int, int, int, int]) -> tuple[slice, slice]:
        r0, r1, c0, c1 = roi
        return slice(r0 * self.cy, r1 * self.cy), slice(c0 * self.cx, c1 * self.cx)

    @staticmethod
    def _bbox(mask: np.ndarray) -> tuple[int, int, int, int]:
        """(row0, row1, col0, col1) of the true cells of a non-empty boolean mask."""
        x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
        return y, y + h, x, x + w

    def _depth(self, c: PadContact, closest: float, side: int) -> np.ndarray:
        """Local indentation per cell (m); ``closest`` is the smallest gap (misses are +inf)."""
        p = self.pad_params[side]
        if not (c.fn > 0 and math.isfinite(closest)):
            return np.zeros((self.ny, self.nx), np.float32)
        delta = min(p.max_indent_m, p.indent_gain_m * c.fn ** p.indent_exponent)
        # a miss gives delta - inf = -inf, clamped to 0 like every cell beyond the indentation
        d = np.subtract(c.gap, closest)
        np.subtract(delta, d, out=d)
        return np.maximum(d, 0.0, out=d).astype(np.float32)

    def _play(self, c: PadContact, side: int, contact: bool) -> tuple[tuple[float, float], float]:
        """Tangential load (x, y) and twist the gel shows: play operators on the contact loads, then
        the viscoelastic lag; both reset when the pad loses contact. Scalar math on 2-vectors: the
        same values as numpy, a few microseconds less."""
        p = self.pad_params[side]
        if not contact:
            self._load_state[side] = self._gel_load[side] = (0.0, 0.0)
            self._twist_state[side] = self._gel_twist[side] = 0.0
            self._shear_m[side] = (0.0, 0.0)
            self._twist_rad[side] = 0.0
            self._load_ratio[side] = 0.0
            return (0.0, 0.0), 0.0
        fx, fy = float(c.ft[0]), float(c.ft[1])
        sx, sy = self._load_state[side]
        gx, gy = fx - sx, fy - sy
        norm = float(np.hypot(gx, gy))
        if norm > p.shear_hysteresis_n:
            r = p.shear_hysteresis_n / norm
            sx, sy = fx - gx * r, fy - gy * r
        self._load_state[side] = (sx, sy)
        tw = self._twist_state[side]
        tw = min(max(tw, c.tz - p.twist_hysteresis_nm), c.tz + p.twist_hysteresis_nm)
        self._twist_state[side] = tw
        a = self._lag
        lx, ly = self._gel_load[side]
        self._gel_load[side] = (lx + a * (sx - lx), ly + a * (sy - ly))
        self._gel_twist[side] += a * (tw - self._gel_twist[side])
        return self._gel_load[side], self._gel_twist[side]

    def _moments(self, depth: np.ndarray) -> tuple[float, float, float, np.ndarray]:
        """Total, centroid (x, y) in px and the 2x2 covariance of a depth grid (total > 0)."""
        m = depth.ravel().astype(np.float64) @ self._moment_design
        total = float(m[0])
        cx, cy = m[1] / total, m[2] / total
        cov = np.array([[m[3] / total - cx * cx, m[4] / total - cx * cy],
                        [m[4] / total - cx * cy, m[5] / total - cy * cy]])
        return total, float(cx), float(cy), cov

    def _tilt(self, depth: np.ndarray, ft: tuple[float, float], fn: float, side: int) -> np.ndarray:
        """Re-weight the depth linearly so its centroid moves by pressure_tilt_m * F_t / F_n."""
        lever = self.pad_params[side].pressure_tilt_m
        if lever <= 0 or fn <= 0 or not depth.any():
            return depth
        _, cx, cy, cov = self._moments(depth)
        shift = (lever * ft[0] / fn * self.px_per_m, lever * ft[1] / fn * self.px_per_m)  # full-res px
        # 2x2 solve in closed form (np.linalg.solve's overhead is most of the cost at this size)
        a, b, d = cov[0, 0] + 1e-6, cov[0, 1], cov[1, 1] + 1e-6
        det = a * d - b * b
        if not det > 0:
            return depth
        factor = np.multiply((d * shift[0] - b * shift[1]) / det, self.gpx - cx, dtype=np.float64)
        factor += 1.0
        factor += np.multiply((a * shift[1] - b * shift[0]) / det, self.gpy - cy, dtype=np.float64)
        # clipped: the centre of pressure cannot leave the contact (saturates for large loads)
        np.clip(factor, 0.0, 2.0, out=factor)
        factor *= depth
        return factor.astype(np.float32)

    def _compliances(self, pressure: np.ndarray, cx: float, cy: float, side: int) -> tuple[float, float, float]:
        """The gel surface's shear (m/N) and twist (rad/(N*m)) compliance over the contact where
        ``pressure`` (a depth grid, centroid (cx, cy) in px) is positive: the thin layer's t / (G A)
        and t / (G J), A its area and J its polar moment, each bounded by the half-space's value for
        the circle of the same area (the layer is no more compliant than an unbounded gel); and that
        circle's radius (m)."""
        cells = pressure > 0
        n = max(int(np.count_nonzero(cells)), 1)
        area = n * self.cell_area_m2
        rx = (self.gpx[cells] - cx) / self.px_per_m
        ry = (self.gpy[cells] - cy) / self.px_per_m
        polar = (float(rx @ rx + ry @ ry) + n * self.cell_area_m2 / 6.0) * self.cell_area_m2  # + each cell's own
        p = self.pad_params[side]
        c, t = p.gel_shear_compliance_m3_per_n, p.max_indent_m
        radius = math.sqrt(area / math.pi)
        return (c * min(1.0 / area, _MINDLIN_SHEAR / (t * radius)),
                c * min(1.0 / polar, _MINDLIN_TWIST / (t * radius**3)), radius)

    def _render_pad(self, c: PadContact, side: int) -> np.ndarray:
        p, rng = self.pad_params[side], self._rng
        closest = float(c.gap.min())   # NaN if any gap is NaN
        finite = (math.isfinite(c.fn) and math.isfinite(c.ft[0]) and math.isfinite(c.ft[1])
                  and math.isfinite(c.tz) and not math.isnan(closest))
        if not finite:
            warnings.warn(WARN_NONFINITE, RuntimeWarning, stacklevel=3)
            c = PadContact(0.0, np.zeros(2), 0.0, np.full_like(c.gap, np.inf), np.full_like(c.surf, np.nan))
            closest = math.inf
        depth = self._depth(c, closest, side)
        contact = bool(depth.max() > 0)
        before, twist_before = self._gel_load[side], self._gel_twist[side]
        ft, tz = self._play(c, side, contact)
        depth = self._tilt(depth, ft, c.fn, side) if contact else depth
        z = rng.standard_normal(3)   # one draw per frame: gain flicker and the (x, y) jitter
        gain = self.exposure[side] * (1.0 + p.gain_flicker_std * float(z[0]))
        jx, jy = float(z[1]) * p.jitter_std_m * self.px_per_m, float(z[2]) * p.jitter_std_m * self.px_per_m
        noise = self.noise[side].draw(rng)
        if not contact:
            return cv2.addWeighted(self.gels_v[side], gain, noise, 1.0, 0.0, dtype=cv2.CV_8U)

        # elastic displacement of the gel surface (full-res pixels), spread around the contact; the
        # jitter is micro-vibration of the held object, so it also lives where the object touches
        sigma = max(p.shear_spread_m / self.cell_m, 0.5)
        wgt = cv2.GaussianBlur(depth, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
        wgt /= max(float(wgt.max()), 1e-12)
        _, cxp, cyp, _ = self._moments(depth)
        # incremental, as in Mindlin-Deresiewicz: contact area that joins after a load change carries
        # none of it, so tightening the grip at a constant load does not move the gel back. The
        # contact is that of the tilted pressure: cells the tilt unloads carry no load either
        shear_c, twist_c, radius = self._compliances(depth, cxp, cyp, side)
        ratio = _load_ratio(c, radius)
        if p.partial_slip:
            slip = partial_slip_factor(self._load_ratio[side], ratio)
            shear_c, twist_c = shear_c * slip, twist_c * slip
        self._load_ratio[side] = ratio
        ox, oy = self._shear_m[side]
        self._shear_m[side] = (ox + shear_c * (ft[0] - before[0]), oy + shear_c * (ft[1] - before[1]))
        self._twist_rad[side] += twist_c * (tz - twist_before)
        sx, sy = (u * self.px_per_m for u in self._shear_m[side])
        theta = self._twist_rad[side]
        u = np.empty((self.ny, self.nx, 2), np.float32)
        ux, uy = u[..., 0], u[..., 1]
        np.multiply(wgt, sx + jx - theta * (self.gpy - cyp), out=ux)
        np.multiply(wgt, sy + jy + theta * (self.gpx - cxp), out=uy)

        img = self.gels_v[side].copy()
        roi = self._bbox(wgt > 0.02)
        rs, cs = self._pixels(roi)
        # one 2-channel (x, y) map per remap: half the upsampling calls of separate x/y maps
        maps = self.base_xy[rs, cs] - self._up(u, roi, True)
        view = img[rs, cs]
        warped = cv2.remap(self.gels_v[side], maps, None, cv2.INTER_LINEAR, dst=view, borderMode=cv2.BORDER_REFLECT)
        if warped is not view:  # an OpenCV that cannot write into a strided view returns a new array
            view[...] = warped
        croi = self._bbox(depth > 0)
        rs, cs = self._pixels(croi)
        layer = self._contact_layer(c, depth, ux, uy, side, croi)
        layer *= self.vignette[rs, cs]
        img[rs, cs] += layer
        return cv2.addWeighted(img, gain, noise, 1.0, 0.0, dtype=cv2.CV_8U)

    def _brightness(self, depth: np.ndarray, side: int) -> np.ndarray:
        """Brightness change of the pressed gel (grey levels) for local indentation ``depth`` (m):
        linear at small depth, saturating at ``depth_saturation_grey`` (bounded reflective-layer
        shading/occlusion), so the image's contact intensity grows sublinearly with load."""
        p = self.pad_params[side]
        lin = (p.depth_gain_grey_per_mm * 1e3) * depth
        sat = p.depth_saturation_grey
        if sat <= 0:
            return lin
        # sat * -expm1(-lin / sat), in place: the sign moves onto sat, which rounds the same
        out = np.divide(lin, -sat, out=lin)
        np.expm1(out, out=out)
        out *= -sat
        return out

    def _contact_layer(self, c: PadContact, depth: np.ndarray, ux: np.ndarray, uy: np.ndarray,
                       side: int, roi: tuple[int, int, int, int]) -> np.ndarray:
        """Depth brightness + shading + object texture imprint in ``roi`` (grey levels, before vignette)."""
        p = self.pad_params[side]
        half = 0.5 / self.cell_m
        gx_ = cv2.Sobel(depth, cv2.CV_32F, 1, 0, ksize=1, scale=half, borderType=cv2.BORDER_REPLICATE)
        gy_ = cv2.Sobel(depth, cv2.CV_32F, 0, 1, ksize=1, scale=half, borderType=cv2.BORDER_REPLICATE)
        light = (math.cos(p.light_angle_rad), math.sin(p.light_angle_rad))
        shade = np.empty((self.ny, self.nx, 2), np.float32)   # (overlay, texture visibility)
        np.add(self._brightness(depth, side), p.shading_gain_grey * (gx_ * light[0] + gy_ * light[1]), out=shade[..., 0])
        shade[..., 1] = np.clip(depth / p.texture_full_depth_m, 0.0, 1.0)  # (clip into a strided view is slow)
        # the imprint lives on the gel surface, so it is carried by the gel's shear too (this is what
        # moves the centre of pressure when the tangential load changes)
        cell_maps = np.empty((self.ny, self.nx, 2), np.float32)
        np.subtract(self._cell_ix, ux / self.cx, out=cell_maps[..., 0])
        np.subtract(self._cell_iy, uy / self.cy, out=cell_maps[..., 1])
        shade = cv2.remap(shade, cell_maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

        hit = np.isfinite(c.surf[..., 0]).reshape(-1, 1)
        tex = c.surf.reshape(-1, 2) / self.texel_m
        # least-squares affine fit via the 3x3 normal equations (regularised: a line of hits is rank 2);
        # the normal matrix holds sums of products of half-integer pixel centres, exact in float64
        n, sx, sy, sxx, sxy, syy = (hit.ravel().astype(np.float64) @ self._moment_design).tolist()
        reg = 1e-9 * (sxx + syy + n)
        rhs = self._affine_design.T @ np.where(hit, tex, 0.0)
        coef = _solve_sym3(sxx + reg, sxy, sx, syy + reg, sy, n + reg, rhs)
        # misses take the affine fit, so interpolation near the contact edge stays on the surface
        tex = np.where(hit, tex, self._affine_design @ coef)
        jac = coef[:2]                                    # d(texel)/d(pixel)
        tmap = np.empty((self.ny, self.nx, 2), np.float32)
        tex = tex.reshape(self.ny, self.nx, 2)
        np.subtract(tex[..., 0], jac[0, 0] * ux + jac[1, 0] * uy, out=tmap[..., 0])
        np.subtract(tex[..., 1], jac[0, 1] * ux + jac[1, 1] * uy, out=tmap[..., 1])
        lowest = np.array([tmap[..., 0].min(), tmap[..., 1].min()], np.float32)  # per-channel: a strided min is slow
        tmap -= np.floor(lowest / TEXTURE_TEXELS) * TEXTURE_TEXELS
        tex_img = cv2.remap(self.textures[side], self._up(tmap, roi, True), None,
                            cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        shade = self._up(shade, roi, False)
        tex_img *= shade[..., 1]
        tex_img += shade[..., 0]
        return tex_img
