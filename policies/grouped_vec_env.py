"""A SubprocVecEnv whose worker processes each step several envs: ``GroupedSubprocVecEnv``.

SB3's SubprocVecEnv runs one env per process and waits, every step, for the slowest of them. Our
env's step time spreads (median 7.6 ms, P99 13 ms at 160x120: contacts, Farneback only on touching
pads), and each step pays a pipe round trip and a process wake-up per env. A worker that steps
``envs_per_worker`` envs one after the other sends one message per group, and the sum of k step
times spreads less (relative to its mean) than one step time does, so lockstep waits less. This
is the grouping of EnvPool's and Sample Factory's "envs per worker"; the learning is that of
``n_workers * envs_per_worker`` envs (same observations, rewards, dones and infos as a
DummyVecEnv of the same env functions: tests/test_learning_vec_env.py).
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper, VecEnv, VecEnvIndices
from stable_baselines3.common.vec_env.subproc_vec_env import _stack_obs

ERR_GROUPS = "envs_per_worker must be a positive integer dividing the {n} env functions, got {k!r}"


def _step(env: gym.Env, action: np.ndarray) -> tuple[Any, float, bool, dict, dict]:
    """One step with SB3's auto-reset convention (as its ``_worker`` does)."""
    obs, reward, terminated, truncated, info = env.step(action)
    done = terminated or truncated
    info["TimeLimit.truncated"] = truncated and not terminated
    reset_info: dict = {}
    if done:
        info["terminal_observation"] = obs
        obs, reset_info = env.reset()
    return obs, reward, done, info, reset_info


def _worker(remote, parent_remote, fns: CloudpickleWrapper) -> None:  # pragma: no cover - runs in a subprocess
    parent_remote.close()
    envs = [fn() for fn in fns.var]
    try:
        while True:
            cmd, data = remote.recv()
            if cmd == "step":
                remote.send([_step(env, a) for env, a in zip(envs, data, strict=True)])
            elif cmd == "reset":
                remote.send([env.reset(seed=s, options=o) for env, (s, o) in zip(envs, data, strict=True)])
            elif cmd == "get_spaces":
                remote.send((envs[0].observation_space, envs[0].action_space))
            elif cmd == "render":
                remote.send([env.render() for env in envs])
            elif cmd == "close":
                for env in envs:
                    env.close()
                remote.close()
                break
            else:  # per-env calls: (local indices, payload)
                local, payload = data
                out = []
                for i in local:
                    env = envs[i]
                    if cmd == "env_method":
                        out.append(env.get_wrapper_attr(payload[0])(*payload[1], **payload[2]))
                    elif cmd == "get_attr":
                        out.append(env.get_wrapper_attr(payload))
                    elif cmd == "has_attr":
                        try:
                            env.get_wrapper_attr(payload)
                            out.append(True)
                        except AttributeError:
                            out.append(False)
                    elif cmd == "set_attr":
                        out.append(setattr(env, payload[0], payload[1]))
                    elif cmd == "is_wrapped":
                        out.append(is_wrapped(env, payload))
                    else:
                        raise NotImplementedError(f"`{cmd}` is not implemented in the worker")
                remote.send(out)
    except KeyboardInterrupt:
        pass


class GroupedSubprocVecEnv(VecEnv):
    """``len(env_fns) / envs_per_worker`` worker processes, each stepping ``envs_per_worker`` envs in turn."""

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], envs_per_worker: int = 1,
                 start_method: str | None = None) -> None:
        n = len(env_fns)
        k = envs_per_worker
        if not (isinstance(k, int) and k >= 1 and n % k == 0):
            raise ValueError(ERR_GROUPS.format(n=n, k=k))
        self.envs_per_worker = k
        self.waiting = False
        self.closed = False
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        groups = [list(env_fns[i:i + k]) for i in range(0, n, k)]
        self.remotes, work_remotes = zip(*[ctx.Pipe() for _ in groups], strict=True)
        self.processes = []
        for work_remote, remote, fns in zip(work_remotes, self.remotes, groups, strict=True):
            process = ctx.Process(target=_worker, args=(work_remote, remote, CloudpickleWrapper(fns)), daemon=True)
            process.start()
            self.processes.append(process)
            work_remote.close()
        self.remotes[0].send(("get_spaces", None))
        observation_space, action_space = self.remotes[0].recv()
        super().__init__(n, observation_space, action_space)

    def _flat(self, per_group: list[list[Any]]) -> list[Any]:
        return [item for group in per_group for item in group]

    def step_async(self, actions: np.ndarray) -> None:
        k = self.envs_per_worker
        for g, remote in enumerate(self.remotes):
            remote.send(("step", actions[g * k:(g + 1) * k]))
        self.waiting = True

    def step_wait(self):
        results = self._flat([remote.recv() for remote in self.remotes])
        self.waiting = False
        obs, rews, dones, infos, self.reset_infos = zip(*results, strict=True)
        return _stack_obs(obs, self.observation_space), np.stack(rews), np.stack(dones), list(infos)

    def reset(self):
        k = self.envs_per_worker
        for g, remote in enumerate(self.remotes):
            remote.send(("reset", [(self._seeds[i], self._options[i]) for i in range(g * k, (g + 1) * k)]))
        obs, self.reset_infos = zip(*self._flat([remote.recv() for remote in self.remotes]), strict=True)
        self._reset_seeds()
        self._reset_options()
        return _stack_obs(obs, self.observation_space)

    def close(self) -> None:
        if self.closed:
            return
        if self.waiting:
            for remote in self.remotes:
                remote.recv()
        for remote in self.remotes:
            remote.send(("close", None))
        for process in self.processes:
            process.join()
        for remote in self.remotes:
            remote.close()
        self.closed = True

    def get_images(self) -> Sequence[np.ndarray | None]:
        for remote in self.remotes:
            remote.send(("render", None))
        return self._flat([remote.recv() for remote in self.remotes])

    def _call(self, cmd: str, payload: Any, indices: VecEnvIndices) -> list[Any]:
        k = self.envs_per_worker
        by_group: dict[int, list[int]] = {}
        order = list(self._get_indices(indices))
        for i in order:
            by_group.setdefault(i // k, []).append(i % k)
        for g, local in by_group.items():
            self.remotes[g].send((cmd, (local, payload)))
        answers = {g: iter(self.remotes[g].recv()) for g in by_group}
        return [next(answers[i // k]) for i in order]

    def has_attr(self, attr_name: str) -> bool:
        return all(self._call("has_attr", attr_name, None))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call("get_attr", attr_name, indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._call("set_attr", (attr_name, value), indices)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return self._call("env_method", (method_name, method_args, method_kwargs), indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._call("is_wrapped", wrapper_class, indices)
