"""Run the TactileReflex core on synthetic tactile frames and print what each channel did.

1. Phase-1 style calibration on one synthetic protocol run (noise floor -> tau, n_min; static
   hold, slips, press-releases, closing -> theta_q, f_lim, theta_s, theta_c, f_stop).
2. The calibrated controller (channel set D, or --channels) on a second recording with the same
   synthetic sensors (new pixel noise):
   closing, static hold, liftoff and pushes (slip), press-releases (force, load decrease).

Usage: ``.venv/bin/python examples/synthetic_reflex.py [--size 320x240] [--channels D] [--out DIR]``
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections import Counter

from tactilereflex_gym.reflex import (
    CHANNEL_SETS,
    CalibrationRecording,
    ReflexController,
    ReflexParams,
    ReflexState,
    TactileProxies,
    calibrate_thresholds,
    estimate_noise_floor,
    write_calibration,
)
from tactilereflex_gym.reflex.synthetic import synthetic_protocol

OBJECT_WIDTH = 0.030
"""Stroke (m) at which the simulated fingers meet the object."""


def calibrate(shape, seed: int, static_frames: int, out: str | None) -> ReflexParams:
    frames = list(synthetic_protocol(shape, seed=seed, static_frames=static_frames))
    free = [f for f in frames if not f.grasp]
    nl = estimate_noise_floor([f.left for f in free[1:]], free[0].left)
    nr = estimate_noise_floor([f.right for f in free[1:]], free[0].right)
    params = ReflexParams(tau=max(nl.tau, nr.tau), n_min=max(nl.n_min, nr.n_min))
    proxies = TactileProxies(params)
    proxies.set_reference(free[0].left, free[0].right)
    readings = [proxies.update(f.left, f.right, refresh_reference=not f.grasp) for f in frames]
    proxies.close()
    rec = CalibrationRecording.from_readings(readings, [f.event for f in frames], [f.slip_true for f in frames],
                                             params, noise=[nl, nr])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a short synthetic hold: few-sample warnings are expected
        result = calibrate_thresholds(rec)
    print(f"calibration on {len(frames)} synthetic frames (seed {seed}):")
    for name in ("tau", "n_min", "theta_s", "theta_q", "theta_c", "f_lim", "f_stop"):
        d = result.derivations[name]
        print(f"  {name:8s} = {d.value:9.4g}   {d.rule}")
    h = result.heldout
    print(f"  theta_s held-out: TPR {h.detected}/{h.n_events} events, FPR {h.false_alarms}/{h.n_frames} frames")
    if out:
        paths = write_calibration(result, out)
        print(f"  report written: {', '.join(str(p) for p in paths.values())}")
    return result.params


def run(params: ReflexParams, shape, seed: int, channels: str) -> None:
    proxies, ctl = TactileProxies(params), ReflexController(params, channels)
    # the same (synthetic) sensors as the calibration, a new recording: other pixel noise
    frames = list(synthetic_protocol(shape, seed=seed, static_frames=60, noise_seed=seed + 1000))
    proxies.set_reference(frames[0].left, frames[0].right)
    fired: Counter[str] = Counter()
    by_event: dict[str, Counter[str]] = {}
    # the open fingers stand just around the object: the scripted closing frames then end at contact
    open_stroke = OBJECT_WIDTH + 8 * params.close_step
    measured = open_stroke
    effort_lo = effort_hi = None
    t_total = 0.0
    print(f"\nreflex run, channel set {channels} {CHANNEL_SETS[channels]}, {len(frames)} cycles (new noise):")
    last_state = None
    for k, f in enumerate(frames):
        t0 = time.perf_counter()
        reading = proxies.update(f.left, f.right, refresh_reference=ctl.state is ReflexState.IDLE)
        cmd = ctl.step(reading, measured, grasp=f.grasp)
        t_total += time.perf_counter() - t0
        # the fingers follow the stroke command until they meet the object
        measured = max(cmd.position, OBJECT_WIDTH) if f.grasp else open_stroke
        if cmd.state is not last_state:
            print(f"  cycle {k:4d}: {cmd.state.value:8s} (event {f.event}, effort {cmd.effort:.0f}, "
                  f"stroke {1000 * cmd.position:.1f} mm)")
            last_state = cmd.state
        for ch in cmd.fired:
            fired[ch] += 1
            by_event.setdefault(f.event, Counter())[ch] += 1
        if cmd.state is ReflexState.HOLDING:
            effort_lo = cmd.effort if effort_lo is None else min(effort_lo, cmd.effort)
            effort_hi = cmd.effort if effort_hi is None else max(effort_hi, cmd.effort)
    proxies.close()
    print("  channel activity (cycles fired):")
    for ch in ("slip", "release", "protect"):
        where = ", ".join(f"{ev} {n}" for ev, c in sorted(by_event.items()) for c_name, n in c.items() if c_name == ch)
        print(f"    {ch:8s} {fired[ch]:4d}   {('during: ' + where) if where else ''}")
    print(f"  holding effort range {effort_lo:.0f}..{effort_hi:.0f} counts; final effort {cmd.effort:.0f}, "
          f"stroke {1000 * cmd.position:.2f} mm (p_hold {1000 * (cmd.p_hold or 0):.2f} mm)")
    print(f"  mean proxies + controller time {1000 * t_total / len(frames):.2f} ms/cycle at {shape[1]}x{shape[0]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="320x240", help="tactile resolution WxH (the paper: 640x480)")
    ap.add_argument("--channels", default="D", choices=sorted(CHANNEL_SETS))
    ap.add_argument("--static-frames", type=int, default=800, help="length of the calibration static hold")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="write the calibration report (params.json, report, PNG) here")
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.lower().split("x"))
    params = calibrate((h, w), args.seed, args.static_frames, args.out)
    run(params, (h, w), args.seed, args.channels)


if __name__ == "__main__":
    main()
