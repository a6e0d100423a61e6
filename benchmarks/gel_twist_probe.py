"""Probe: does the gel's own twist compliance, put into the physics, make the frozen cup drift gradually?

    MUJOCO_GL=egl .venv/bin/python benchmarks/gel_twist_probe.py [--mode rigid twist] [--volume 45] [--trials 5]

The shipped physics pad is rigid tangentially: the frozen cup sticks until the tilt's torque reaches
the grip's friction limit, then pivots in one burst (docs/simulator.md, Limitations). On the robot
the frozen cup drifted from the start of the tilt. ``--mode twist`` mounts each physics pad on a
hinge about its normal with the gel's Mindlin twist stiffness 16 G a^3 / 3 (G = 0.3 MPa, the
tactile model's gel; a = 2.5 mm, the static hold's contact radius) and the tactile model's
viscoelastic lag (damping = stiffness x 0.15 s). This is a probe of the physics only, not a model
change: the tactile images then count the twist twice (the sensor model adds its own), so read the
drift and the drops, not S_y. Frozen-effort pours on the soft cup with the shipped 160x120
calibration, trial seeds from base seed 0 as in ``tactilereflex pour``; about 40 s per mode.
"""

from __future__ import annotations

import argparse

import numpy as np

GEL_SHEAR_MODULUS_PA = 0.3e6
CONTACT_RADIUS_M = 2.5e-3
LAG_S = 0.15
PARAMS = "tactilereflex_gym/data/calibrated_soft_160x120.json"


def twist_gripper_xml(original):
    """``scene.gripper_xml`` with each pad geom on a hinge about the pad normal (gripper y)."""
    from tactilereflex_gym.sim import scene

    k = 16.0 * GEL_SHEAR_MODULUS_PA * CONTACT_RADIUS_M**3 / 3.0

    def xml() -> str:
        s = original()
        for side, sgn in (("left", 1), ("right", -1)):
            start = s.index(f'<geom name="pad_{side}"')
            end = s.index("/>", start) + 2
            pos = f"0 {sgn * scene.PAD_THICK / 2} 0"
            geom = s[start:end].replace(f'pos="{pos}"', 'pos="0 0 0"')
            hinge = (f'<joint name="gel_{side}_twist" type="hinge" axis="0 1 0" stiffness="{k:.6g}" '
                     f'damping="{k * LAG_S:.6g}" armature="1e-6"/>')
            s = s[:start] + f'<body name="gel_{side}" pos="{pos}" gravcomp="1">{hinge}{geom}</body>' + s[end:]
        return s

    return xml


def run(mode: str, volume_ml: float, trials: int) -> None:
    from tactilereflex_gym.sim import scene

    original = scene.gripper_xml
    if mode == "twist":
        scene.gripper_xml = twist_gripper_xml(original)
    try:
        from tactilereflex_gym.experiments.common import TrialSpec, trial_seeds
        from tactilereflex_gym.experiments.phase3_pour import execution_mask, run_pour_trial

        for seed in trial_seeds(0, trials):
            r = run_pour_trial(TrialSpec("pour", "frozen", "soft", 0, seed, PARAMS, float(volume_ml)))
            s, m = r.series, r.metrics
            ex = np.flatnonzero(execution_mask(s))
            drift = np.abs(s["drift_angle_deg"])
            at = [drift[ex[min(int(f * len(ex)), len(ex) - 1)]] if len(ex) else np.nan for f in (0.25, 0.5, 0.75)]
            print(f"{mode:<6} {volume_ml:g} ml seed {seed:>10d}: drift at 25/50/75 % of the execution "
                  f"{at[0]:5.1f} / {at[1]:5.1f} / {at[2]:5.1f} deg, dropped {m['dropped']!s:<5} "
                  f"poured {m['water_poured_ml']:4.1f} ml", flush=True)
    finally:
        scene.gripper_xml = original


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mode", nargs="+", choices=["rigid", "twist"], default=["rigid", "twist"])
    p.add_argument("--volume", type=float, default=45.0)
    p.add_argument("--trials", type=int, default=5)
    args = p.parse_args(argv)
    for mode in args.mode:
        run(mode, args.volume, args.trials)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
