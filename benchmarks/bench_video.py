"""Cost of the runners' video and Rerun recording per recorded frame, on one core.

Steps a 45 ml reflex pour and, every 2nd step (the runners' ``VIDEO_STRIDE``), times the framed
scene render, the strip plot, the dashboard composition, the H.264 encoding and one Rerun step;
prints the median wall and mean CPU milliseconds of each and the file sizes. The encoder runs in
an ffmpeg subprocess: "encode" CPU is only this process's share (piping the frame).

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_video.py [--steps 120]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from tactilereflex_gym.experiments.common import resolve_calibrated_params
from tactilereflex_gym.experiments.episode import EpisodeRecorder
from tactilereflex_gym.experiments.phase3_pour import demo_policy
from tactilereflex_gym.experiments.trial import make_env, wrap_env
from tactilereflex_gym.experiments.video import VideoRecorder, compose_dashboard, has_mp4
from tactilereflex_gym.wrappers.rerun_recorder import RerunRecorder, contact_masks, has_rerun
from tactilereflex_gym.wrappers.scene_view import SceneView


class Timer:
    def __init__(self) -> None:
        self.wall: dict[str, list[float]] = {}
        self.cpu: dict[str, list[float]] = {}

    def __call__(self, name, fn, *args, **kwargs):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn(*args, **kwargs)
        self.wall.setdefault(name, []).append(time.perf_counter() - t0)
        self.cpu.setdefault(name, []).append(time.process_time() - c0)
        return out

    def report(self) -> None:
        for name in self.wall:
            print(f"{name:>14}: {1e3 * np.median(self.wall[name]):7.1f} ms wall (median), "
                  f"{1e3 * np.mean(self.cpu[name]):7.1f} ms CPU (mean), {len(self.wall[name])} calls")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=120)
    args = ap.parse_args()
    params, _ = resolve_calibrated_params("soft")
    env = wrap_env(make_env("TactileReflex/Pour-v0", cup="soft", volume_ml=45.0), "reflex", params)
    policy, _ = demo_policy(env.unwrapped.demo_trajectory(), 12.0)
    obs, info = env.reset(seed=0)
    tmp = Path(tempfile.mkdtemp())
    video = VideoRecorder(tmp / "v.mp4", fps=12.0, stride=2, fmt="mp4" if has_mp4() else "gif", params=params,
                          horizon_s=20.0)
    view = SceneView(env, *video.scene_size)
    rerun = RerunRecorder(tmp / "r.rrd", params=params) if has_rerun() else None
    rec, t = EpisodeRecorder(), Timer()
    for k in range(args.steps):
        obs, _, _, _, info = t("env step", env.step, policy(obs, info))
        row = rec.record(info)
        video.plot.push(row)
        if k % 2:
            continue
        scene = t("scene render", view.frame)
        left, right = env.unwrapped.tactile_frames()
        plot = t("strip plot", video.plot.render)
        frame = t("compose", compose_dashboard, scene, left, right, plot, "bench", masks=contact_masks(env))
        t("encode", video._write, frame)
        if rerun is not None:
            t("rerun step", rerun.record, info, env=env, scene=scene)
    path = video.close()
    view.close()
    t.report()
    print(f"video: {path.stat().st_size / 1e3:.0f} kB for {video.n_frames} frames ({path.suffix})")
    if rerun is not None:
        rerun.close()
        print(f"rerun: {rerun.path.stat().st_size / 1e6:.1f} MB for {args.steps // 2} logged steps "
              "(every 2nd step here; the runners log every step)")


if __name__ == "__main__":
    main()
