"""Regenerate every shipped calibration, fingerprint, table, figure and clip, in the order they depend on.

A change to the simulator or the sensor model moves all of them. The order matters: the pour
fingerprint and every experiment read the shipped 160x120 / 640x480 calibrations, so those come
first; the learned policies of the stress suite are retrained on the new simulator before it runs.

    make regenerate                                  # everything (about 45 min on an idle 2-core machine)
    .venv/bin/python tools/regenerate.py --list      # the stages (--dry-run prints their commands)
    .venv/bin/python tools/regenerate.py --only fidelity stress
    .venv/bin/python tools/regenerate.py --from pour --dry-run

Each stage deletes its own output folders under results/ and runs/ first (a resumable sweep would
otherwise skip runs made on the old simulator), then copies what the docs show into docs/ and
tactilereflex_gym/data/. Nothing here decides a number: every stage is the documented command of
its docs page (docs/calibration.md, docs/experiments.md, docs/learning.md).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
CLI = [PY, "-m", "tactilereflex_gym.cli"]
P160 = "tactilereflex_gym/data/calibrated_soft_160x120.json"
LEARN = ["--obs", "lowdim", "--params", P160, "--tactile-resolution", "120", "160", "--n-envs", "1", "--vec", "dummy"]
DEMO_ID = "tactilereflex/pour-replay160-dart-v0"
STILL_FRAME = 70
"""Frame of the 45 ml clips shown as the README's stills (the cup mid-pour)."""

ERR_STAGE = "unknown stage {name!r}: choose from {names}"


@dataclass
class Stage:
    name: str
    what: str
    commands: list[list[str]]
    clean: list[str] = field(default_factory=list)
    """Folders (relative to the repository) removed before the commands run."""
    after: Callable[[], None] | None = None
    """Copies into docs/ and tactilereflex_gym/data/ once the commands succeeded."""


def _copy(pairs: list[tuple[str, str]]) -> Callable[[], None]:
    def run() -> None:
        for src, dst in pairs:
            (ROOT / dst).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(ROOT / src, ROOT / dst)
            print(f"  copied {src} -> {dst}")
    return run


def _clips() -> None:
    import cv2

    _copy([(f"results/pour_clip/video_45ml_{c}.mp4", f"docs/results/pour_45ml_{c}.mp4") for c in ("frozen", "reflex")])()
    for c in ("frozen", "reflex"):
        cap = cv2.VideoCapture(str(ROOT / f"docs/results/pour_45ml_{c}.mp4"))
        cap.set(cv2.CAP_PROP_POS_FRAMES, STILL_FRAME)
        ok, frame = cap.read()
        cap.release()
        if not ok:
            raise RuntimeError(f"the 45 ml {c} clip has no frame {STILL_FRAME}")
        cv2.imwrite(str(ROOT / f"docs/results/pour_frame_{c}_45ml.png"), frame)
        print(f"  still: docs/results/pour_frame_{c}_45ml.png (frame {STILL_FRAME})")


def _calibrate(cup: str, out: str, data: str, *extra: str) -> tuple[list[str], tuple[str, str]]:
    return [*CLI, "calibrate", "--cup", cup, "--out", out, "--workers", "2", *extra], (f"{out}/params.json", data)


CAL = [
    _calibrate("soft", "docs/calibration/soft", "tactilereflex_gym/data/calibrated_soft.json"),
    _calibrate("hard", "docs/calibration/hard", "tactilereflex_gym/data/calibrated_hard.json"),
    _calibrate("soft", "docs/calibration/soft_160x120", P160, "--resolution", "160x120"),
]

