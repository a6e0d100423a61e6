"""Probe: the physics crest as a bed of sprung strips (a Winkler foundation) instead of one rigid box.

    MUJOCO_GL=egl .venv/bin/python benchmarks/crest_bed_probe.py [--bed rigid|flat|crowned] [--what tilted pours calib]

docs/simulator.md (Limitations, crest) names a distributed gel contact as the open item. This probe
builds one without changing the package: each pad's collision box becomes N horizontal strips
(24 mm wide, as the gel), each on a slide joint along the pad normal with a spring and a 10 ms
damper, so a slanted wall presses every strip instead of one edge.

    rigid    the shipped model (one 4 mm crest box)
    flat     4 strips of 1 mm over the 4 mm crest, 2 N/mm each (the gel's tangent stiffness at
             2.5 N, 8 N/mm, over four strips)
    crowned  9 strips of 2 mm over the whole 18 mm gel, each set back by the crown's sag at its
             centre, 1 N/mm each (a static hold at 2.5 N presses about 7 of them: the contact the
             tactile image shows)

What it runs (160x120, the shipped 160x120 soft calibration, trial seeds of base seed 0): ``tilted``
(the stress suite's wrist-rolled grasp under D, 10 trials), ``pours`` (frozen 45 / 90 ml and the
reflex D at 45 / 90 ml, 5 each), ``calib`` (the Phase 1 protocol and calibration, soft cup). Strips
are not in the tactile model: the images still come from the ray-cast crowned gel and the summed
strip loads. Everything runs in this process (the probe patches the model builder here, so
spawned workers would not see it): about 3 min per bed for all three.
"""

from __future__ import annotations

import argparse
import math
import tempfile

import numpy as np

BEDS = {"flat": (4, 2000.0, None), "crowned": (9, 1000.0, 0.009)}
"""Strips, spring (N/m per strip), half-height covered (m; None: the 4 mm crest)."""
LAG_S = 0.01
ARMATURE = 0.02      # kg on each strip's joint: keeps the explicit spring stable at the 2 ms step
PARAMS = "tactilereflex_gym/data/calibrated_soft_160x120.json"


def install(bed: str) -> None:
    """Patch the model builder, the world's pad index and the tactile loads for strip pads."""
    import mujoco

    from tactilereflex_gym.sim import conventions as cv
    from tactilereflex_gym.sim import scene, tactile_contact, world

    n, k, span = BEDS[bed]
    h = span or cv.GEL_FLAT_HALF_LEN
    original_xml = scene.gripper_xml

    def gripper_xml() -> str:
        s = original_xml()
        for side, sgn in (("left", 1), ("right", -1)):
            start = s.index(f'<geom name="pad_{side}"')
            end = s.index("/>", start) + 2
            geom = (s[start:end].replace(f'pos="0 {sgn * scene.PAD_THICK / 2} 0"', 'pos="0 0 0"')
                    .replace(f'size="{cv.GEL_FLAT_HALF_LEN} ', f'size="{h / n:.6g} ')
                    .replace(f'mass="{scene.PAD_MASS}"', f'mass="{scene.PAD_MASS / n:.6g}"'))
            bodies = []
            for i in range(n):
                x = -h + (i + 0.5) * 2 * h / n
                off = min(max(abs(x) - cv.GEL_FLAT_HALF_LEN, 0.0), cv.GEL_CROWN_RADIUS)
                sag = cv.GEL_CROWN_RADIUS - math.sqrt(cv.GEL_CROWN_RADIUS**2 - off**2)
                name = f"pad_{side}" if i == 0 else f"pad_{side}_s{i}"
                bodies.append(
                    f'<body name="strip_{side}_{i}" pos="{x:.6g} {sgn * (scene.PAD_THICK / 2 + sag):.6g} 0" gravcomp="1">'
                    f'<joint name="strip_{side}_{i}" type="slide" axis="0 {sgn} 0" stiffness="{k}" '
                    f'damping="{k * LAG_S}" armature="{ARMATURE}"/>'
                    + geom.replace(f'name="pad_{side}"', f'name="{name}"') + "</body>")
            s = s[:start] + "".join(bodies) + s[end:]
        return s

    def strips(model) -> list[np.ndarray]:
        return [np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"pad_{side}" if i == 0 else f"pad_{side}_s{i}")
                          for i in range(n)]) for side in ("left", "right")]

    world_init, probe_init, loads = world.SimWorld.__init__, tactile_contact.PadContactProbe.__init__, \
        tactile_contact.PadContactProbe._loads

    def new_world_init(self, *a, **kw):
        world_init(self, *a, **kw)
        for side, ids in enumerate(strips(self.model)):
            self._pad_index.update({int(g): side for g in ids})

    def new_probe_init(self, model, *a, **kw):
        probe_init(self, model, *a, **kw)
        self._strips = strips(model)

    def new_loads(self, data, side, pos, rot):
        # the loads of one pad geom: count every strip as the first (restored afterwards)
        g = data.contact.geom[:data.ncon]
        saved = g.copy()
        g[np.isin(g, self._strips[side][1:])] = self._strips[side][0]
        try:
            return loads(self, data, side, pos, rot)
        finally:
            g[:] = saved

    scene.gripper_xml = gripper_xml
    world.SimWorld.__init__ = new_world_init
    tactile_contact.PadContactProbe.__init__ = new_probe_init
    tactile_contact.PadContactProbe._loads = new_loads


