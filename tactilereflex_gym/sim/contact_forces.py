"""Contact forces of several contacts at once, without a Python call per contact."""

from __future__ import annotations

import mujoco
import numpy as np


def contact_forces(model: mujoco.MjModel, data: mujoco.MjData, ids: np.ndarray) -> np.ndarray:
    """(len(ids), 6) force:torque of contacts ``ids`` in their contact frames, each row equal to
    ``mujoco.mj_contactForce`` for that contact.

    With elliptic cones (and frictionless contacts) ``mj_contactForce`` only copies the contact's
    ``efc_force`` entries, so the rows are gathered directly; pyramidal cones need MuJoCo's decoding.
    """
    out = np.zeros((len(ids), 6))
    if model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL:
        for row, i in zip(out, ids, strict=True):
            mujoco.mj_contactForce(model, data, int(i), row)
        return out
    efc = data.efc_force
    for row, adr, dim in zip(out, data.contact.efc_address[ids], data.contact.dim[ids], strict=True):
        if adr >= 0:  # excluded contacts have no constraint rows (and no force)
            row[:dim] = efc[adr:adr + dim]
    return out
