"""LeanDummyVecEnv hands on the same observations, rewards, dones and infos as SB3's DummyVecEnv."""

from __future__ import annotations

import functools

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from tactilereflex_gym.policies.learning_env import LearningEnvConfig, make_learning_env  # noqa: E402
from tactilereflex_gym.policies.vec_env import LeanDummyVecEnv  # noqa: E402


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray | list | tuple):
        return np.array_equal(np.asarray(a, float), np.asarray(b, float), equal_nan=True)
    return a == b or (a != a and b != b)  # NaN == NaN here


def test_lean_vec_env_steps_like_dummy_vec_env_across_episode_ends():
    cfg = LearningEnvConfig(env_id="stub", reflex=True, obs_mode="lowdim", env_kwargs={"episode_s": 0.5})
    fn = functools.partial(make_learning_env, cfg)
    ref, lean = DummyVecEnv([fn]), LeanDummyVecEnv([fn])
    for v in (ref, lean):
        v.seed(3)
    obs_r, obs_l = ref.reset(), lean.reset()
    assert _same(obs_r, obs_l)
    actions = np.random.default_rng(0).uniform(-1, 1, (10, 1, 8)).astype(np.float32)
    ends = 0
    for a in actions:
        r, lo = ref.step(a), lean.step(a)
        for x, y in zip(r, lo, strict=True):
            assert _same(x, y) if not isinstance(x, list) else all(_same(p, q) for p, q in zip(x, y, strict=True))
        ends += int(r[2].sum())
    assert ends > 0  # episode ends (terminal_observation, reset) were compared too
    ref.close()
    lean.close()
