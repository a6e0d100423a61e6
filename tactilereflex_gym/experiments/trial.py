"""Running one seeded episode: build env + wrapper, step a policy, record telemetry and video.

Shared by Phase 2 (GraspPerturb-v0 under configs A-D) and Phase 3 (Pour-v0, frozen vs reflex).
"""

from __future__ import annotations

import importlib
import logging
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from tactilereflex_gym.contract import control_hz_of
from tactilereflex_gym.experiments.episode import STATE_CODES, EpisodeRecorder
from tactilereflex_gym.experiments.video import VideoRecorder
from tactilereflex_gym.reflex.params import ReflexParams
from tactilereflex_gym.wrappers.rerun_recorder import RerunRecorder, contact_masks, require_rerun
from tactilereflex_gym.wrappers.scene_view import SceneView

logger = logging.getLogger(__name__)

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


TACTILE_NOTE_KEYS = ("tactile_resolution", "resolution")
"""Keys of ``ReflexParams.notes`` under which a calibration records the tactile image size
(``[width, height]``): thresholds in pixels only hold at the resolution they were calibrated at."""


def tactile_resolution(params: ReflexParams) -> tuple[int, int] | None:
    """(width, height) the parameters were calibrated at, when the calibration recorded it."""
    for key in TACTILE_NOTE_KEYS:
        value = params.notes.get(key)
        if value is None:
            continue
        try:
            w, h = (int(v) for v in value)
        except (TypeError, ValueError):
            continue
        if w > 0 and h > 0:
            return w, h
    return None


def sim_env_kwargs(params: ReflexParams, env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``env_kwargs`` plus a tactile model at the calibrated resolution (unless one is given)."""
    out = dict(env_kwargs)
    res = tactile_resolution(params)
    if res is not None and "tactile" not in out and res != (640, 480):
        from tactilereflex_gym.sim.tactile import TactileConfig

        out["tactile"] = TactileConfig(width=res[0], height=res[1])
    return out


def wrap_env(env, condition: str, params: ReflexParams, hold_s: float = 2.0):
    """``"frozen"`` -> FrozenEffortWrapper; ``"A"``-``"D"`` or ``"reflex"`` (= D) -> TactileReflexWrapper."""
    from tactilereflex_gym.wrappers import FrozenEffortWrapper, TactileReflexWrapper

    if condition == "frozen":
        return FrozenEffortWrapper(env, params=params, hold_s=hold_s)
    channels = "D" if condition == "reflex" else condition
    return TactileReflexWrapper(env, params=params, channels=channels)


def _set_single_thread() -> None:
    # Trials run one per process: OpenCV's own thread pool would only fight the other workers.
    import cv2

    cv2.setNumThreads(1)


VIDEO_STRIDE = 2
"""Every 2nd control step goes into the video (6 fps at 12 Hz) and the Rerun recording's scene
camera: the software-GL scene render would otherwise cost about as much as the simulation itself."""
RERUN_SCENE_SIZE = (640, 360)
"""(width, height) of the scene camera in a Rerun recording made without a video."""


def _caption(caption, row: Mapping[str, float], info: Mapping[str, Any]) -> str:
    text = caption(row) if caption else ""
    reflex = info.get("reflex") if isinstance(info.get("reflex"), Mapping) else {}
    state = str(reflex.get("state", "")).split(".")[-1]
    fired = ",".join(reflex.get("fired") or ())
    return f"{text}   [{state}{' ' + fired if fired else ''}]" if state else text


def _tactile_labels(row: Mapping[str, float]) -> tuple[str, str]:
    out = []
    for side, s in (("left", "l"), ("right", "r")):
        contact = "contact" if row.get(f"contact_{s}", 0.0) > 0.5 else "no contact"
        out.append(f"{side}  F_n {row.get(f'fn_raw_{s}', math.nan):.1f}  S_y {row.get(f'sy_raw_{s}', math.nan):.2f}  "
                   f"{contact}")
    return out[0], out[1]


def rerun_paths(path: str | Path | None, tags: list[str]) -> dict[str, str]:
    """One .rrd file per recorded episode, beside ``path``: ``runs/pour.rrd`` and tag ``45ml_reflex``
    give ``runs/pour_45ml_reflex.rrd`` (an .rrd file holds one recording; the Rerun viewer opens
    several at once). Checks that rerun-sdk is installed first."""
    if path is None:
        return {}
    require_rerun()
    path = Path(path)
    stem = path.with_suffix("")
    return {tag: str(stem.parent / f"{stem.name}_{tag}.rrd") for tag in tags}


def episode_horizon_s(env, max_steps: int) -> float:
    """The episode's length in seconds as far as it is known before it runs (the strip plot's axis)."""
    hz = control_hz_of(env)
    horizon = max_steps / hz
    episode_s = getattr(env.unwrapped, "episode_s", None)
    if isinstance(episode_s, (int, float)) and math.isfinite(episode_s) and episode_s > 0:
        horizon = min(horizon, float(episode_s))
    return horizon


def run_episode(
    env,
    policy: Policy,
    seed: int,
    max_steps: int,
    video: VideoRecorder | None = None,
    caption: Callable[[Mapping[str, float]], str] | None = None,
    run_through_deformation: bool = True,
    rerun: RerunRecorder | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Step ``policy`` from ``env.reset(seed=seed)`` until truncation or ``max_steps``.

    A termination caused only by irreversible deformation does not stop the trial when
    ``run_through_deformation`` (the paper's protocol runs to its end and records deformation as
    an outcome; the physics stays valid); a drop or unstable physics ends it. ``video`` and
    ``rerun`` (a :class:`RerunRecorder`) record the episode as it runs. Returns the recorded series
    and the last ``info``.
    """
    if not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(ERR_MAX_STEPS.format(max_steps=max_steps))
    _set_single_thread()
    # once only deformation terminates the episode, the env reports termination and never
    # truncation again: the trial ends at the env's time limit itself
    episode_s = getattr(env.unwrapped, "episode_s", None)
    obs, info = env.reset(seed=int(seed))
    rec = EpisodeRecorder()
    camera = None
    if video is not None or (rerun is not None and rerun.scene is None):
        camera = SceneView(env, *(video.scene_size if video is not None else RERUN_SCENE_SIZE))
    try:
        for _ in range(max_steps):
            action = policy(obs, info)
            obs, _reward, terminated, truncated, info = env.step(action)
            row = rec.record(info, action)
            scene = None
            due = video is not None and video.due()
            if due or (rerun is not None and rerun.n_steps % VIDEO_STRIDE == 0):
                scene = camera.frame() if camera is not None else None
            if video is not None:
                if due:
                    left, right = env.unwrapped.tactile_frames()
                    video.add(scene, left, right, _caption(caption, row, info), row=row,
                              masks=contact_masks(env), labels=_tactile_labels(row))
                else:
                    video.skip(row)
            if rerun is not None:
                rerun.record(info, env=env, scene=scene)
            if truncated:
                break
            if terminated:
                fatal = bool(info.get("dropped")) or bool(info.get("physics_unstable"))
                if fatal or not (run_through_deformation and info.get("deformed")):
                    break
                if episode_s is not None and float(info.get("time", 0.0)) >= float(episode_s) - 1e-9:
                    break
    finally:
        if camera is not None:
            camera.close()
    return rec.arrays(), dict(info)


