"""The policies on the real simulator (TactileReflex/Pour-v0): replay determinism, scripted pour, PPO smoke."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from tactilereflex_gym.contract import control_hz_of
from tactilereflex_gym.policies import ScriptedPourPolicy, TrajectoryPolicy
from tactilereflex_gym.policies.demos_source import demo_trajectory_of
from tactilereflex_gym.policies.learning_env import LearningEnvConfig, make_deploy_env
from tactilereflex_gym.policies.rl_training import add_arguments, train

pytestmark = pytest.mark.slow  # pour episodes in MuJoCo

# 160x120 frames keep the smoke runs quick; success is not asserted here (thresholds not calibrated at that size).
CFG = LearningEnvConfig(reflex=True, obs_mode="lowdim", policy_tactile_size=(48, 64), tactile_resolution=(120, 160))
N_STEPS = 24


def _replay(seed: int) -> np.ndarray:
    env = make_deploy_env(CFG)
    policy = TrajectoryPolicy(demo_trajectory_of(env), control_hz=control_hz_of(env))
    obs, info = env.reset(seed=seed)
    trace = []
    for _ in range(N_STEPS):
        obs, _, term, trunc, info = env.step(policy.act(obs, info))
        trace.append(np.concatenate([obs["arm_qpos"], obs["gripper"], obs["tactile"][:, ::8, ::8].ravel()]))
        if term or trunc:
            break
    env.close()
    return np.array(trace, dtype=np.float64)


def test_demo_replay_is_deterministic_on_pour_env():
    a, b = _replay(11), _replay(11)
    np.testing.assert_array_equal(a, b)
    assert a.shape[0] == N_STEPS


def test_scripted_pour_runs_on_pour_env():
    env = make_deploy_env(CFG)
    policy = ScriptedPourPolicy(env)
    obs, info = env.reset(seed=0)
    for _ in range(N_STEPS):
        action = policy.act(obs, info)
        assert env.action_space.contains(action)
        obs, _, term, trunc, info = env.step(action)
        if term or trunc:
            break
    assert policy.ik_residual_max < 1e-3
    env.close()


def test_ppo_smoke_on_pour_env(tmp_path):
    argv = ["--total-timesteps", "128", "--n-steps", "64", "--n-envs", "1", "--obs", "lowdim", "--reflex", "on",
            "--eval-freq", "1000000", "--tactile-resolution", "120", "160", "--no-progress", "--out", str(tmp_path / "run")]  # fmt: skip
    summary = train(add_arguments(argparse.ArgumentParser()).parse_args(argv))
    assert summary["total_timesteps"] >= 128
    assert (tmp_path / "run" / "final" / "model.zip").is_file()


def test_scripted_pour_pours_water_with_the_reflex():
    env = make_deploy_env(CFG)
    policy = ScriptedPourPolicy(env)
    obs, info = env.reset(seed=0)
    while not policy.finished:
        obs, _, term, trunc, info = env.step(policy.act(obs, info))
        if term or trunc:
            break
    env.close()
    assert policy.ik_residual_max < 1e-3
    assert info["water_poured_ml"] > 1.0 and not info["dropped"] and not info["deformed"]
