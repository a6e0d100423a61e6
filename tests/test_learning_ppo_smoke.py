"""A few hundred PPO steps with the reflex on and off, outputs on disk, SB3Policy on the saved model."""

from __future__ import annotations

import argparse
import csv
import json

import numpy as np
import pytest

from tactilereflex_gym.policies import SB3Policy
from tactilereflex_gym.policies.learning_env import make_deploy_env, make_learning_env
from tactilereflex_gym.policies.learning_report import compare_runs
from tactilereflex_gym.policies.rl_training import add_arguments, train
from tactilereflex_gym.policies.safety_stats import EPISODES_CSV
from tactilereflex_gym.policies.sb3_policy import ERR_BUNDLE_MISSING


def _args(tmp_path, name, *extra):
    argv = ["--env-id", "stub", "--total-timesteps", "256", "--n-steps", "64", "--n-envs", "2",
            "--vec", "dummy", "--eval-freq", "128", "--eval-episodes", "2", "--no-progress",
            "--out", str(tmp_path / name), *extra]  # fmt: skip
    return add_arguments(argparse.ArgumentParser()).parse_args(argv)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ppo")
    on = train(_args(tmp, "on", "--reflex", "on", "--obs", "lowdim"))
    off = train(_args(tmp, "off", "--reflex", "off", "--obs", "tactile"))
    return tmp, on, off


def test_runs_write_models_logs_and_episode_counts(runs):
    tmp, on, off = runs
    for name, summary in (("on", on), ("off", off)):
        run = tmp / name
        assert summary["total_timesteps"] >= 256
        for path in ("final/model.zip", "final/policy_spec.json", "best/best_model.zip", "eval/evaluations.npz"):
            assert (run / path).is_file(), path
        assert any((run / "tb").iterdir())
        rows = list(csv.DictReader((run / EPISODES_CSV).open()))
        assert len(rows) == summary["training"]["episodes"] > 0
        assert summary["training"]["deformed"] == sum(int(r["deformed"]) for r in rows)
        assert json.loads((run / "summary.json").read_text())["config"]["reflex"] == (name == "on")
    # the reflex reports its episode counters into the CSV only when it is there to fire
    rows_on = list(csv.DictReader((tmp / "on" / EPISODES_CSV).open()))
    rows_off = list(csv.DictReader((tmp / "off" / EPISODES_CSV).open()))
    assert all(int(r["n_slip"]) == 0 for r in rows_off)
    assert len(rows_on) > 0


def test_compare_plot(runs, tmp_path):
    tmp, _, _ = runs
    table = compare_runs([tmp / "on", tmp / "off"], tmp_path / "curves.png")
    assert (tmp_path / "curves.png").stat().st_size > 1000
    assert [r["run"] for r in table] == ["on", "off"]
    assert all(0.0 <= r["success_rate_all"] <= 1.0 for r in table)


@pytest.mark.parametrize("name", ["on", "off"])
def test_sb3_policy_acts_like_the_model(runs, name):
    tmp, _, _ = runs
    policy = SB3Policy(tmp / name / "final")
    train_env = make_learning_env(policy.config)  # same features the model was trained on
    deploy_env = make_deploy_env(policy.config)
    obs_t, _ = train_env.reset(seed=5)
    obs_d, info_d = deploy_env.reset(seed=5)
    policy.reset()
    for _ in range(10):
        u_model, _ = policy.model.predict(obs_t, deterministic=True)
        a = policy.act(obs_d, info_d)
        assert deploy_env.action_space.contains(a)
        np.testing.assert_allclose(a, policy.mapping(u_model, policy._step - 1), atol=1e-5)
        obs_t, *_ = train_env.step(u_model)
        obs_d, _, term, trunc, info_d = deploy_env.step(a)
        if term or trunc:
            break


def test_sb3_policy_rejects_a_non_bundle(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a policy bundle"):
        SB3Policy(tmp_path)
    assert "train_pour.py" in ERR_BUNDLE_MISSING


def test_sac_smoke_and_bad_budget(tmp_path):
    summary = train(_args(tmp_path, "sac", "--algo", "sac", "--total-timesteps", "64", "--n-envs", "1",
                          "--batch-size", "16", "--eval-freq", "64", "--eval-episodes", "1"))  # fmt: skip
    assert summary["total_timesteps"] >= 64
    policy = SB3Policy(tmp_path / "sac" / "final")
    assert policy.spec["algorithm"] == "SAC"
    with pytest.raises(ValueError, match="--total-timesteps must be a positive integer"):
        train(_args(tmp_path, "bad", "--total-timesteps", "0"))


def test_wall_clock_budget_stops_learning(tmp_path):
    summary = train(_args(tmp_path, "budget", "--total-timesteps", "1000000", "--max-minutes", "0.02",
                          "--eval-freq", "1000000"))  # fmt: skip
    assert summary["stopped_by_wall_clock"] and summary["total_timesteps"] < 1_000_000
    with pytest.raises(ValueError, match="--max-minutes"):
        train(_args(tmp_path, "bad2", "--max-minutes", "-1"))