def run_recorded_trial(
    spec,
    env,
    policy: Policy,
    max_steps: int,
    caption: Callable[[Mapping[str, float]], str],
    metrics: Callable[[dict[str, np.ndarray], dict[str, Any]], dict[str, Any]],
):
    """Run one trial of ``spec`` on an already wrapped ``env`` (closed afterwards): the episode,
    the optional video and Rerun recording, the metrics, the timeline. Shared by the Phase 2 and
    Phase 3 runners."""
    import time

    from tactilereflex_gym.experiments.common import TrialResult

    video = None
    if spec.video_path:
        video = VideoRecorder(spec.video_path, fps=control_hz_of(env),
                              stride=int(spec.options.get("video_stride", VIDEO_STRIDE)),
                              fmt=spec.options.get("video_format", "auto"),
                              params=getattr(env, "params", None), horizon_s=episode_horizon_s(env, max_steps))
    rerun = None
    if spec.rerun_path:
        rerun = RerunRecorder(spec.rerun_path, params=getattr(env, "params", None), name=spec.label,
                              metadata={"trial": spec.label, "seed": spec.seed, "condition": spec.condition})
    t0 = time.perf_counter()
    try:
        series, last = run_episode(env, policy, seed=spec.seed, max_steps=max_steps, video=video, caption=caption,
                                   rerun=rerun)
        timeline = env_timeline(env)
        threshold = deform_threshold_mm(env)
    finally:
        env.close()
        if rerun is not None:
            rerun.close()
    result = metrics(series, last)
    result["deform_threshold_mm"] = threshold
    if video is not None:
        path = video.close()
        result["video"] = str(path) if path else ""
    if rerun is not None:
        result["rerun"] = str(rerun.path)
    return TrialResult(spec=spec, metrics=result, series=series, wall_s=time.perf_counter() - t0,
                       timeline=timeline)


def deform_threshold_mm(env) -> float:
    """The cup's permanent set counted as irreversible deformation (privileged; NaN if unknown)."""
    spec = getattr(getattr(env.unwrapped, "world", None), "spec", None)
    value = getattr(spec, "deform_threshold_mm", None)
    return float(value) if value is not None else math.nan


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
