"""LeanDummyVecEnv and GroupedSubprocVecEnv hand on the same observations, rewards, dones and infos as
SB3's DummyVecEnv."""

from __future__ import annotations

import functools

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from tactilereflex_gym.policies.grouped_vec_env import ERR_GROUPS, GroupedSubprocVecEnv  # noqa: E402
from tactilereflex_gym.policies.learning_env import LearningEnvConfig, make_learning_env  # noqa: E402
from tactilereflex_gym.policies.vec_env import LeanDummyVecEnv  # noqa: E402


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray | list | tuple):
        return np.array_equal(np.asarray(a, float), np.asarray(b, float), equal_nan=True)
    return a == b or (a != a and b != b)  # NaN == NaN here


def _stub_fn(episode_s: float = 0.5):
    cfg = LearningEnvConfig(env_id="stub", reflex=True, obs_mode="lowdim", env_kwargs={"episode_s": episode_s})
    return functools.partial(make_learning_env, cfg)


def _steps_alike(ref, other, seed: int, actions: np.ndarray) -> int:
    """Seed and reset both, step both through ``actions``, compare every output; returns the episode ends."""
    for v in (ref, other):
        v.seed(seed)
    assert _same(ref.reset(), other.reset())
    ends = 0
    for a in actions:
        r, o = ref.step(a), other.step(a)
        for x, y in zip(r, o, strict=True):
            assert _same(x, y) if not isinstance(x, list) else all(_same(p, q) for p, q in zip(x, y, strict=True))
        ends += int(r[2].sum())
    return ends


def test_lean_vec_env_steps_like_dummy_vec_env_across_episode_ends():
    ref, lean = DummyVecEnv([_stub_fn()]), LeanDummyVecEnv([_stub_fn()])
    actions = np.random.default_rng(0).uniform(-1, 1, (10, 1, 8)).astype(np.float32)
    assert _steps_alike(ref, lean, 3, actions) > 0  # episode ends (terminal_observation, reset) were compared too
    ref.close()
    lean.close()


def test_grouped_workers_step_like_one_dummy_vec_env_across_episode_ends():
    fns = [_stub_fn(0.5), _stub_fn(0.4), _stub_fn(0.5), _stub_fn(0.6)]
    ref, grouped = DummyVecEnv(fns), GroupedSubprocVecEnv(fns, envs_per_worker=2)
    try:
        assert len(grouped.processes) == 2 and grouped.num_envs == 4
        actions = np.random.default_rng(1).uniform(-1, 1, (12, 4, 8)).astype(np.float32)
        assert _steps_alike(ref, grouped, 5, actions) > 0
        # per-env calls reach the env they name, in the order asked for
        assert grouped.get_attr("spec", indices=[3, 0]) == ref.get_attr("spec", indices=[3, 0])
        grouped.set_attr("probe", 7, indices=[1, 2])
        assert grouped.env_method("get_wrapper_attr", "probe", indices=[2, 1]) == [7, 7]
        assert grouped.env_is_wrapped(type(ref.envs[0])) == [True] * 4
        assert not grouped.has_attr("probe")  # envs 0 and 3 have none
    finally:
        ref.close()
        grouped.close()


def test_grouping_must_divide_the_envs():
    with pytest.raises(ValueError) as err:
        GroupedSubprocVecEnv([_stub_fn()] * 3, envs_per_worker=2)
    assert str(err.value) == ERR_GROUPS.format(n=3, k=2)


def test_the_trainer_picks_the_vec_env_for_its_grouping():
    from argparse import Namespace

    from stable_baselines3.common.vec_env import SubprocVecEnv

    from tactilereflex_gym.policies.rl_training import _vec_env_class

    def pick(n, k, vec="subproc"):
        return _vec_env_class(Namespace(n_envs=n, envs_per_worker=k, vec=vec))

    assert pick(1, 1) == (LeanDummyVecEnv, None)
    assert pick(2, 1) == (SubprocVecEnv, None)
    assert pick(4, 2) == (GroupedSubprocVecEnv, {"envs_per_worker": 2})
    assert pick(2, 2) == (LeanDummyVecEnv, None)  # every env in one process: no worker
    assert pick(4, 2, vec="dummy") == (LeanDummyVecEnv, None)
    with pytest.raises(ValueError) as err:
        pick(3, 2)
    assert str(err.value) == ERR_GROUPS.format(n=3, k=2)
