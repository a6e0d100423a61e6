"""`tactilereflex doctor`: bring-up checks of the Piper, its gripper, the tactile cameras and the calibration."""

from __future__ import annotations

import argparse
import sys

from tactilereflex_gym.apps.real_options import DRY_RUN_RESOLUTION, add_real_robot_arguments

DOCTOR_EPILOG = (
    "Exit status 0 when no check failed, 1 when one did. The gripper moves only with --move and a confirmation "
    "(--yes answers it). Order of a bring-up: docs/real_robot.md, Bring-up."
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "doctor",
        help="bring-up checks: CAN, arm, gripper, tactile cameras, calibration file (one line each)",
        description=__doc__,
        epilog=DOCTOR_EPILOG,
    )
    add_real_robot_arguments(p)
    p.add_argument("--params", default=None, metavar="FILE",
                   help="params.json from `tactilereflex calibrate --real` to check (and compare camera noise with)")
    p.add_argument("--move", action="store_true",
                   help="also move the gripper by 10 mm and back to check that it follows (asks first)")
    p.add_argument("--yes", action="store_true", help="answer the --move confirmation with yes")
    p.add_argument("--json", default=None, metavar="PATH", help="also write the report as JSON")
    p.add_argument("--can-window", type=float, default=1.0, help="seconds of CAN feedback to measure rates over")
    p.add_argument("--camera-window", type=float, default=2.0, help="seconds of frames to measure each camera over")
    p.set_defaults(func=run)
    return p


def _ask(prompt: str) -> bool:
    try:
        return input(prompt).strip().lower() in ("y", "yes")
    except EOFError:  # no terminal: never move
        return False


def run(args: argparse.Namespace) -> int:
    from tactilereflex_gym.apps.doctor import run_doctor, simulated_doctor_rig

    confirm = (lambda _prompt: True) if args.yes else _ask
    common = dict(params=args.params, move=args.move, confirm=confirm, can_window_s=args.can_window,
                  camera_window_s=args.camera_window)
    if args.dry_run:
        resolution = args.resolution or DRY_RUN_RESOLUTION
        if args.params is None:
            from tactilereflex_gym.apps.dry_run import dry_run_params_path

            common["params"] = dry_run_params_path()
        with simulated_doctor_rig(resolution) as rig:
            report = run_doctor(rig.channel, "virtual", rig.cameras, resolution, **common)
    else:
        resolution = args.resolution or (640, 480)
        report = run_doctor(args.can_channel, "socketcan", args.cameras, resolution, **common)
    if args.json:
        print(f"report: {report.write_json(args.json)}", file=sys.stderr)
    return 1 if report.failed else 0
