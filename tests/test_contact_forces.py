"""contact_forces (the batched contact-force read used by the world and the tactile probe) equals
mujoco.mj_contactForce contact by contact, for both friction cone types."""

import mujoco
import numpy as np
import pytest

from tactilereflex_gym.sim.contact_forces import contact_forces
from tactilereflex_gym.sim.tactile_testscene import build_test_scene, squeeze


@pytest.mark.parametrize("cone", [mujoco.mjtCone.mjCONE_ELLIPTIC, mujoco.mjtCone.mjCONE_PYRAMIDAL])
def test_contact_forces_equal_mj_contact_force(cone):
    model, data = build_test_scene()
    model.opt.cone = cone
    squeeze(model, data, 2.0, 0.3)
    assert data.ncon > 0
    ids = np.arange(data.ncon)
    expected = np.zeros((data.ncon, 6))
    for i in ids:
        mujoco.mj_contactForce(model, data, int(i), expected[i])
    got = contact_forces(model, data, ids)
    assert np.array_equal(got, expected)
    assert np.abs(got).max() > 0
    assert contact_forces(model, data, ids[:0]).shape == (0, 6)
