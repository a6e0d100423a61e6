"""Invariants every registered env id keeps: spaces, gymnasium's and SB3's env checkers, determinism
per seed and pickling. A new id in ``ENV_IDS`` is covered without writing a test for it."""

from __future__ import annotations

import contextlib
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

from tactilereflex_gym.contract import EFFORT_MAX, PIPER_HOME_QPOS, STROKE_MAX_M
from tactilereflex_gym.envs import ENV_IDS, register_envs
from tactilereflex_gym.sim.tactile import TactileConfig

SHAPE = (48, 64)  # (h, w) of the tactile frames: small, the invariants do not depend on it
REAL_ID = "TactileReflex/PiperReal-v0"
SIM_IDS = sorted(set(ENV_IDS) - {REAL_ID})


@contextlib.contextmanager
def made(env_id: str):
    """The env behind ``env_id`` at SHAPE; the real Piper on a simulated CAN node and cameras."""
    if env_id == REAL_ID:
        from tactilereflex_gym.testing.piper_fixtures import RELAXED_LIVENESS, simulated_env

        with simulated_env(tactile_size=SHAPE, watchdog=RELAXED_LIVENESS) as (env, _node, _scene):
            yield env
        return
    register_envs()
    env = gym.make(env_id, tactile=TactileConfig(width=SHAPE[1], height=SHAPE[0]))
    try:
        yield env
    finally:
        env.close()


def _hold_action(env: gym.Env) -> np.ndarray:
    """Stay at the reset pose with the gripper open: a valid action for every env."""
    base = env.unwrapped
    arm = base.home_arm_action() if hasattr(base, "home_arm_action") else base.home_qpos
    return np.concatenate([arm, [STROKE_MAX_M, 0.0]]).astype(np.float32)


def test_every_id_is_registered_by_importing_the_package():
    import tactilereflex_gym  # noqa: F401

    assert set(ENV_IDS) <= set(gym.registry)
    assert all(i.startswith("TactileReflex/") and i.endswith("-v0") for i in ENV_IDS)


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_spaces_follow_the_contract(env_id):
    with made(env_id) as env:
        act, obs_space = env.action_space, env.observation_space
        assert isinstance(act, spaces.Box) and act.shape == (8,) and act.dtype == np.float32
        assert act.low[6] == 0.0 and act.high[6] == pytest.approx(STROKE_MAX_M)
        assert act.low[7] == 0.0 and act.high[7] == pytest.approx(EFFORT_MAX)
        assert isinstance(obs_space, spaces.Dict) and set(obs_space) == {"arm_qpos", "gripper", "tactile"}
        tactile = obs_space["tactile"]
        assert tactile.dtype == np.uint8 and tactile.shape == (2, *SHAPE)  # channel-first, as SB3 wants
        obs, info = env.reset(seed=0)
        assert obs_space.contains(obs)
        assert "is_success" in info
        obs, _, term, trunc, info = env.step(_hold_action(env))
        assert obs_space.contains(obs) and isinstance(term, bool) and isinstance(trunc, bool)
        assert "is_success" in info


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_every_env_resets_the_arm_to_the_shared_home_pose(env_id):
    """Sim and real start from one pose (contract.PIPER_HOME_QPOS), open: a policy trained in
    simulation starts on the robot where it started in training."""
    with made(env_id) as env:
        obs, _ = env.reset(seed=0)
        np.testing.assert_allclose(obs["arm_qpos"], PIPER_HOME_QPOS, atol=2e-3)
        assert obs["gripper"][0] == pytest.approx(STROKE_MAX_M, abs=1e-3)


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_gymnasium_env_checker_passes(env_id):
    with made(env_id) as env, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped, skip_render_check=True)


def test_gymnasium_checks_pass_on_the_real_env_except_determinism():
    """The real env cannot repeat an episode (threads, wall-clock time), so check_env's determinism
    part does not apply; every other check it makes runs here."""
    from gymnasium.utils import env_checker as ec
    from gymnasium.utils.passive_env_checker import env_reset_passive_checker, env_step_passive_checker

    with made(REAL_ID) as env, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base = env.unwrapped
        ec.check_action_space(base.action_space)
        ec.check_observation_space(base.observation_space)
        ec.check_reset_return_type(base)
        ec.check_reset_options(base)
        ec.check_reset_return_info_deprecation(base)
        env_reset_passive_checker(base, seed=0)
        env_step_passive_checker(base, base.action_space.sample())
        ec.check_returned_data_not_reused(base)


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_sb3_env_checker_passes(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")  # the [rl] extra
    with made(env_id) as env, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sb3_checker.check_env(env.unwrapped, warn=False)


def _rollout(env: gym.Env, seed: int, n: int = 8) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    out = [(obs["arm_qpos"].copy(), obs["gripper"].copy(), obs["tactile"].copy())]
    for _ in range(n):
        obs, reward, *_ = env.step(_hold_action(env))
        out.append((obs["arm_qpos"].copy(), obs["gripper"].copy(), obs["tactile"].copy(), reward))
    return out


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_deterministic_per_seed(env_id):
    with made(env_id) as a, made(env_id) as b:
        ra, rb = _rollout(a, 3), _rollout(b, 3)
        for x, y in zip(ra, rb, strict=True):
            for u, v in zip(x, y, strict=True):
                np.testing.assert_array_equal(u, v)
        # a different seed gives a different episode (the tactile noise alone differs)
        rc = _rollout(a, 4)
        assert any(not np.array_equal(x[2], y[2]) for x, y in zip(ra, rc, strict=True))


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_pickled_mid_episode_continues_identically(env_id):
    with made(env_id) as env:
        base = env.unwrapped
        base.reset(seed=5)
        for _ in range(4):
            base.step(_hold_action(env))
        clone = pickle.loads(pickle.dumps(base))
        for _ in range(4):
            o1, r1, *_ = base.step(_hold_action(env))
            o2, r2, *_ = clone.step(_hold_action(env))
            assert r1 == r2
            for key in o1:
                np.testing.assert_array_equal(o1[key], o2[key])

