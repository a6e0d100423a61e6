"""`tactilereflex real`: a grasp-and-hold session with the reflex on the real Piper, or `--dry-run`
on the simulated Piper (piper_sdk over python-can's virtual bus, synthetic tactile cameras)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from tactilereflex_gym.apps.real_options import add_real_robot_arguments, config_from_args
from tactilereflex_gym.reflex.params import PRESETS, ReflexParams

ERR_NEED_CONFIRM = (
    "refusing to move the real robot without --yes: check the workspace is clear, the e-stop is in reach and "
    "the object sits on its support between the fingers (docs/real_robot.md, 'First run with the reflex')"
)
ERR_NEED_CALIBRATION = (
    "refusing to run on the real robot without a calibration: the reflex thresholds come from your sensors' own "
    "noise statistics. Run `tactilereflex calibrate --real --out DIR` and pass `--params DIR/params.json`, or opt "
    "into the paper's Table V thresholds (measured on other sensors at 640x480) with `--preset soft` or `--preset hard`"
)
ERR_PRESET_AS_FILE = (
    "--params {name!r}: --params takes a parameters file; to run on the paper's Table V thresholds, "
    "say so with `--preset {name}`"
)
WARN_PRESET = (
    "warning: running on the paper's Table V {name!r} thresholds, measured on other sensors; calibrate yours "
    "with `tactilereflex calibrate --real`"
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("real", help="real Piper session with the reflex (or --dry-run without hardware)",
                              description=__doc__)
    add_real_robot_arguments(p)
    which = p.add_mutually_exclusive_group()
    which.add_argument("--params", default=None, metavar="PATH",
                       help="params.json from `tactilereflex calibrate --real` (required on the robot; the dry run "
                            "defaults to its shipped calibration)")
    which.add_argument("--preset", choices=PRESETS, default=None,
                       help="run on the paper's Table V thresholds instead (measured on other sensors): an explicit opt-in")
    p.add_argument("--duration", type=float, default=5.0, help="session length (s)")
    p.add_argument("--no-reflex", action="store_true", help="pass the scripted gripper command through unchanged")
    p.add_argument("--effort", type=float, default=1200.0, help="nominal grasp effort (counts)")
    p.add_argument("--lift-s", type=float, default=2.0, help="time of the lift (s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--strict", action="store_true", help="raise on a watchdog fault instead of ending the episode")
    p.add_argument("--yes", action="store_true", help="confirm that the real robot may move")
    p.add_argument("-v", "--verbose", action="store_true", help="log connect/enable/home/watchdog events")
    p.set_defaults(func=run)
    return p


def reflex_params(args: argparse.Namespace) -> ReflexParams:
    """The session's reflex parameters: ``--params`` (a file), ``--preset`` (the paper's, said
    explicitly), or in the dry run its shipped calibration; on the robot nothing else."""
    from tactilereflex_gym.apps.dry_run import dry_run_params_path

    if args.preset is not None:
        if not args.dry_run:
            print(WARN_PRESET.format(name=args.preset), file=sys.stderr)
        return ReflexParams.preset(args.preset)
    if args.params is None:
        if args.dry_run:
            return ReflexParams.load(dry_run_params_path())
        raise ValueError(ERR_NEED_CALIBRATION)
    if args.params in PRESETS and not Path(args.params).is_file():
        raise ValueError(ERR_PRESET_AS_FILE.format(name=args.params))
    return ReflexParams.load(args.params)


def run(args: argparse.Namespace) -> int:
    if args.verbose:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    from tactilereflex_gym.apps.dry_run import run_dry_run, run_grasp_session

    try:
        params = reflex_params(args)
    except (ValueError, OSError) as exc:  # before anything talks to the robot
        print(f"tactilereflex real: error: {exc}", file=sys.stderr)
        return 2
    config = config_from_args(args, max_episode_s=args.duration, strict=args.strict)
    if args.dry_run:
        report = run_dry_run(config, duration_s=args.duration, params=params, reflex=not args.no_reflex,
                             seed=args.seed, lift_s=args.lift_s, e_nominal=args.effort)
        return 0 if report.fault is None and (report.held or args.no_reflex) else 1
    if not args.yes:
        print(ERR_NEED_CONFIRM)
        return 2
    from tactilereflex_gym.envs.piper_env import PiperEnv
    from tactilereflex_gym.wrappers import TactileReflexWrapper

    with PiperEnv(config) as env:
        wrapped = TactileReflexWrapper(env, params=params, enabled=not args.no_reflex)
        try:
            report = run_grasp_session(wrapped, lift_s=args.lift_s, e_nominal=args.effort, seed=args.seed)
        finally:
            wrapped.close()
    for line in report.lines():
        print(line)
    return 0 if report.fault is None else 1
