"""Per-pad contact state for the tactile camera model: loads from contact forces, gap map by ray casting.

Everything is expressed in the pad's tactile-site frame (``conventions.TACTILE_SITES``): x = image
columns, y = image rows (along gravity when upright), z = gel outward normal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from tactilereflex_gym.sim.conventions import (
    GEL_CROWN_RADIUS,
    GEL_FLAT_HALF_LEN,
    GEL_HALF_SIZE,
    OBJECT_GEOM_GROUP,
    OBJECT_IMAGE_GROUP,
    PAD_GEOMS,
    TACTILE_SITES,
)

ERR_MISSING_NAME = (
    "the MuJoCo model has no {kind} named {name!r}; the tactile model needs the names of "
    "tactilereflex_gym.sim.conventions (pad geoms {pads}, sites {sites})"
)
ERR_NO_OBJECT = (
    "the MuJoCo model has no geom in group {group} (OBJECT_GEOM_GROUP); put every geom of the grasped "
    "object in that group so the tactile rays can see it"
)

# plain ints: ``np.int32(5) in (enum, ...)`` is False (tuple membership compares enum == int32)
_CURVED_GEOMS = (int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_CAPSULE))


@dataclass
class PadContact:
    """Loads and geometry seen by one pad at one instant (site frame)."""

    fn: float
    """Normal force pressing the object onto the gel, N (>= 0)."""
    ft: np.ndarray
    """Tangential load the object exerts on the gel, (x, y) N."""
    tz: float
    """Torque the object exerts on the gel about its normal through the load centre, N*m."""
    gap: np.ndarray
    """(rows, cols) distance from gel surface to object surface along the normal, m (inf: no object)."""
    surf: np.ndarray
    """(rows, cols, 2) object-surface coordinates of each ray hit, m (NaN where no hit)."""
    friction: float = 0.0
    """Sliding friction coefficient of the pad-object contact (normal-force-weighted over its points)."""


class PadContactProbe:
    """Reads :class:`PadContact` for both pads from a MuJoCo model/data pair."""

    def __init__(self, model: mujoco.MjModel, grid: tuple[int, int], origin_depth_m: float,
                 cutoff_m: float, texture_period_m: float) -> None:
        self.model = model
        self.period = float(texture_period_m)
        self.nx, self.ny = grid
        self.h = float(origin_depth_m)
        self.cutoff = float(cutoff_m)
        self.site_ids = [self._id(mujoco.mjtObj.mjOBJ_SITE, n, "site") for n in TACTILE_SITES]
        self.pad_ids = [self._id(mujoco.mjtObj.mjOBJ_GEOM, n, "geom") for n in PAD_GEOMS]
        self.object_geom = np.asarray(model.geom_group) == OBJECT_GEOM_GROUP
        if not self.object_geom.any():
            raise ValueError(ERR_NO_OBJECT.format(group=OBJECT_GEOM_GROUP))
        self.geomgroup = np.zeros(6, np.uint8)
        imaged = np.asarray(model.geom_group) == OBJECT_IMAGE_GROUP
        self.geomgroup[OBJECT_IMAGE_GROUP if imaged.any() else OBJECT_GEOM_GROUP] = 1
        hx, hy = GEL_HALF_SIZE
        xs = ((np.arange(self.nx) + 0.5) / self.nx * 2 - 1) * hx
        ys = ((np.arange(self.ny) + 0.5) / self.ny * 2 - 1) * hy
        self.gx, self.gy = np.meshgrid(xs, ys)
        # the crowned gel surface lies this far behind the crest plane the rays are measured from
        off = np.clip(np.abs(self.gy) - GEL_FLAT_HALF_LEN, 0.0, GEL_CROWN_RADIUS)
        self.crown_sag = (GEL_CROWN_RADIUS - np.sqrt(GEL_CROWN_RADIUS**2 - off**2)).ravel()
        # rays from a pinhole h behind the gel through each grid point: dist == 1 at the gel surface
        self.vec_site = np.stack([self.gx.ravel(), self.gy.ravel(), np.full(self.gx.size, self.h)], axis=1)
        self.nray = self.gx.size
        self._geomid = np.zeros(self.nray, np.int32)
        self._dist = np.zeros(self.nray, np.float64)
        self._f6 = np.zeros(6)

    def _id(self, kind: mujoco.mjtObj, name: str, label: str) -> int:
        i = mujoco.mj_name2id(self.model, kind, name)
        if i < 0:
            raise ValueError(ERR_MISSING_NAME.format(kind=label, name=name, pads=PAD_GEOMS, sites=TACTILE_SITES))
        return i

    def read(self, data: mujoco.MjData) -> tuple[PadContact, PadContact]:
        """Both pads' contact state (left, right)."""
        return self._pad(data, 0), self._pad(data, 1)

    # ------------------------------------------------------------------ loads
    def _loads(self, data: mujoco.MjData, side: int, pos: np.ndarray, rot: np.ndarray):
        m, pad = self.model, self.pad_ids[side]
        ncon = data.ncon
        if ncon == 0:
            return 0.0, np.zeros(2), 0.0, 0.0
        g = data.contact.geom[:ncon]
        sel = np.nonzero(((g[:, 0] == pad) & self.object_geom[g[:, 1]])
                         | ((g[:, 1] == pad) & self.object_geom[g[:, 0]]))[0]
        if sel.size == 0:
            return 0.0, np.zeros(2), 0.0, 0.0
        # gathered once: indexing data.contact[i] builds a struct wrapper per contact
        con = data.contact
        frames = con.frame[sel].reshape(-1, 3, 3)
        flip = g[sel, 1] != pad
        forces, torques = np.empty((sel.size, 3)), np.empty((sel.size, 3))
        for j, i in enumerate(sel.tolist()):
            mujoco.mj_contactForce(m, data, i, self._f6)
            # mj_contactForce is the force of geom1 on geom2 in the contact frame
            sign = -1.0 if flip[j] else 1.0
            forces[j] = sign * (frames[j].T @ self._f6[:3])
            torques[j] = sign * (frames[j].T @ self._f6[3:])
        f = forces @ rot                       # site frame, force on the pad
        tq = torques @ rot
        p = (con.pos[sel] - pos) @ rot
        fn_each = np.maximum(-f[:, 2], 0.0)    # the object pushes the gel towards -z
        fn = float(fn_each.sum())
        if fn <= 0.0 or not math.isfinite(fn):
            return 0.0, np.zeros(2), 0.0, 0.0
        centre = (fn_each[:, None] * p).sum(0) / fn
        r = p - centre
        tz = float((r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]).sum() + tq[:, 2].sum())
        ft = f[:, :2].sum(0)
        if not (math.isfinite(ft[0]) and math.isfinite(ft[1]) and math.isfinite(tz)):
            return 0.0, np.zeros(2), 0.0, 0.0
        mu = float(fn_each @ con.friction[sel, 0]) / fn
        return fn, ft, tz, mu

    # ------------------------------------------------------------------ geometry
    def _pad(self, data: mujoco.MjData, side: int) -> PadContact:
        m = self.model
        sid = self.site_ids[side]
        pos = data.site_xpos[sid].copy()
        rot = data.site_xmat[sid].reshape(3, 3).copy()   # columns: site axes in world
        fn, ft, tz, mu = self._loads(data, side, pos, rot)

        pnt = pos - rot[:, 2] * self.h
        vec = self.vec_site @ rot.T
        mujoco.mj_multiRay(m, data, pnt, vec.ravel(), self.geomgroup, 1, -1, self._geomid, self._dist,
                           None, self.nray, (self.h + self.cutoff) * 2.0)
        dist, geomid = self._dist, self._geomid
        # computed for every ray (misses are masked out): cheaper than gathering the hits first
        gap = (dist - 1.0) * self.h + self.crown_sag
        keep = (geomid >= 0) & (dist >= 0) & (gap <= self.cutoff)
        gap = np.where(keep, gap, np.inf)
        surf = np.full((self.nray, 2), np.nan)
        hit = np.flatnonzero(keep)
        if hit.size:
            # take() is several times faster than fancy indexing of rows
            points = pnt + dist.take(hit)[:, None] * vec.take(hit, axis=0)
            self._surface_coords(data, geomid.take(hit), points, rot[:, 2], surf, hit)
        return PadContact(fn=fn, ft=ft, tz=tz, gap=gap.reshape(self.ny, self.nx),
                          surf=surf.reshape(self.ny, self.nx, 2), friction=mu)

    def _surface_coords(self, data: mujoco.MjData, geoms: np.ndarray, points: np.ndarray,
                        normal: np.ndarray, surf: np.ndarray, rows: np.ndarray) -> None:
        """Writes into ``surf[rows]`` 2-D coordinates fixed to the object's surface (so texture
        moves when the object slips) of ``points`` on ``geoms``."""
        first = int(geoms[0])
        groups = [first] if bool((geoms == first).all()) else [int(g) for g in np.unique(geoms)]
        for g in groups:
            if len(groups) == 1:
                pts, dst = points, rows
            else:
                k = geoms == g
                pts, dst = points[k], rows[k]
            gm = data.geom_xmat[g].reshape(3, 3)
            local = (pts - data.geom_xpos[g]) @ gm
            # one column at a time: 1-D fancy assignment is much faster than assigning (n, 2) rows
            if int(self.model.geom_type[g]) in _CURVED_GEOMS:
                # the circumference is stretched to a whole number of texture periods so that the
                # angle seam is invisible; coordinates are unwrapped around the first hit
                radius = float(self.model.geom_size[g][0])
                circ = max(1, round(2 * np.pi * radius / self.period)) * self.period
                s = np.arctan2(local[:, 1], local[:, 0]) / (2 * np.pi) * circ
                surf[dst, 0] = s[0] + np.mod(s - s[0] + circ / 2, circ) - circ / 2
                # along the axis from the body origin: fixed to the object, wherever the geom sits in it
                surf[dst, 1] = (pts - data.xpos[self.model.geom_bodyid[g]]) @ gm[:, 2]
            else:
                # flat face: drop the geom axis most aligned with the gel normal
                drop = int(np.argmax(np.abs(normal @ gm)))
                keep = [a for a in range(3) if a != drop]
                surf[dst, 0] = local[:, keep[0]]
                surf[dst, 1] = local[:, keep[1]]