STAGES = [
    Stage("calibrate", "shipped calibrations: soft and hard at 640x480, soft at 160x120 (docs/calibration.md)",
          [c for c, _ in CAL], after=_copy([p for _, p in CAL])),
    Stage("fingerprint", "fingerprint record (after the calibrations: the pour reads the shipped 160x120 one) "
          "and the golden tactile images",
          [[PY, "benchmarks/fingerprint_rollout.py", "--write"], [PY, "tests/test_tactile_golden.py"]]),
    Stage("pour", "Phase 3 at N = 5", [[*CLI, "pour", "--trials", "5", "--out", "results/pour_n5"]],
          clean=["results/pour_n5"], after=_copy([("results/pour_n5/table.md", "docs/results/pour_table.md"),
                                                   ("results/pour_n5/pour_timeseries.png",
                                                    "docs/results/pour_timeseries.png")])),
    Stage("ablation", "Phase 2 at N = 5 and N = 20",
          [[*CLI, "ablation", "--trials", "5", "--out", "results/ablation_n5"],
           [*CLI, "ablation", "--trials", "20", "--no-video", "--out", "results/ablation_n20"]],
          clean=["results/ablation_n5", "results/ablation_n20"],
          after=_copy([("results/ablation_n5/table.md", "docs/results/ablation_table.md"),
                       ("results/ablation_n5/ablation_timeseries.png", "docs/results/ablation_timeseries.png"),
                       ("results/ablation_n20/table.md", "docs/results/ablation_table_n20.md")])),
    Stage("clips", "the README's 45 ml clips and stills",
          [[*CLI, "pour", "--volumes", "45", "--trials", "1", "--out", "results/pour_clip"]],
          clean=["results/pour_clip"], after=_clips),
    Stage("fidelity", "the fidelity scorecard (fresh calibrations of its own)",
          [[*CLI, "fidelity", "--trials", "5", "--workers", "2", "--out", "results/fidelity"]],
          clean=["results/fidelity"],
          after=_copy([(f"results/fidelity/scorecard.{e}", f"docs/results/fidelity_scorecard.{e}")
                       for e in ("md", "csv", "png")])),
    Stage("policies", "the stress suite's PPO and BC policies (docs/experiments.md, 'Stress suite')",
          [[PY, "examples/train_pour.py", "--reflex", "on", *LEARN, "--total-timesteps", "3072", "--seed", "0",
            "--log-std-init", "-1.5", "--eval-freq", "100000", "--checkpoint-freq", "100000", "--no-progress",
            "--no-tensorboard", "--out", "runs/stress_ppo_explore"],
           [PY, "examples/record_demos.py", "--out", "data/demos", "--dataset-id", DEMO_ID, "--episodes", "30",
            "--demonstrator", "replay", "--params", P160, "--tactile-resolution", "120", "160", "--obs", "lowdim",
            "--volume-range", "30", "60", "--target-angle-deg", "5", "--speed-range", "1.0", "1.0",
            "--arm-noise-rad", "0.025", "--seed", "0", "--overwrite"],
           [PY, "examples/train_bc.py", "--data", "data/demos", "--dataset-id", DEMO_ID, "--epochs", "60",
            "--only-successful", "--eval-episodes", "2", "--seed", "0", "--out", "runs/stress_bc"]],
          clean=["runs/stress_ppo_explore", "runs/stress_bc"]),
    Stage("stress", "the stress suite, D vs R (docs/robust.md)",
          [[*CLI, "stress", "--trials", "10", "--ppo", "runs/stress_ppo_explore/final", "--bc", "runs/stress_bc",
            "--params", P160, "--out", "results/stress", "--workers", "2"]],
          clean=["results/stress"], after=_copy([("results/stress/table.md", "docs/stress/table.md"),
                                                  ("results/stress/stress_summary.png",
                                                   "docs/stress/stress_summary.png")])),
    Stage("sweep", "the multi-seed learning sweep, PPO and SAC x reflex on/off (docs/learning.md)",
          [[*CLI, "sweep", "--out", "runs/sweep", "--seeds", "5", "--algos", "ppo", "--timesteps", "10000",
            "--backend", "ray", "--workers", "2", "--", *LEARN, "--eval-episodes", "5", "--eval-freq", "10000"],
           [*CLI, "sweep", "--out", "runs/sweep", "--seeds", "5", "--algos", "sac", "--timesteps", "2000",
            "--backend", "ray", "--workers", "2", "--", *LEARN, "--eval-episodes", "5", "--eval-freq", "2000"]],
          clean=["runs/sweep"], after=_copy([("runs/sweep/table.md", "docs/results/sweep/table.md"),
                                              ("runs/sweep/results.csv", "docs/results/sweep/results.csv"),
                                              ("runs/sweep/curves.png",
                                               "docs/results/sweep/learning_sweep_curves.png")])),
]


def select(only: list[str] | None, start: str | None) -> list[Stage]:
    names = [s.name for s in STAGES]
    for name in [*(only or []), *([start] if start else [])]:
        if name not in names:
            raise SystemExit(ERR_STAGE.format(name=name, names=", ".join(names)))
    stages = STAGES[names.index(start):] if start else STAGES
    return [s for s in stages if not only or s.name in only]


def run(stage: Stage, dry_run: bool) -> float:
    print(f"== {stage.name}: {stage.what}", flush=True)
    t0 = time.perf_counter()
    for folder in stage.clean:
        print(f"  rm -rf {folder}")
        if not dry_run:
            shutil.rmtree(ROOT / folder, ignore_errors=True)
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    for cmd in stage.commands:
        print("  $ " + " ".join(cmd), flush=True)
        if not dry_run:
            subprocess.run(cmd, cwd=ROOT, env=env, check=True)
    if stage.after is not None and not dry_run:
        stage.after()
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", nargs="+", metavar="STAGE", help="run these stages only")
    p.add_argument("--from", dest="start", metavar="STAGE", help="start at this stage")
    p.add_argument("--list", action="store_true", help="print the stages and exit")
    p.add_argument("--dry-run", action="store_true", help="print what would run")
    args = p.parse_args(argv)
    if args.list:
        for s in STAGES:
            print(f"{s.name:12s} {s.what}")
        return 0
    times = [(s.name, run(s, args.dry_run)) for s in select(args.only, args.start)]
    if not args.dry_run:
        print("\n".join(f"{n:12s} {t / 60:5.1f} min" for n, t in times))
        print("next: `benchmarks/fingerprint_rollout.py --check`, then update the figures quoted in README.md "
              "and docs/ from the new tables (git diff docs/ shows what moved)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