def run(bed: str, what: list[str]) -> None:
    from tactilereflex_gym.experiments.common import TrialSpec, trial_seeds
    from tactilereflex_gym.experiments.phase3_pour import run_pour_trial
    from tactilereflex_gym.experiments.stress import run_stress_trial

    if "tilted" in what:
        m = [run_stress_trial(TrialSpec("stress", "tilted", "soft", i, s, PARAMS, 45.0, options={"controller": "D"})).metrics
             for i, s in enumerate(trial_seeds(0, 10))]
        print(f"{bed:<8} tilted D: success {sum(x['success'] for x in m)}/10, dropped {sum(x['dropped'] for x in m)}, "
              f"max drift {np.round([x['drift_max_deg'] for x in m], 0).tolist()} deg", flush=True)
    if "pours" in what:
        for cond, vol in (("frozen", 45), ("frozen", 90), ("D", 45), ("D", 90)):
            m = [run_pour_trial(TrialSpec("pour", cond, "soft", 0, s, PARAMS, float(vol))).metrics for s in trial_seeds(0, 5)]
            print(f"{bed:<8} {cond} {vol} ml: success {sum(x['success'] for x in m)}/5, dropped {sum(x['dropped'] for x in m)}, "
                  f"slip {np.mean([x['slip_pct'] for x in m]):.1f} % of frames, max drift "
                  f"{np.round([x['drift_max_deg'] for x in m], 0).tolist()} deg", flush=True)
    if "calib" in what:
        from tactilereflex_gym.experiments.fidelity import CalibrationJob, calibrate_cup
        from tactilereflex_gym.experiments.fidelity_stats import measure_calibration
        from tactilereflex_gym.sim.tactile import TactileConfig

        # in this process (workers=1): spawned workers would build the unpatched model
        with tempfile.TemporaryDirectory() as out:
            meas = measure_calibration(calibrate_cup(CalibrationJob(
                "soft", out, 6, 0, 20.0, False, workers=1, tactile=TactileConfig(width=160, height=120))))
        for key in ("thresholds/theta_s/soft", "cross/liftoff_peak/soft", "separation/push_n/soft"):
            print(f"{bed:<8} {key}: {meas[key].value:.3g} ({meas[key].detail})", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bed", choices=["rigid", *BEDS], default="crowned",
                   help="one bed per process: the patches stay installed")
    p.add_argument("--what", nargs="+", choices=["tilted", "pours", "calib"], default=["tilted", "pours", "calib"])
    args = p.parse_args(argv)
    if args.bed != "rigid":
        install(args.bed)
    run(args.bed, args.what)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
