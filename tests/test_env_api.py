"""Gymnasium/SB3 API, spaces, determinism, pickling and bad-input handling of the MuJoCo envs."""

import pickle

import gymnasium as gym
import numpy as np
import pytest

from tactilereflex_gym.envs import register_envs
from tactilereflex_gym.envs import sim_base as sb
from tactilereflex_gym.envs.calibration_env import CalibrationProtocolEnv
from tactilereflex_gym.envs.grasp_perturb_env import GraspPerturbEnv
from tactilereflex_gym.envs.pour_env import PourEnv
from tactilereflex_gym.sim import cup as cupmod
from tactilereflex_gym.sim.liquid import ERR_VOLUME as LIQ_ERR_VOLUME
from tactilereflex_gym.sim.tactile import TactileConfig

SMALL = TactileConfig(width=64, height=48)


def _close_action(env, stroke=0.045, effort=1200.0):
    return np.concatenate([env.home_arm_action(), [stroke, effort]]).astype(np.float32)


def test_registered_ids_make():
    register_envs()
    for env_id in ("TactileReflex/Pour-v0", "TactileReflex/GraspPerturb-v0", "TactileReflex/CalibrationProtocol-v0"):
        env = gym.make(env_id, tactile=None).unwrapped
        obs, info = env.reset(seed=1)
        assert "tactile" not in obs and info["is_success"] in (True, False)
        assert env.gripper_tactile_contract.stroke_index == 6


def test_spaces_match_contract():
    env = PourEnv(tactile=SMALL, policy_tactile_size=(24, 32))
    assert env.action_space.shape == (8,)
    obs, _ = env.reset(seed=0)
    assert obs["tactile"].shape == (2, 24, 32) and obs["tactile"].dtype == np.uint8
    left, right = env.tactile_frames()
    assert left.shape == (48, 64)
    assert set(obs) == {"arm_qpos", "gripper", "tactile"}
    for k in ("pad_normal_force", "drift_angle_deg", "water_poured_ml"):
        assert k not in obs


def _rollout(env, seed, n=30):
    env.reset(seed=seed)
    out = []
    for _ in range(n):
        obs, r, term, trunc, info = env.step(_close_action(env))
        out.append((obs["arm_qpos"].copy(), obs["gripper"].copy(), r, info["pad_normal_force"].copy()))
    return out


def test_deterministic_for_a_seed():
    a = _rollout(GraspPerturbEnv(tactile=None), seed=3)
    b = _rollout(GraspPerturbEnv(tactile=None), seed=3)
    for x, y in zip(a, b, strict=True):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(u, v)
    e1, e2 = GraspPerturbEnv(tactile=None), GraspPerturbEnv(tactile=None)
    e1.reset(seed=3)
    e2.reset(seed=4)
    assert e1.timeline() != e2.timeline()


def test_randomization_follows_seed():
    env = PourEnv(tactile=None)
    env.reset(seed=1)
    s1 = env.world.spec
    env.reset(seed=2)
    s2 = env.world.spec
    env.reset(seed=1)
    assert env.world.spec == s1 and s1 != s2


