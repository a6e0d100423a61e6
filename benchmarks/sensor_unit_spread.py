"""How far differences between the two sensor units go towards the paper's L/R asymmetry.

    MUJOCO_GL=egl .venv/bin/python benchmarks/sensor_unit_spread.py [--spread 0 0.2] [--cups soft hard]

For each cup and each spread r, the Phase 1 protocol (6 episodes of 20 s static hold, seeds 0-5,
640x480, as in ``tactilereflex fidelity``) with ``TactileConfig(randomize=r)``: each sensor draws its
own gel, LED and camera parameters, every RANDOMIZED_FIELDS entry scaled by U(1 - r, 1 + r). Prints
the scorecard's L/R rows (static F_n and contact area, dominant / non-dominant per episode) and the
thresholds the spread moves. r = 0 is the shipped model (both units identical). The paper gives no
unit-to-unit spread of its sensors, so r is a probe here, never a fitted model parameter; about a
minute per cup and spread with two workers.
"""

from __future__ import annotations

import argparse
import tempfile

KEYS = ("cross/fn_lr", "cross/area_lr", "cross/fn_static", "thresholds/f_lim", "thresholds/theta_s",
        "separation/liftoff_min")


def measure(cup: str, spread: float, workers: int) -> dict:
    from tactilereflex_gym.experiments.fidelity import TACTILE_SIZE, CalibrationJob, calibrate_cup
    from tactilereflex_gym.experiments.fidelity_stats import measure_calibration
    from tactilereflex_gym.sim.tactile import TactileConfig

    tactile = TactileConfig(width=TACTILE_SIZE[0], height=TACTILE_SIZE[1], randomize=spread)
    with tempfile.TemporaryDirectory() as out:   # the fidelity run's protocol: 6 episodes, 20 s holds, seeds 0-5
        m = measure_calibration(calibrate_cup(CalibrationJob(cup, out, 6, 0, 20.0, False, workers, tactile=tactile)))
    return {k: m[f"{k}/{cup}"] for k in KEYS}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--spread", type=float, nargs="+", default=[0.0, 0.2], help="per-unit spreads r to probe")
    p.add_argument("--cups", nargs="+", default=["soft", "hard"], choices=["soft", "hard"])
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args(argv)
    print(f"{'cup':<5} {'r':>4}  " + "  ".join(f"{k.split('/')[1]:>16}" for k in KEYS))
    for cup in args.cups:
        for r in args.spread:
            row = measure(cup, r, args.workers)
            cells = []
            for k in KEYS:
                v = row[k]
                sd = f" ±{v.sd:.2f}" if v.sd == v.sd else ""   # NaN: a single value
                cells.append(f"{v.value:>10.3g}{sd:>6}")
            print(f"{cup:<5} {r:>4.2f}  " + "  ".join(cells), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
