"""Record demonstrations under the reflex into a local Minari dataset, and read them back.

What is stored per step: the *policy observation* (:mod:`tactilereflex_gym.policies.observations`, tactile frames
downsampled by the env's ``policy_tactile_size``), the env action the demonstrator sent (before the
reflex rewrote the gripper part: it is the intent a learner should imitate, the reflex stays
beneath at deployment), reward, termination and a fixed set of scalar infos (:data:`INFO_KEYS`).
The dataset metadata carries ``tactilereflex``: the LearningEnvConfig, the reflex parameters in
full and per-episode outcomes.

Datasets live only under the folder given (``root``): Minari is pointed there through
``MINARI_DATASETS_PATH`` for the duration of the call and never downloads.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from tactilereflex_gym.contract import episode_success, success_rate

from .learning_env import LearningEnvConfig, make_base_env, wrap_reflex
from .observations import PolicyObservationWrapper

INFO_KEYS = ("is_success", "success_known", "deformed", "dropped", "water_poured_ml", "reflex_effort",
             "reflex_intervened")
"""Per-step scalar infos stored with a demonstration; ``success_known`` is False where the env could
not tell (``is_success`` None, then stored False: an unknown outcome is never cloned as a success)."""
METADATA_KEY = "tactilereflex"

ERR_DATASET_ID = (
    "dataset id {id!r} must look like 'namespace/name-vN' (e.g. 'tactilereflex/pour-scripted-v0')"
)
ERR_DATASET_MISSING = (
    "no Minari dataset {id!r} under {root}: record one with examples/record_demos.py --out {root}"
)
ERR_DATASET_EXISTS = "dataset {id!r} already exists under {root}; pass overwrite=True (--overwrite) or a new id"
ERR_EPISODES = "n_episodes must be a positive integer; got {n!r}"
ERR_ARM_NOISE = (
    "arm noise must be finite with std >= 0 rad and correlation time > 0 s; got std={std!r}, tau={tau!r}"
)


@contextlib.contextmanager
def minari_root(root: str | Path) -> Iterator[Path]:
    """Point Minari at ``root`` (created if needed) for the ``with`` block, then restore."""
    root = Path(root).resolve()
    root.mkdir(parents=True, exist_ok=True)
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield root
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _scalar_info(info: dict[str, Any]) -> dict[str, np.ndarray]:
    """The fixed scalar subset of ``info`` stored per step (same keys at reset and every step)."""
    reflex = info.get("reflex") or {}
    sent = reflex.get("sent_cmd") or (np.nan, np.nan)
    success = episode_success(info)
    return {
        "is_success": np.bool_(success is True),
        "success_known": np.bool_(success is not None),
        "deformed": np.bool_(bool(info.get("deformed", False))),
        "dropped": np.bool_(bool(info.get("dropped", False))),
        "water_poured_ml": np.float32(info.get("water_poured_ml", 0.0) or 0.0),
        "reflex_effort": np.float32(sent[1]),
        "reflex_intervened": np.bool_(bool(reflex.get("intervened", False))),
    }


class _EpisodeRecorder(gym.Wrapper):
    """Collects each episode into a ``minari.data_collector.EpisodeBuffer`` (numpy only).

    Minari's DataCollector needs jax (``minari[create]``, ~600 MB) only to append to its buffers;
    this does the same with lists and hands complete episodes to ``minari.create_dataset_from_buffers``.
    """

    def __init__(self, env: gym.Env, episodes: list[Any] | None = None) -> None:
        super().__init__(env)
        self.episodes: list[Any] = episodes if episodes is not None else []
        self._cur: dict[str, Any] | None = None

    def reset_done(self) -> None:
        """Store an episode still in progress (it ends where it stands)."""
        self._finish()

    def _finish(self) -> None:
        from minari.data_collector import EpisodeBuffer

        c = self._cur
        self._cur = None
        if c is None or not c["rewards"]:
            return
        obs = {k: np.stack([o[k] for o in c["obs"]]) for k in c["obs"][0]}
        infos = {k: np.stack([i[k] for i in c["infos"]]) for k in INFO_KEYS}
        self.episodes.append(
            EpisodeBuffer(
                id=len(self.episodes),
                seed=c["seed"],
                observations=obs,
                actions=np.stack(c["actions"]).astype(np.float32),
                rewards=list(map(float, c["rewards"])),
                terminations=list(map(bool, c["terminations"])),
                truncations=list(map(bool, c["truncations"])),
                infos=infos,
            )
        )

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._finish()  # an episode cut short by a reset is stored as it stands
        obs, info = self.env.reset(seed=seed, options=options)
        self._cur = {
            "seed": seed,
            "obs": [obs],
            "infos": [_scalar_info(info)],
            "actions": [],
            "rewards": [],
            "terminations": [],
            "truncations": [],
        }
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        c = self._cur
        c["obs"].append(obs)
        c["infos"].append(_scalar_info(info))
        c["actions"].append(np.asarray(action, dtype=np.float32))
        c["rewards"].append(reward)
        c["terminations"].append(terminated)
        c["truncations"].append(truncated)
        if terminated or truncated:
            self._finish()
        return obs, reward, terminated, truncated, info


_ID_PATTERN = re.compile(r"^[\w.-]+(/[\w.-]+)*/[\w.-]+-v\d+$")


def _check_id(dataset_id: str) -> None:
    if not isinstance(dataset_id, str) or not _ID_PATTERN.match(dataset_id):
        raise ValueError(ERR_DATASET_ID.format(id=dataset_id))


def record_demonstrations(
    root: str | Path,
    dataset_id: str,
    cfg: LearningEnvConfig,
    make_policy: Callable[[Any, np.random.Generator], Any],
    n_episodes: int,
    seed: int = 0,
    max_steps: int = 10_000,
    overwrite: bool = False,
    description: str = "",
    algorithm_name: str = "demonstrator",
    vary: Callable[[np.random.Generator], dict[str, Any]] | None = None,
    arm_noise_rad: float = 0.0,
    arm_noise_tau_s: float = 0.5,
) -> dict[str, Any]:
    """Run ``n_episodes`` of a demonstrator under the reflex and write a Minari dataset.

    ``make_policy(env, rng)`` builds the demonstrator for one episode (``env`` is the deploy env:
    base + reflex wrapper; ``rng`` a seeded generator for per-episode randomisation); it returns an
    object with ``act(raw_obs, info)`` and optionally ``finished``. ``vary(rng)``, when given, draws
    env kwargs per episode (cup, volume_ml, target_pos, ...: the env is rebuilt for that episode; the
    observation and action spaces must not change). Returns the summary also stored in the dataset
    metadata (per-episode seed, env kwargs and outcome).

    ``arm_noise_rad`` > 0 injects noise into the joint targets that reach the env while the dataset
    keeps the demonstrator's clean action (DART, Laskey et al. 2017): the demonstrations then visit
    states off the demonstrator's path and label them with its correction, which a cloned policy
    needs once its own small errors take it there. The noise is an Ornstein-Uhlenbeck process per
    joint (stationary std ``arm_noise_rad``, correlation time ``arm_noise_tau_s``), seeded per episode.
    """
    import minari

    if not isinstance(n_episodes, int) or n_episodes < 1:
        raise ValueError(ERR_EPISODES.format(n=n_episodes))
    if not (np.isfinite(arm_noise_rad) and arm_noise_rad >= 0 and np.isfinite(arm_noise_tau_s) and arm_noise_tau_s > 0):
        raise ValueError(ERR_ARM_NOISE.format(std=arm_noise_rad, tau=arm_noise_tau_s))
    _check_id(dataset_id)
    from tactilereflex_gym.reflex import ReflexParams

    with minari_root(root) as path:
        if (path / dataset_id).exists():
            if not overwrite:
                raise FileExistsError(ERR_DATASET_EXISTS.format(id=dataset_id, root=path))
            minari.delete_dataset(dataset_id)
        rng = np.random.default_rng(seed)
        episodes = []
        stored: list[Any] = []
        collector = None
        for _ in range(n_episodes):
            ep_seed = int(rng.integers(2**31 - 1))
            ep_rng = np.random.default_rng(ep_seed)
            kwargs = vary(ep_rng) if vary is not None else {}
            if collector is None or vary is not None:
                if collector is not None:
                    collector.reset_done()
                    collector.close()
                deploy = wrap_reflex(make_base_env(cfg, **kwargs), cfg)
                noisy = _ArmTargetNoise(deploy, arm_noise_rad, arm_noise_tau_s, cfg.control_hz)
                observed = PolicyObservationWrapper(noisy, cfg.obs_mode, cfg.horizon_steps)
                env = _EndWithDemonstrator(observed)
                collector = _EpisodeRecorder(env, stored)
            noisy.rng = np.random.default_rng([ep_seed, 1])
            _, info = collector.reset(seed=ep_seed)
            policy = make_policy(deploy, ep_rng)  # after reset: it may read the episode's scene
            env.policy = policy
            env.max_steps = max_steps
            if hasattr(policy, "reset"):
                policy.reset(seed=ep_seed)
            steps, terminated, truncated = 0, False, False
            while not (terminated or truncated):
                action = policy.act(observed.last_raw_obs, info)
                _, _, terminated, truncated, info = collector.step(action)
                steps += 1
            episodes.append(
                {
                    "seed": ep_seed,
                    "env_kwargs": kwargs,
                    "steps": steps,
                    "success": episode_success(info),
                    "deformed": bool(info.get("deformed", False)),
                    "dropped": bool(info.get("dropped", False)),
                }
            )
        collector.reset_done()
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*(code_permalink|author|eval_env|env_spec).*")
            # Raw arrays, not JPEG: the 2-channel tactile frames are a signal, not a photo.
            dataset = minari.create_dataset_from_buffers(
                dataset_id=dataset_id,
                buffer=stored,
                observation_space=observed.observation_space,
                action_space=deploy.action_space,
                algorithm_name=algorithm_name,
                description=description or f"demonstrations on {cfg.env_id} with reflex={cfg.reflex}",
                author="tactilereflex-gym",
                data_format="hdf5",
                jpeg_encoding=False,
            )
        # the parameters the wrapper resolved (the env's shipped calibration when cfg.params is None)
        params = deploy.params.to_dict() if isinstance(getattr(deploy, "params", None), ReflexParams) else None
        summary = {
            "env_config": cfg.to_dict(),
            "reflex_params": params,
            "arm_noise": {"std_rad": float(arm_noise_rad), "tau_s": float(arm_noise_tau_s)},
            "episodes": episodes,
            "success_rate": success_rate(e["success"] for e in episodes),
        }
        dataset.storage.update_metadata({METADATA_KEY: json.dumps(summary, default=float)})
        collector.close()
    return summary


class _ArmTargetNoise(gym.ActionWrapper):
    """Adds Ornstein-Uhlenbeck noise to the six joint targets (not the gripper) on their way to the env."""

    def __init__(self, env: gym.Env, std_rad: float, tau_s: float, control_hz: float) -> None:
        super().__init__(env)
        self.std = float(std_rad)
        self.decay = float(np.exp(-1.0 / (tau_s * control_hz)))
        self.rng = np.random.default_rng(0)
        self._x = np.zeros(6)

    def reset(self, **kwargs):
        self._x = self.rng.normal(0.0, self.std, 6) if self.std > 0 else np.zeros(6)
        return self.env.reset(**kwargs)

    def action(self, action):
        if self.std <= 0:
            return action
        self._x = self.decay * self._x + np.sqrt(1.0 - self.decay**2) * self.rng.normal(0.0, self.std, 6)
        out = np.array(action, dtype=np.float32, copy=True)
        space = self.action_space
        out[:6] = np.clip(out[:6] + self._x, space.low[:6], space.high[:6])
        return out


class _EndWithDemonstrator(gym.Wrapper):
    """Truncates the episode when the demonstrator says it is done (or after ``max_steps``)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.policy: Any = None
        self.max_steps = 10_000
        self._steps = 0

    def reset(self, **kwargs):
        self._steps = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._steps += 1
        done_demo = bool(getattr(self.policy, "finished", False)) or self._steps >= self.max_steps
        return obs, reward, terminated, truncated or done_demo, info


def load_demonstrations(root: str | Path, dataset_id: str):
    """Open a local Minari dataset (never downloads); raises a clear error when it is missing."""
    import minari

    with minari_root(root) as path:
        if not (path / dataset_id).exists():
            raise FileNotFoundError(ERR_DATASET_MISSING.format(id=dataset_id, root=path))
        return minari.load_dataset(dataset_id, download=False)


def dataset_summary(dataset: Any) -> dict[str, Any]:
    """The ``tactilereflex`` metadata written by :func:`record_demonstrations`."""
    raw = dataset.storage.metadata.get(METADATA_KEY)
    return json.loads(raw) if isinstance(raw, str) else (raw or {})
