"""info["cost"] / info["correction"] from the reflex wrapper, and cost-penalised PPO (SB3) on the stub env."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from tactilereflex_gym.policies.learning_env import LearningEnvConfig, make_deploy_env
from tactilereflex_gym.policies.rl_training import add_arguments, train
from tactilereflex_gym.wrappers import CostPenaltyWrapper
from tactilereflex_gym.wrappers import safety_cost as sc


def _stub_env():
    return make_deploy_env(LearningEnvConfig(env_id="stub", reflex=True, obs_mode="lowdim", params="soft"))


def test_every_step_reports_cost_and_the_correction():
    env = _stub_env()
    try:
        env.reset(seed=0)
        act = env.action_space.sample()
        act[6], act[7] = 0.0, 1500.0  # a close intent: the reflex takes the gripper over
        for _ in range(5):
            _, _, _, _, info = env.step(act)
            rec = info["reflex"]
            assert info["cost_source"] == sc.SOURCE_TACTILE and set(info["cost_terms"]) == set(sc.COST_TERMS)
            assert info["cost"] == sum(info["cost_terms"].values()) >= 0.0
            corr = info["correction"]
            assert corr["policy"] == pytest.approx(rec["policy_cmd"]) and corr["sent"] == pytest.approx(rec["sent_cmd"])
            assert corr["delta"] == pytest.approx(np.subtract(rec["sent_cmd"], rec["policy_cmd"]))
        assert rec["state"] in ("CLOSING", "HOLDING") and corr["delta"] != (0.0, 0.0)
    finally:
        env.close()


def test_cost_penalty_wrapper_subtracts_the_cost():
    env = CostPenaltyWrapper(_stub_env(), penalty=2.0)
    try:
        env.reset(seed=1)
        for _ in range(4):
            _, reward, _, _, info = env.step(env.action_space.sample())
            assert reward == pytest.approx(info["reward_unpenalised"] - 2.0 * info["cost"])
    finally:
        env.close()
    with pytest.raises(ValueError) as exc:
        CostPenaltyWrapper(_stub_env(), penalty=-1.0)
    assert str(exc.value) == sc.ERR_PENALTY.format(value=-1.0)


def test_cost_penalised_ppo_trains(tmp_path):
    argv = ["--env-id", "stub", "--total-timesteps", "128", "--n-steps", "64", "--n-envs", "1", "--vec", "dummy",
            "--eval-freq", "100000", "--no-progress", "--no-tensorboard", "--reflex", "on", "--obs", "lowdim",
            "--cost-penalty", "0.5", "--out", str(tmp_path / "run")]
    summary = train(add_arguments(argparse.ArgumentParser()).parse_args(argv))
    assert summary["total_timesteps"] >= 128 and summary["cost_penalty"] == 0.5
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["cost_penalty"] == 0.5