def test_pickle_roundtrip_continues_identically():
    env = GraspPerturbEnv(tactile=SMALL)
    env.reset(seed=5)
    for _ in range(20):
        env.step(_close_action(env))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(15):
        o1, r1, *_ , i1 = env.step(_close_action(env))
        o2, r2, *_ , i2 = clone.step(_close_action(clone))
        np.testing.assert_allclose(o1["gripper"], o2["gripper"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(i1["pad_normal_force"], i2["pad_normal_force"], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(o1["tactile"], o2["tactile"])


def test_reward_terms_sum_to_reward():
    env = PourEnv(tactile=None)
    env.reset(seed=0)
    for k in range(10):
        _, r, _, _, info = env.step(env.demo_action(k))
        assert abs(sum(info["reward_terms"].values()) - r) < 1e-12


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="unknown cup type"):
        PourEnv(cup="glass")
    with pytest.raises(ValueError, match="arm_mode"):
        PourEnv(arm_mode="cartesian")
    with pytest.raises(ValueError, match="volume_ml"):
        PourEnv(volume_ml=500.0)
    with pytest.raises(ValueError, match="volume_ml"):
        PourEnv(volume_ml=float("nan"))
    assert "capacity" in LIQ_ERR_VOLUME
    with pytest.raises(ValueError, match=r"unknown cup type.*soft"):
        cupmod.cup_spec("paper")
    env = PourEnv(tactile=None)
    env.reset(seed=0)
    bad = _close_action(env)
    bad[7] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(bad)
    with pytest.raises(ValueError, match=r"shape \(8,\)"):
        env.step(np.zeros(7, np.float32))
    big = _close_action(env, effort=9000.0)
    with pytest.warns(UserWarning, match="clipped"):
        env.step(big)
    assert env.world.effort_cmd == 5000.0
    with pytest.raises(RuntimeError, match="tactile=None"):
        env.tactile_frames()


def test_ee_delta_mode_moves_end_effector():
    env = PourEnv(tactile=None, arm_mode="ee_delta")
    env.reset(seed=0)
    p0 = env.world.data.site_xpos[env.world._grip_site].copy()
    for _ in range(6):
        env.step(np.array([0, 0, 0.01, 0, 0, 0, 0.07, 0], np.float32))
    p1 = env.world.data.site_xpos[env.world._grip_site]
    assert 0.03 < p1[2] - p0[2] < 0.07


def test_instability_ends_episode_with_flag(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory
    env = GraspPerturbEnv(tactile=None)
    env.reset(seed=0)
    env.world.data.qvel[:] = np.nan
    _, _, term, _, info = env.step(_close_action(env))
    assert term and info["physics_unstable"]


def test_calibration_timeline_labels():
    env = CalibrationProtocolEnv(tactile=None, static_hold_s=2.0)
    env.reset(seed=0)
    events = {ev for _, _, ev in env.timeline()}
    assert {"static", "liftoff", "push", "press", "release"} <= events
    assert sb.MIN_POURED_ML > 0


def test_rgb_array_render():
    env = PourEnv(tactile=None, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    env.close()
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8 and img.std() > 5


def test_ee_delta_action_space_is_bounded_per_step():
    env = PourEnv(tactile=None, arm_mode="ee_delta")
    assert np.allclose(env.action_space.high[:3], sb.EE_MAX_LIN)
    assert np.allclose(env.action_space.high[3:6], sb.EE_MAX_ANG)


def test_demo_replay_samples_the_trajectory_once(monkeypatch):
    env = PourEnv(tactile=None)
    ref = env.demo_trajectory()
    n = ref["t"].size
    expected = [np.concatenate([ref["q"][k], [ref["stroke"][k], ref["effort"][k]]]).astype(np.float32)
                for k in (0, 1, n // 2, n - 1, n - 1)]
    calls = []
    real_interp = np.interp
    monkeypatch.setattr(np, "interp", lambda *a, **kw: calls.append(1) or real_interp(*a, **kw))
    actions = [env.demo_action(k) for k in range(n + 50)]  # the README's replay loop, and past the end
    assert len(calls) <= 6, f"the demonstration was resampled {len(calls) // 6} times for {n + 50} actions"
    for got, want in zip([actions[k] for k in (0, 1, n // 2, n - 1, n + 49)], expected, strict=True):
        assert got.dtype == np.float32 and np.array_equal(got, want)  # same actions as before, bit for bit
    actions[0][:] = 0.0
    assert np.array_equal(env.demo_action(0), expected[0])  # callers get copies
    d = env.demo_trajectory()
    d["q"][:] = 0.0
    assert np.array_equal(env.demo_trajectory()["q"], ref["q"])
    env.close()
