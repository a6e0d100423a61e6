"""A DummyVecEnv that hands the envs' info dicts on instead of deep-copying them every step.

SB3's ``DummyVecEnv.step_wait`` returns ``deepcopy(self.buf_infos)``: with the reflex record and the
privileged state in every info that copy costs about as much as the policy's forward pass. Our
envs build a fresh info dict on every step and nothing downstream (Monitor, the callbacks, the
rollout loop) mutates one, so a shallow copy of the list is enough: same values, same learning.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv


class LeanDummyVecEnv(DummyVecEnv):
    """:class:`~stable_baselines3.common.vec_env.DummyVecEnv` without the per-step deep copy of the infos."""

    def step_wait(self):
        for env_idx in range(self.num_envs):
            obs, self.buf_rews[env_idx], terminated, truncated, self.buf_infos[env_idx] = self.envs[env_idx].step(
                self.actions[env_idx]
            )
            self.buf_dones[env_idx] = terminated or truncated
            self.buf_infos[env_idx]["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[env_idx]:
                self.buf_infos[env_idx]["terminal_observation"] = obs
                obs, self.reset_infos[env_idx] = self.envs[env_idx].reset()
            self._save_obs(env_idx, obs)
        return self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones), list(self.buf_infos)
