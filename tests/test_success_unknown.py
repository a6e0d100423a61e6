"""A real episode's success comes from the task (an operator's label) or stays unknown (None), never
from "no fault"; every consumer of ``info["is_success"]`` keeps unknown apart from failure."""

import math

import gymnasium as gym
import numpy as np
import pytest

from tactilereflex_gym.contract import episode_success, success_rate
from tactilereflex_gym.envs.piper_env import ERR_SUCCESS_LABEL
from tactilereflex_gym.testing.piper_fixtures import RELAXED_LIVENESS, simulated_env


def test_real_episode_success_is_the_operators_label(no_leaks):
    with simulated_env(watchdog=RELAXED_LIVENESS) as (env, node, scene):
        _, info = env.reset()
        assert info["is_success"] is None and info["fault"] is None  # no fault is not a success
        act = np.concatenate([env.home_qpos, [0.07, 0.0]]).astype(np.float32)
        _, _, _, _, info = env.step(act)
        assert info["is_success"] is None
        env.label_success(True)
        _, _, _, _, info = env.step(act)
        assert info["is_success"] is True
        env.label_success(False)
        assert env.step(act)[4]["is_success"] is False
        with pytest.raises(ValueError, match="True, False or None"):
            env.label_success("yes")
        assert "'yes'" in ERR_SUCCESS_LABEL.format(value="yes")
        _, info = env.reset()
        assert info["is_success"] is None  # a label belongs to one episode


def test_outcome_helpers():
    assert [episode_success(i) for i in ({"is_success": True}, {"is_success": np.bool_(False)},
                                         {"is_success": None}, {})] == [True, False, None, None]
    assert success_rate([True, False, None, None]) == 0.5
    assert math.isnan(success_rate([None, None]))


class _UnlabelledEnv(gym.Env):
    """Three steps of nothing; success unknown, as on the real robot without a label."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (8,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        return np.zeros(2, np.float32), {"is_success": None}

    def step(self, action):
        self.k += 1
        return np.zeros(2, np.float32), 0.0, False, self.k >= 3, {"is_success": None}


def test_evaluation_keeps_unknown_apart(monkeypatch):
    from tactilereflex_gym.policies import evaluation
    from tactilereflex_gym.policies.learning_env import LearningEnvConfig

    class Still:
        def reset(self, seed=None):
            pass

        def act(self, obs, info):
            return np.zeros(8, np.float32)

    monkeypatch.setattr(evaluation, "make_deploy_env", lambda cfg: _UnlabelledEnv())
    res = evaluation.evaluate_policy(Still(), LearningEnvConfig(env_id="stub"), n_episodes=2)
    assert [r["success"] for r in res["episodes"]] == [None, None]
    assert math.isnan(res["success_rate"]) and res["unlabelled"] == 2


def test_training_stats_keep_unknown_apart():
    from tactilereflex_gym.policies.safety_stats import episode_row

    assert episode_row({"is_success": True})["success"] == 1
    assert episode_row({"is_success": False})["success"] == 0
    assert math.isnan(episode_row({"is_success": None})["success"])


def test_recorded_demos_keep_unknown_apart():
    from tactilereflex_gym.policies.demos import INFO_KEYS, _scalar_info

    unknown, failed = _scalar_info({"is_success": None}), _scalar_info({"is_success": False})
    assert set(unknown) == set(INFO_KEYS)
    assert not unknown["is_success"] and not unknown["success_known"]  # never cloned as a success
    assert not failed["is_success"] and failed["success_known"]
