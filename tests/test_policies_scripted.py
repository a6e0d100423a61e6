"""ScriptedPourPolicy: IK plan on the simulator's own arm model, tilt profile, guards."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from tactilereflex_gym.policies.contract_stub import ContractStubEnv
from tactilereflex_gym.policies.scripted_pour import IK_TOLERANCE, ScriptedPourPolicy, TiltProfile


@pytest.fixture(scope="module")
def scene():
    """Pour-v0 after reset (the policy only reads its MuJoCo model and state)."""
    from tactilereflex_gym.policies.learning_env import LearningEnvConfig, make_base_env

    env = make_base_env(LearningEnvConfig(tactile_resolution=(120, 160)))
    env.reset(seed=0)
    return env


def _tilt_deg(policy, q) -> float:
    d = mujoco.MjData(policy.model)
    d.qpos[policy.model.jnt_qposadr[policy.joint_ids]] = q[:6]
    mujoco.mj_kinematics(policy.model, d)
    mat = d.site_xmat[policy.model.site("grip_center").id].reshape(3, 3)
    return float(np.degrees(np.arccos(np.clip(-mat[2, 0], -1, 1))))  # cup axis = -gripper x


@pytest.mark.parametrize(
    "profile",
    [TiltProfile(), TiltProfile(tilt_deg=80.0, shape="linear", t_tilt=3.0, pour_offset=(-0.03, 0.01))],
)
def test_plan_reaches_the_profile_without_touching_the_env(scene, profile):
    pol = ScriptedPourPolicy(scene, profile)
    qpos_before = pol.data.qpos.copy()
    actions = []
    while not pol.finished:
        actions.append(pol.act())
    np.testing.assert_array_equal(pol.data.qpos, qpos_before)
    assert len(actions) == int(np.floor(profile.duration * pol.control_hz)) + 1
    assert pol.ik_residual_max < IK_TOLERANCE  # every planned pose is reachable
    tilts = np.array([_tilt_deg(pol, a) for a in actions])
    assert tilts.max() == pytest.approx(profile.tilt_deg, abs=0.5)
    assert tilts[0] < 0.5 and tilts[-1] < 0.5  # upright at the start and after the return
    assert all(a[6] == 0.0 and a[7] == profile.grasp_effort for a in actions)  # close intent throughout


def test_unreachable_profile_is_reported(scene):
    pol = ScriptedPourPolicy(scene, TiltProfile(tilt_deg=140.0, pour_height_m=0.0))
    with pytest.warns(UserWarning, match="not reachable"):
        while not pol.finished:
            pol.act()
    assert pol.ik_residual_max > 0.01


def test_guards(scene):
    with pytest.raises(ValueError, match="invalid tilt profile"):
        TiltProfile(shape="cubic")
    with pytest.raises(ValueError, match="invalid tilt profile"):
        TiltProfile(tilt_deg=200.0)
    with pytest.raises(TypeError, match="needs a MuJoCo env"):
        ScriptedPourPolicy(ContractStubEnv())
