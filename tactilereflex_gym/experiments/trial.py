"""Running one seeded episode: build env + wrapper, step a policy, record telemetry and video.

Shared by Phase 2 (GraspPerturb-v0 under configs A-D) and Phase 3 (Pour-v0, frozen vs reflex).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from tactilereflex_gym.experiments.episode import STATE_CODES, EpisodeRecorder
from tactilereflex_gym.experiments.video import VideoRecorder
from tactilereflex_gym.reflex.params import ReflexParams

ERR_ENV_ID = "cannot build env {env_id!r}: {reason}"
ERR_MAX_STEPS = "max_steps must be a positive integer, got {max_steps!r}"

Policy = Callable[[Any, Mapping[str, Any]], np.ndarray]


def make_env(env_id: str, **kwargs: Any):
    """``gymnasium.make`` for registered ids, or import a ``"module:Class"`` entry point directly."""
    import gymnasium

    from tactilereflex_gym.envs.registration import register_envs

    register_envs()
    if env_id in gymnasium.registry:
        return gymnasium.make(env_id, disable_env_checker=True, **kwargs)
    if ":" not in env_id:
        raise ValueError(ERR_ENV_ID.format(env_id=env_id, reason="not a registered id nor 'module:Class'"))
    module, attr = env_id.split(":", 1)
    try:
        cls = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(ERR_ENV_ID.format(env_id=env_id, reason=exc)) from exc
    return cls(**kwargs)


def wrap_env(env, condition: str, params: ReflexParams, hold_s: float = 2.0):
    """``"frozen"`` -> FrozenEffortWrapper; ``"A"``-``"D"`` or ``"reflex"`` (= D) -> TactileReflexWrapper."""
    try:
        from wrappers import FrozenEffortWrapper, TactileReflexWrapper
    except ImportError:  # package __init__ not exporting yet: the modules themselves
        from wrappers.frozen_effort import FrozenEffortWrapper
        from wrappers.reflex_wrapper import TactileReflexWrapper

    if condition == "frozen":
        return FrozenEffortWrapper(env, params=params, hold_s=hold_s)
    channels = "D" if condition == "reflex" else condition
    return TactileReflexWrapper(env, params=params, channels=channels)


def _set_single_thread() -> None:
    # Trials run one per process: OpenCV's own thread pool would only fight the other workers.
    import cv2

    cv2.setNumThreads(1)


def run_episode(
    env,
    policy: Policy,
    seed: int,
    max_steps: int,
    video: VideoRecorder | None = None,
    caption: Callable[[Mapping[str, float]], str] | None = None,
    stop: Callable[[Mapping[str, Any]], bool] | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Step ``policy`` from ``env.reset(seed=seed)`` until termination, truncation, ``stop(info)``
    or ``max_steps``. Returns the recorded series and the last ``info``."""
    if not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(ERR_MAX_STEPS.format(max_steps=max_steps))
    _set_single_thread()
    obs, info = env.reset(seed=int(seed))
    rec = EpisodeRecorder()
    for _ in range(max_steps):
        action = policy(obs, info)
        obs, _reward, terminated, truncated, info = env.step(action)
        row = rec.record(info, action)
        if video is not None:
            scene = None
            try:
                scene = env.render()
            except Exception:  # noqa: BLE001 - a missing GL context must not kill the trial
                scene = None
            left, right = env.unwrapped.tactile_frames()
            video.add(scene, left, right, caption(row) if caption else "")
        if terminated or truncated or (stop is not None and stop(info)):
            break
    return rec.arrays(), dict(info)


def env_timeline(env) -> list[tuple[float, float, str]]:
    """``env.unwrapped.timeline()`` as plain tuples (empty when the env has none)."""
    fn = getattr(env.unwrapped, "timeline", None)
    if not callable(fn):
        return []
    try:
        return [(float(a), float(b), str(e)) for a, b, e in fn()]
    except Exception:  # noqa: BLE001 - the timeline only decorates figures
        return []


def first_time(series: Mapping[str, np.ndarray], mask: np.ndarray) -> float:
    """Time of the first True of ``mask`` (NaN when never)."""
    idx = np.flatnonzero(mask)
    return float(series["t"][idx[0]]) if idx.size else math.nan


def holding_mask(series: Mapping[str, np.ndarray]) -> np.ndarray:
    """Frames where the gripper holds the object: HOLDING, or FROZEN (the baseline after its hold)."""
    return (series["state"] == STATE_CODES["HOLDING"]) | (series["state"] == STATE_CODES["FROZEN"])


def nanmax(x: np.ndarray) -> float:
    x = np.asarray(x, float)
    return float(np.nanmax(x)) if x.size and np.isfinite(x).any() else math.nan


def nanmin(x: np.ndarray) -> float:
    x = np.asarray(x, float)
    return float(np.nanmin(x)) if x.size and np.isfinite(x).any() else math.nan


def ever(x: np.ndarray) -> bool:
    """True when the flag series was ever set (NaN counts as not reported, not as set)."""
    x = np.asarray(x, float)
    return bool(np.nan_to_num(x, nan=0.0).max(initial=0.0) > 0.5)


def count_or_sum(series: Mapping[str, np.ndarray], counter: str, flag: str) -> int:
    """Episode counter from the wrapper when it reports one, else the number of flagged frames."""
    c = series.get(counter)
    if c is not None and np.isfinite(c).any():
        return int(np.nanmax(c))
    return int(np.nansum(series[flag]))
