"""Multi-seed learning sweep: the plan, restart skipping finished runs, the IQM / bootstrap statistics.

The runs train PPO on the contract stub (no MuJoCo) for a few rollouts: plumbing, not learning.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from tactilereflex_gym.experiments import learning_sweep as ls  # noqa: E402
from tactilereflex_gym.experiments import sweep_stats  # noqa: E402

STUB = ("--env-id", "stub", "--n-envs", "1", "--vec", "dummy", "--n-steps", "64", "--batch-size", "32",
        "--eval-freq", "128", "--eval-episodes", "1", "--checkpoint-freq", "100000")


def test_iqm_is_the_mean_of_the_middle_half():
    assert sweep_stats.iqm([1, 2, 3, 4, 100]) == pytest.approx(3.0)  # 5 runs: the middle 3
    assert sweep_stats.iqm([0, 1, 1, 1, 1, 1, 1, 9]) == pytest.approx(1.0)  # 8 runs: drop 2 each side
    assert sweep_stats.iqm([2.0, 4.0]) == pytest.approx(3.0)  # under 4 runs nothing is trimmed


def test_bootstrap_interval_brackets_the_iqm_and_repeats():
    x = np.random.default_rng(1).normal(0.5, 0.2, 10)
    lo, hi = sweep_stats.bootstrap_ci(x)
    assert lo < sweep_stats.iqm(x) < hi
    assert (lo, hi) == sweep_stats.bootstrap_ci(x)
    assert sweep_stats.bootstrap_ci([0.7] * 5) == pytest.approx((0.7, 0.7))
    wide = sweep_stats.bootstrap_ci([0, 0, 1, 1, 1])
    assert wide[0] < 0.5 < wide[1] <= 1.0


def test_plan_is_seed_major_and_checks_its_arguments(tmp_path):
    runs = ls.plan(tmp_path, seeds=2, algos=("ppo", "sac"), timesteps=100)
    assert [r.name for r in runs[:4]] == ["ppo_reflex_on_seed0", "ppo_reflex_off_seed0", "sac_reflex_on_seed0",
                                          "sac_reflex_off_seed0"]
    assert len({r.folder for r in runs}) == 8
    with pytest.raises(ValueError, match="unknown algorithm"):
        ls.plan(tmp_path, 1, algos=("dqn",))
    with pytest.raises(ValueError, match="--seeds must be a positive integer"):
        ls.plan(tmp_path, 0)
    with pytest.raises(ValueError, match="needs --bc-data"):
        ls.plan(tmp_path, 1, algos=("bc",))


def test_sweep_runs_once_resumes_and_aggregates(tmp_path):
    runs = ls.plan(tmp_path, seeds=2, algos=("ppo",), timesteps=128, train_args=STUB)
    assert ls.run_sweep(runs, workers=1, progress=False) == []
    for r in runs:
        assert (r.folder / "summary.json").is_file() and any((r.folder / "tb").iterdir())
    stamps = {r.name: (r.folder / "summary.json").stat().st_mtime_ns for r in runs}
    # interrupted: one run lost its summary (unfinished); the restart reruns only that one
    redo = runs[1]
    (redo.folder / "summary.json").unlink()
    assert ls.run_sweep(runs, workers=1, progress=False) == []
    for r in runs:
        same = (r.folder / "summary.json").stat().st_mtime_ns == stamps[r.name]
        assert same == (r is not redo)
    assert len(list((redo.folder / "tb").iterdir())) == 1  # the rerun's own log, not a second one beside it
    files = ls.aggregate(tmp_path)
    table = files["table"].read_text()
    assert "| ppo_reflex_on | 2 |" in table and "| ppo_reflex_off | 2 |" in table
    assert "bootstrap 95 % interval" in table
    rows = ls.report_rows(files["csv"])
    assert sorted(r["run"] for r in rows) == sorted(r.name for r in runs)
    assert files["curves"].stat().st_size > 0
    assert json.loads((tmp_path / "sweep.json").read_text())[0]["algo"] == "ppo"


@pytest.mark.slow  # records a demonstration, clones it twice and evaluates both clones
def test_bc_over_seeds_evaluates_each_clone_with_and_without_the_reflex(tmp_path):
    pytest.importorskip("minari")
    from tactilereflex_gym.policies import TrajectoryPolicy
    from tactilereflex_gym.policies.demos import record_demonstrations
    from tactilereflex_gym.policies.learning_env import LearningEnvConfig

    cfg = LearningEnvConfig(env_id="stub", reflex=True, action_mode="absolute", policy_tactile_size=(48, 64))
    record_demonstrations(tmp_path / "demos", "tactilereflex/stub-replay-v0", cfg,
                          lambda env, rng: TrajectoryPolicy(env.unwrapped.demo_trajectory(), control_hz=12.0),
                          n_episodes=1, seed=7)
    bc = {"data": str(tmp_path / "demos"), "dataset_id": "tactilereflex/stub-replay-v0", "epochs": 2,
          "eval_episodes": 1}
    runs = ls.plan(tmp_path / "sweep", seeds=1, algos=("bc",), bc=bc)
    assert ls.run_sweep(runs, workers=1, progress=False) == []
    rows = {r["run"]: r for r in ls.report_rows(ls.aggregate(tmp_path / "sweep", png=False)["csv"])}
    assert sorted(rows) == ["bc_reflex_off_seed0", "bc_reflex_on_seed0"]
    assert all(r["episodes"] == "1" and r["success"] in ("0.0", "1.0") for r in rows.values())
