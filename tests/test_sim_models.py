"""Arm kinematics, IK, cup specs, the water model and the shipped demonstration."""

import math

import mujoco
import numpy as np
import pytest

from tactilereflex_gym.contract import PIPER_HOME_QPOS
from tactilereflex_gym.sim import liquid as lq
from tactilereflex_gym.sim import piper_arm, scene
from tactilereflex_gym.sim.cup import ERR_BAD_SPEC, SOFT_CUP, CupSpec
from tactilereflex_gym.sim.world import SimWorld, grasped_hold


def test_dh_matches_piper_sdk_and_mujoco():
    fk_mod = pytest.importorskip("piper_sdk.kinematics.piper_fk")
    fk = fk_mod.C_PiperForwardKinematics(1)
    model = scene.build_model("soft", 0.0)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = np.array([rng.uniform(lo, hi) for lo, hi in piper_arm.JOINT_LIMITS])
        T = piper_arm.dh_forward(q)
        np.testing.assert_allclose(T[:3, 3] * 1000, fk.CalFK(list(q))[-1][:3], atol=1e-6)
        data.qpos[:6] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.body("link6").xpos, T[:3, 3], atol=1e-9)
        np.testing.assert_allclose(data.body("link6").xmat.reshape(3, 3), T[:3, :3], atol=1e-9)


def test_home_pose_puts_pads_around_cup():
    model = scene.build_model("soft", 45.0)
    data = mujoco.MjData(model)
    scene.reset_to_home(model, data)
    np.testing.assert_allclose(data.site("grip_center").xpos, scene.GRASP_POS, atol=1e-4)
    # image y axis of both sensors along gravity at the home pose
    for s in ("tactile_left", "tactile_right"):
        y_axis = data.site(s).xmat.reshape(3, 3)[:, 1]
        np.testing.assert_allclose(y_axis, [0, 0, -1], atol=1e-4)
    assert data.ten_length[model.tendon("stroke").id] == pytest.approx(0.07, abs=1e-6)


def test_the_shared_home_pose_is_the_sims_inverse_kinematics():
    np.testing.assert_allclose(scene.solve_home_qpos(), PIPER_HOME_QPOS, atol=1e-9)
    flange = piper_arm.dh_forward(np.asarray(PIPER_HOME_QPOS))
    np.testing.assert_allclose(flange[:3, 3], [0.185, 0.0, 0.200], atol=1e-6)


def test_a_held_pose_does_not_sag_and_the_pads_close_where_intended():
    """Every moving body is gravity-compensated like the Piper's controller, the gripper too: the
    grip centre holds the home pose to 0.1 mm over seconds, open and when closed on the cup."""
    world = SimWorld("soft", 45.0)
    site = world.model.site("grip_center").id
    world.step(3.0)
    np.testing.assert_allclose(world.data.site_xpos[site], scene.GRASP_POS, atol=1e-4)
    held = grasped_hold("soft", 45.0, effort=1200.0, remove_support=False, settle_s=2.0)
    np.testing.assert_allclose(held.data.site_xpos[site], scene.GRASP_POS, atol=1e-4)
    # each pad's contact centre sits at its own centre (site frame): the grasp is where it was meant
    # (without compensation on the gripper it sat 0.35 mm off, the grip 1.9 mm low)
    np.testing.assert_allclose(held.last["pad_cop_m"], 0.0, atol=1e-4)


def test_link_inertials_follow_the_urdf():
    """Moving mass 2.2 kg (URDF links 1-8), each link's inertia positive definite as compiled."""
    model = scene.build_model("soft", 0.0)
    arm = [model.body(f"link{i}").id for i in range(1, 7)]
    subtree = float(model.body_subtreemass[arm[0]])
    assert subtree == pytest.approx(sum(m for m, _, _ in piper_arm.LINK_INERTIALS) + 2 * piper_arm.FINGER_MASS)
    assert subtree == pytest.approx(2.2, abs=0.06)
    assert all(np.all(model.body_inertia[b] > 0) for b in arm)


def test_cup_spec_validation_names_the_parameter():
    with pytest.raises(ValueError, match="wall_stiffness"):
        CupSpec(wall_stiffness=-1.0)
    with pytest.raises(ValueError, match="grasp_height"):
        CupSpec(grasp_height=0.2)
    assert "invalid cup parameter" in ERR_BAD_SPEC
    r = SOFT_CUP.randomized(np.random.default_rng(0))
    assert r != SOFT_CUP and abs(r.mass / SOFT_CUP.mass - 1) <= 0.12 + 1e-12


def _tilt(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def test_water_com_and_capacity():
    w = lq.LiquidModel(0.028, 0.055, 45.0)
    up = w.com(np.eye(3))
    assert abs(up[0]) < 2e-4 and up[2] == pytest.approx(0.5 * 45e-6 / (math.pi * 0.028**2), rel=0.05)
    # tilting moves the water towards the low lip and shrinks what the cup can hold
    assert w.com(_tilt(40))[0] > 0.004
    caps = [w.capacity(_tilt(a)) for a in (0, 30, 60, 90)]
    assert caps[0] == pytest.approx(w.cyl_volume, rel=0.01) and all(np.diff(caps) < 0) and caps[-1] < 1e-6


def test_water_is_conserved_and_stream_lands_in_target():
    w = lq.LiquidModel(0.028, 0.055, 90.0)
    R = _tilt(100)
    pos = np.array([0.0, 0.0, 0.3])
    lip = w.lip_point(pos, R)
    for _ in range(50):
        w.update(0.02, pos, R, np.array([lip[0] + 0.02, lip[1], 0.0]), 0.045, 0.05)
    total = w.remaining_ml + w.tally.poured_ml + w.tally.spilled_ml
    assert total == pytest.approx(90.0, abs=1e-9) and w.tally.poured_ml > 80 and w.tally.spilled_ml == 0
    w2 = lq.LiquidModel(0.028, 0.055, 90.0)
    for _ in range(50):
        w2.update(0.02, pos, R, np.array([1.0, 1.0, 0.0]), 0.045, 0.05)
    assert w2.tally.poured_ml == 0 and w2.tally.spilled_ml > 80
    with pytest.raises(ValueError, match="capacity"):
        lq.LiquidModel(0.028, 0.055, 200.0)


def test_shipped_demo_regenerates_and_speed_scales():
    from tactilereflex_gym.envs.pour_env import PourEnv, _load_demo
    from tactilereflex_gym.sim.make_trajectory import generate

    shipped = _load_demo()
    fresh = generate()
    np.testing.assert_allclose(fresh["q"], shipped["q"], atol=1e-6)
    np.testing.assert_allclose(fresh["target_pos"], shipped["target_pos"], atol=1e-9)
    slow = PourEnv(tactile=None, speed=0.5).demo_trajectory()
    fast = PourEnv(tactile=None, speed=2.0).demo_trajectory()
    assert slow["t"][-1] == pytest.approx(4 * fast["t"][-1], rel=0.02)
    with pytest.raises(ValueError, match="speed"):
        PourEnv(tactile=None, speed=0.0)


def test_support_removal_lowers_block_and_world_state_roundtrip():
    w = SimWorld("soft", 45.0)
    z0 = w.data.mocap_pos[0][2]
    w.remove_support()
    w.step(1.0)
    assert w.data.mocap_pos[0][2] == pytest.approx(z0 - 0.04)
    st = w.get_state()
    w2 = SimWorld("soft", 45.0)
    w2.set_state(st)
    a, b = w.step(0.25), w2.step(0.25)
    np.testing.assert_array_equal(a["pad_normal_force"], b["pad_normal_force"])
