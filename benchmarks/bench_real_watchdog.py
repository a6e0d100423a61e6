"""Real-robot stack on the simulated Piper: watchdog detection latency per fault (target <= 150 ms,
frozen CAN values while a move is pending too), CAN feedback rate, control-loop timing. The full
fault campaign (every fault, what is commanded after it) is benchmarks/bench_real_faults.py.

    .venv/bin/python benchmarks/bench_real_watchdog.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import logging
import time
import warnings

import numpy as np

from tactilereflex_gym.hardware import protocol as P
from tactilereflex_gym.testing.grasp_scene import wait_until
from tactilereflex_gym.testing.piper_fixtures import simulated_env

FAULTS = {
    "can silence": ("node", dict(silent=True)),
    "gripper id dropped": ("node", dict(dropped_ids={P.ID_GRIPPER_FEEDBACK})),
    "malformed gripper frames": ("node", dict(malformed_ids={P.ID_GRIPPER_FEEDBACK})),
    "gripper driver error bit": ("node", dict(gripper_status_bits=1 << P.BIT_DRIVER_ERROR)),
    "joint driver error bit": ("node", dict(driver_status_bits=1 << P.BIT_DRIVER_ERROR)),
    "camera stopped": ("camera", dict(stop=True)),
    "camera frozen": ("camera", dict(freeze=True)),
    "camera all black": ("camera", dict(garbage="black")),
    "camera wrong size": ("camera", dict(garbage="size")),
}


def one(kind: str, fault: dict) -> float:
    with simulated_env() as (env, node, scene):
        env.reset()
        act = np.concatenate([env.home_qpos, [0.0, 1500.0]]).astype(np.float32)
        for _ in range(30):
            env.step(act)
            if node.snapshot().stalled:
                break
        if env.supervisor.fault is not None:  # an overloaded machine tripped a limit before the injection
            return float("nan")
        t0 = time.monotonic()
        if kind == "node":
            node.inject(**fault)
        else:
            env.cameras.right.inject_fault(**fault)
        wait_until(lambda: env.supervisor.fault is not None, 1.0)
        f = env.supervisor.fault
        return (f.t - t0) * 1000 if f is not None else float("inf")


def frozen_can() -> float:
    with simulated_env() as (env, node, scene):
        env.reset()
        node.inject(frozen=True)
        t0 = time.monotonic()
        target = env.home_qpos.copy()
        target[0] += 0.5
        act = np.concatenate([target, [0.07, 0.0]]).astype(np.float32)
        while env.supervisor.fault is None and time.monotonic() - t0 < 1.0:
            env.step(act)
        f = env.supervisor.fault
        return (f.t - t0) * 1000 if f is not None else float("inf")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    logging.disable(logging.CRITICAL)  # every injected fault logs an error by design
    print(f"watchdog detection latency (ms) over {args.repeats} runs, simulated Piper on virtual CAN")
    worst = 0.0
    for name, (kind, fault) in FAULTS.items():
        lat = np.array([one(kind, fault) for _ in range(args.repeats)])
        worst = max(worst, float(np.nanmax(lat)))
        print(f"  {name:26s} median {np.nanmedian(lat):6.1f}  max {np.nanmax(lat):6.1f}"
              + (f"  ({int(np.isnan(lat).sum())} runs tripped before the injection)" if np.isnan(lat).any() else ""))
    print(f"  worst {worst:.1f} ms (target 150 ms)")
    lat = [frozen_can() for _ in range(args.repeats)]
    print(f"  {'can values frozen':26s} median {np.median(lat):6.1f}  max {max(lat):6.1f}  "
          "(target 150 ms)")
    with simulated_env() as (env, node, scene):
        env.reset()
        act = np.concatenate([env.home_qpos, [0.07, 0.0]]).astype(np.float32)
        n0, t0, c0 = node.frames_sent, time.monotonic(), time.process_time()
        steps = 36
        for _ in range(steps):
            _, _, _, _, info = env.step(act)
        wall = time.monotonic() - t0
        print(f"control loop: {steps / wall:.2f} Hz (target {env.control_hz:g}), overruns {info['loop_overruns']}, "
              f"watchdog max poll gap {1000 * info['watchdog_max_poll_gap_s']:.1f} ms")
        print(f"simulated node: {(node.frames_sent - n0) / wall:.0f} CAN frames/s; whole stack CPU "
              f"{100 * (time.process_time() - c0) / wall:.0f}% of one core")


if __name__ == "__main__":
    main()
