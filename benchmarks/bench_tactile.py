"""Speed of the simulated tactile sensors: both images per call, on one core.

Targets (issue 4): <= 10 ms at 640x480 and <= 2 ms at 160x120 for both sensors; a full env step
with both images >= 100 steps/s at 640x480 and >= 400 steps/s at 160x120 *at 50 Hz* (10 physics
steps per env step, the step those targets were sized for). At the env's default 12 Hz a step is
one 1/12 s control period (42 physics steps with noslip), so there the figure is simulated seconds
per CPU second, with the same targets restated: >= 2 (640x480) and >= 8 (160x120) (issue 19).

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_tactile.py [--frames 200] [--env [--control-hz 12]]
"""

from __future__ import annotations

import argparse
import time

import cv2
import mujoco
import numpy as np

from tactilereflex_gym.sim.tactile import TactileConfig, TactileSensorModel
from tactilereflex_gym.sim.tactile_testscene import build_test_scene, squeeze


def bench_render(size: tuple[int, int], frames: int, contact: bool) -> tuple[float, float]:
    """Median wall-clock and CPU milliseconds per render() call (both sensors).

    CPU time (``time.process_time``) is what one core spends; on a shared machine the wall clock
    also counts the time the process waits for a core."""
    model, data = build_test_scene()
    if contact:
        squeeze(model, data, 2.0, 0.5)
    sensor = TactileSensorModel(model, TactileConfig(width=size[0], height=size[1]))
    sensor.reset(np.random.default_rng(0))
    wall, cpu = [], []
    for _ in range(frames):
        mujoco.mj_step(model, data)
        t0, c0 = time.perf_counter(), time.process_time()
        sensor.render(data)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return 1e3 * float(np.median(wall)), 1e3 * float(np.mean(cpu))


ENV_BLOCK_STEPS = 25


def bench_env(size: tuple[int, int] | None, steps: int, control_hz: float) -> tuple[float, float] | None:
    """Env steps/s of CalibrationProtocol-v0 with both images (``size`` None: without images),
    gripper squeezing the cup; one step is 1 / control_hz s of simulated time.

    Returns (best, median) over blocks of ENV_BLOCK_STEPS steps, in CPU time: this machine's speed
    swings by a third within minutes, and the best block is what the code costs when nothing else
    interferes."""
    try:
        import gymnasium

        from tactilereflex_gym.envs.registration import register_envs
        from tactilereflex_gym.experiments.phase1_calibration import ScriptedGrasp

        register_envs()
        env = gymnasium.make("TactileReflex/CalibrationProtocol-v0", static_hold_s=60.0,
                             tactile=TactileConfig(width=size[0], height=size[1]) if size else None,
                             control_hz=control_hz)
    except Exception as exc:  # noqa: BLE001 - the env is another engineer's; report and go on
        print(f"  env benchmark skipped: {exc}")
        return None
    env.reset(seed=0)
    grasp = ScriptedGrasp(effort=2500.0)
    for _ in range(int(2.5 * control_hz)):  # close and settle before timing
        env.step(grasp(env, None))
    per_step = []
    for _ in range(max(1, steps // ENV_BLOCK_STEPS)):
        c0 = time.process_time()
        for _ in range(ENV_BLOCK_STEPS):
            env.step(grasp(env, None))
        per_step.append((time.process_time() - c0) / ENV_BLOCK_STEPS)
    env.close()
    return 1.0 / min(per_step), 1.0 / float(np.median(per_step))


ENV_TARGET_50HZ = (100, 400)
"""Env steps/s with both images at 50 Hz, 640x480 / 160x120 (= 2 / 8 simulated s per CPU s)."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--env", action="store_true", help="also time full env steps (needs the sim env)")
    ap.add_argument("--threads", type=int, default=1, help="OpenCV threads (1 = one core)")
    ap.add_argument("--control-hz", type=float, default=12.0,
                    help="env control rate for --env (12 = the env default; a step is 0.002 s physics "
                         "steps over 1 / control_hz s, i.e. 42 at 12 Hz, 10 at 50 Hz)")
    args = ap.parse_args()
    cv2.setNumThreads(args.threads)
    print(f"tactile render, both sensors, OpenCV threads={args.threads} ({args.frames} frames; "
          f"wall = median, CPU = mean process time)")
    for size, target in (((640, 480), 10.0), ((160, 120), 2.0)):
        for contact in (True, False):
            ms, cpu = bench_render(size, args.frames, contact)
            label = "contact   " if contact else "no contact"
            print(f"  {size[0]}x{size[1]} {label}: {ms:6.2f} ms wall, {cpu:6.2f} ms CPU  (target <= {target} ms)")
    if args.env:
        print(f"env steps at {args.control_hz:g} Hz (CPU time; best / median of {ENV_BLOCK_STEPS}-step blocks)")
        for size, target in (((640, 480), ENV_TARGET_50HZ[0]), ((160, 120), ENV_TARGET_50HZ[1]), (None, None)):
            rate = bench_env(size, 300, args.control_hz)
            if rate is not None:
                label = f"{size[0]}x{size[1]}" if size else "no images"
                if not target:
                    goal = ""
                elif args.control_hz == 50.0:
                    goal = f"  (target >= {target} steps/s at 50 Hz)"
                else:
                    goal = f"  (target >= {target / 50.0:g} simulated s per CPU s)"
                print(f"  {label:9s}: {rate[0]:6.1f} / {rate[1]:6.1f} steps/s = "
                      f"{rate[0] / args.control_hz:5.1f} simulated s per CPU s{goal}")


if __name__ == "__main__":
    main()
