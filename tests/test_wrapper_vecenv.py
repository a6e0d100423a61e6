"""The wrapper pickles, passes gymnasium's env checker and runs in SB3's Dummy/SubprocVecEnv."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from tactilereflex_gym.wrappers import FrozenEffortWrapper, TactileReflexWrapper
from tactilereflex_gym.wrappers.synthetic_env import SyntheticGraspEnv


def make_env():
    return TactileReflexWrapper(SyntheticGraspEnv(duration_s=3.0), params="soft")


def grasp_actions(n_envs: int, k: int) -> np.ndarray:
    a = np.zeros((n_envs, 8), np.float32)
    a[:, 6], a[:, 7] = (0.07 if k < 3 else 0.0), 1200.0
    return a


def test_pickle_mid_episode_continues():
    env = make_env()
    env.reset(seed=0)
    for k in range(30):
        env.step(grasp_actions(1, k)[0])
    clone = pickle.loads(pickle.dumps(env))
    a = grasp_actions(1, 30)[0]
    r_orig = env.step(a)[4]["reflex"]
    r_clone = clone.step(a)[4]["reflex"]
    assert r_orig["state"] == r_clone["state"] == "HOLDING"
    assert r_clone["sent_cmd"] == r_orig["sent_cmd"]
    assert r_clone["n_steps"] == r_orig["n_steps"]
    # the proxies travel with the wrapper (EMA, previous frame, reference): the clone continues
    # with the same proxies and controller record, not just the same state
    for _ in range(5):
        assert clone.step(a)[4]["reflex"] == env.step(a)[4]["reflex"]
    clone.reset(seed=1)  # a new episode takes a fresh reference
    assert clone.step(grasp_actions(1, 0)[0])[4]["reflex"]["state"] == "IDLE"


def test_frozen_wrapper_pickles():
    env = FrozenEffortWrapper(SyntheticGraspEnv(), params="soft")
    env.reset(seed=0)
    env.step(grasp_actions(1, 0)[0])
    assert pickle.loads(pickle.dumps(env)).hold_s == 2.0


@pytest.mark.filterwarnings("ignore:.*env.unwrapped.*", "ignore:.*symmetric and normalized space.*")
def test_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(make_env(), skip_render_check=True)


@pytest.mark.parametrize("kind", ["dummy", "subproc"])
def test_sb3_vec_envs(kind):
    vec_env_mod = pytest.importorskip("stable_baselines3.common.vec_env")
    cls = vec_env_mod.DummyVecEnv if kind == "dummy" else vec_env_mod.SubprocVecEnv
    venv = cls([make_env, make_env])
    try:
        venv.seed(3)
        venv.reset()
        states, n_steps = [], []
        for k in range(40):
            _, _, dones, infos = venv.step(grasp_actions(2, k))
            states.append([i["reflex"]["state"] for i in infos])
            n_steps.append([i["reflex"]["n_steps"] for i in infos])
        # 3 s episodes at 12 Hz: both envs grasped, then auto-reset cleared the reflex
        assert states[35] == ["HOLDING", "HOLDING"]
        assert n_steps[35] == [36, 36] and n_steps[36] == [1, 1]
    finally:
        venv.close()
