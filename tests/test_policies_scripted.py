"""ScriptedPourPolicy: IK plan on the simulator's own arm model, tilt profile, guards."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from policies.contract_stub import ContractStubEnv
from policies.scripted_pour import IK_TOLERANCE, ScriptedPourPolicy, TiltProfile


class _SceneOnly:
    """The bare MuJoCo scene of Pour-v0 (arm, gripper, cup, target) without the env around it."""

    def __init__(self) -> None:
        from tactilereflex_gym.sim.scene import build_model, reset_to_home

        self.model = build_model("soft", 45.0)
        self.data = mujoco.MjData(self.model)
        reset_to_home(self.model, self.data)
        self.unwrapped = self
        self.arm_mode = "joint"
        self.control_hz = 12.0


@pytest.fixture(scope="module")
def scene():
    return _SceneOnly()


def _tilt_deg(scene, policy, q) -> float:
    d = mujoco.MjData(scene.model)
    d.qpos[scene.model.jnt_qposadr[policy.joint_ids]] = q[:6]
    mujoco.mj_kinematics(scene.model, d)
    mat = d.site_xmat[scene.model.site("grip_center").id].reshape(3, 3)
    return float(np.degrees(np.arccos(np.clip(-mat[2, 0], -1, 1))))  # cup axis = -gripper x


TARGET = np.array([0.238, 0.0, 0.0])  # where Pour-v0's demonstration pours


@pytest.mark.parametrize(
    "profile",
    [TiltProfile(), TiltProfile(tilt_deg=80.0, shape="linear", t_tilt=3.0)],
)
def test_plan_reaches_the_profile_without_touching_the_env(scene, profile):
    qpos_before = scene.data.qpos.copy()
    pol = ScriptedPourPolicy(scene, profile, target_pos=TARGET)
    actions = []
    while not pol.finished:
        actions.append(pol.act())
    np.testing.assert_array_equal(scene.data.qpos, qpos_before)
    assert len(actions) == int(np.floor(profile.duration * 12.0)) + 1
    assert pol.ik_residual_max < IK_TOLERANCE  # every planned pose is reachable
    tilts = np.array([_tilt_deg(scene, pol, a) for a in actions])
    assert tilts.max() == pytest.approx(profile.tilt_deg, abs=0.5)
    assert tilts[0] < 0.5 and tilts[-1] < 0.5  # upright at the start and after the return
    assert all(a[6] == 0.0 and a[7] == profile.grasp_effort for a in actions)  # close intent throughout


def test_unreachable_profile_is_reported(scene):
    pol = ScriptedPourPolicy(scene, TiltProfile(tilt_deg=60.0, axis="approach"), target_pos=TARGET)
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
