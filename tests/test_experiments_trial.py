"""run_episode's stopping rules: truncation, drops, and running on through deformation to the time limit."""

import gymnasium as gym
import numpy as np
import pytest

from tactilereflex_gym.experiments.trial import run_episode


class _Cup(gym.Env):
    """Deforms at ``deform_at`` s or drops at ``drop_at`` s; truncates at ``episode_s`` like the sim envs
    (termination wins over truncation)."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(0.0, 5000.0, (8,), np.float32)

    def __init__(self, deform_at=None, drop_at=None, episode_s=2.0, dt=0.1):
        self.deform_at, self.drop_at, self.episode_s, self.dt = deform_at, drop_at, episode_s, dt

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0.0
        return np.zeros(1, np.float32), {"time": 0.0}

    def step(self, action):
        self.t += self.dt
        deformed = self.deform_at is not None and self.t >= self.deform_at - 1e-9
        dropped = self.drop_at is not None and self.t >= self.drop_at - 1e-9
        terminated = deformed or dropped
        truncated = not terminated and self.t >= self.episode_s - 1e-9
        info = {"time": self.t, "deformed": deformed, "dropped": dropped}
        return np.zeros(1, np.float32), 0.0, terminated, truncated, info


def _policy(obs, info):
    return np.zeros(8, np.float32)


@pytest.mark.parametrize(
    "env, steps",
    [(_Cup(), 20), (_Cup(deform_at=0.5), 20), (_Cup(drop_at=0.5), 5)],
    ids=["truncated", "deformed_runs_to_the_time_limit", "dropped_ends_at_once"],
)
def test_a_trial_ends_where_the_protocol_does(env, steps):
    series, last = run_episode(env, _policy, seed=0, max_steps=1000)
    assert len(series["t"]) == steps
    assert last["time"] == pytest.approx(steps * env.dt)


def test_without_running_through_deformation_it_ends_at_the_deformation():
    series, last = run_episode(_Cup(deform_at=0.5), _policy, seed=0, max_steps=1000, run_through_deformation=False)
    assert len(series["t"]) == 5 and last["deformed"]
