"""Reflex core benchmark: full dual-sensor cycle rate and S_y accuracy of each flow backend.

Synthetic 640x480 tactile frames (gel background, elliptical contact carrying an object-fixed
texture) moved by known sub-pixel shifts. For every backend configuration it prints

- the cycle rate: two frames in, ``TactileProxies.update`` and ``ReflexController.step`` out
  (rendering excluded), median over the timed cycles;
- the S_y error relative to full-frame Farneback (the paper's definition) on the same frame
  pairs, worst case over slip-sized shifts 0.2-2 px/frame, contact sizes and texture scales,
  and the error against the true shift for reference.

Run: ``MUJOCO_GL=egl .venv/bin/python benchmarks/bench_reflex.py [--quick]``. The machine may be
shared: the rates are what this run measured, not a guarantee.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import cv2
import numpy as np

from tactilereflex_gym.reflex import ReflexController, ReflexParams, TactileProxies
from tactilereflex_gym.reflex.synthetic import ContactPatch, SyntheticSensor

SHAPE = (480, 640)
SHIFTS = (0.2, 0.5, 1.0, 2.0)
# semi-axes as fractions of the frame: small, medium and large contacts
SIZES = {"small": (0.06, 0.08), "medium": (0.14, 0.18), "large": (0.28, 0.32)}
REFERENCE = dict(flow_backend="farneback_full", farneback_levels=3, farneback_iterations=3)
"""The paper's definition: Farneback on the full frame, OpenCV's standard 0.5/3/15/3/5/1.2 settings."""
CONFIGS = {
    "farneback_full 3 levels (reference)": REFERENCE,
    "farneback_full 1 level": dict(flow_backend="farneback_full"),
    "farneback_roi (default)": dict(flow_backend="farneback_roi"),
    "farneback_roi budget 16k": dict(flow_backend="farneback_roi", flow_max_pixels=16384),
    "farneback_roi budget 64k": dict(flow_backend="farneback_roi", flow_max_pixels=65536),
    "farneback_roi crop, no budget": dict(flow_backend="farneback_roi", flow_max_pixels=10**7),
    "farneback_roi downscale 2": dict(flow_backend="farneback_roi", flow_downscale=2, flow_max_pixels=10**7),
    "dis ultrafast": dict(flow_backend="dis", dis_preset="ultrafast"),
    "dis medium": dict(flow_backend="dis", dis_preset="medium"),
}


def patch(size: str, cx_off: float = 0.0) -> ContactPatch:
    fx, fy = SIZES[size]
    h, w = SHAPE
    return ContactPatch(w * 0.5 + cx_off, h * 0.5, w * fx, h * fy)


def sy_pairs(sensor: SyntheticSensor, size: str, shift: float, n: int = 2):
    """Frames of a texture slipping at ``shift`` px/frame."""
    return [sensor.render(patch(size), k * shift) for k in range(n + 1)]


def measure_sy(params: ReflexParams, seq_l, seq_r, bg_l, bg_r) -> tuple[float, float]:
    px = TactileProxies(params)
    px.set_reference(bg_l, bg_r)
    vals = []
    for a, b in zip(seq_l, seq_r, strict=True):
        r = px.update(a, b, refresh_reference=False)
        vals.append((r.left.sy_raw, r.right.sy_raw))
    px.close()
    v = np.asarray(vals[1:])
    return float(v[:, 0].mean()), float(v[:, 1].mean())


def accuracy(configs: dict, sigmas, seed: int) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {name: {"vs_full": 0.0, "vs_truth": 0.0} for name in configs}
    for sigma in sigmas:
        sl = SyntheticSensor(SHAPE, seed=seed, texture_sigma=sigma)
        sr = SyntheticSensor(SHAPE, seed=seed + 1, texture_sigma=sigma)
        bg_l, bg_r = sl.render(None), sr.render(None)
        for size in SIZES:
            for shift in SHIFTS:
                seq_l, seq_r = sy_pairs(sl, size, shift), sy_pairs(sr, size, shift)
                ref = measure_sy(ReflexParams(n_min=25, **REFERENCE), seq_l, seq_r, bg_l, bg_r)
                for name, cfg in configs.items():
                    got = measure_sy(ReflexParams(n_min=25, **cfg), seq_l, seq_r, bg_l, bg_r)
                    for g, r in zip(got, ref, strict=True):
                        out[name]["vs_full"] = max(out[name]["vs_full"], abs(g - r) / r)
                        out[name]["vs_truth"] = max(out[name]["vs_truth"], abs(g - shift) / shift)
    return out


def rate(cfg: dict, size: str, cycles: int, seed: int) -> tuple[float, float]:
    """Median cycles per second (wall clock) and median CPU ms per cycle (all threads; less
    sensitive to other users of the machine) of proxies + controller on a slipping contact."""
    sl, sr = SyntheticSensor(SHAPE, seed=seed), SyntheticSensor(SHAPE, seed=seed + 1)
    bg_l, bg_r = sl.render(None), sr.render(None)
    frames = [(sl.render(patch(size), 0.5 * k), sr.render(patch(size, 10.0), 0.3 * k)) for k in range(8)]
    params = ReflexParams(n_min=25, f_stop=0.5, **cfg)
    px, ctl = TactileProxies(params), ReflexController(params)
    px.set_reference(bg_l, bg_r)
    times, cpu = [], []
    for k in range(cycles + 3):
        a, b = frames[k % len(frames)]
        c0, t0 = time.process_time(), time.perf_counter()
        reading = px.update(a, b, refresh_reference=False)
        ctl.step(reading, 0.03)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    px.close()
    return 1.0 / statistics.median(times[3:]), 1e3 * statistics.median(cpu[3:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one texture scale, fewer timed cycles")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sigmas = (2.0,) if args.quick else (1.5, 2.0, 3.0)
    cycles = 10 if args.quick else 40
    print(f"reflex core benchmark: {SHAPE[1]}x{SHAPE[0]} frames, OpenCV {cv2.__version__}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} (shared machine)")
    acc = accuracy(CONFIGS, sigmas, args.seed)
    head = (f"{'backend':36s} " + " ".join(f"{s + ' Hz (CPU ms)':>20s}" for s in SIZES)
            + f" {'err vs full':>11s} {'err vs truth':>12s}")
    print(head)
    print("-" * len(head))
    for name, cfg in CONFIGS.items():
        res = [rate(cfg, size, cycles if "full" not in name else max(3, cycles // 5), args.seed) for size in SIZES]
        a = acc[name]
        print(f"{name:36s} " + " ".join(f"{h:11.1f} ({c:5.1f})  " for h, c in res)
              + f" {100 * a['vs_full']:10.1f}% {100 * a['vs_truth']:11.1f}%")
    print("Hz: dual-sensor cycle (two 640x480 frames -> proxies -> controller), median wall clock; CPU ms: median "
          "process CPU time per cycle, both threads. Errors: worst relative S_y error over shifts "
          f"{SHIFTS} px/frame, contact sizes {tuple(SIZES)}, texture sigmas {sigmas}.")
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
