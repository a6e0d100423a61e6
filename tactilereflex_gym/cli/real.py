"""`tactilereflex real`: a grasp-and-hold session with the reflex on the real Piper, or `--dry-run`
on the simulated Piper (piper_sdk over python-can's virtual bus, synthetic tactile cameras)."""

from __future__ import annotations

import argparse
import logging

ERR_NEED_CONFIRM = (
    "refusing to move the real robot without --yes: check the workspace is clear, the e-stop is in reach and "
    "the object sits on its support between the fingers (docs/real_robot.md, 'First run with the reflex')"
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("real", help="real Piper session with the reflex (or --dry-run without hardware)",
                              description=__doc__)
    p.add_argument("--dry-run", action="store_true", help="simulated Piper on a virtual CAN bus, no hardware")
    p.add_argument("--params", default="soft",
                   help="reflex parameters: preset (soft/hard) or params.json from `tactilereflex calibrate`")
    p.add_argument("--duration", type=float, default=5.0, help="session length (s)")
    p.add_argument("--no-reflex", action="store_true", help="pass the scripted gripper command through unchanged")
    p.add_argument("--effort", type=float, default=1200.0, help="nominal grasp effort (counts)")
    p.add_argument("--lift-s", type=float, default=2.0, help="time of the lift (s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--can", default="can0", help="CAN interface (hardware)")
    p.add_argument("--left-camera", default="0", help="left tactile camera: index, /dev/videoN or video file")
    p.add_argument("--right-camera", default="1", help="right tactile camera")
    p.add_argument("--tactile-size", type=int, nargs=2, default=None, metavar=("H", "W"),
                   help="tactile frame size (default 480 640 on hardware, 120 160 in the dry run)")
    p.add_argument("--strict", action="store_true", help="raise on a watchdog fault instead of ending the episode")
    p.add_argument("--yes", action="store_true", help="confirm that the real robot may move")
    p.add_argument("-v", "--verbose", action="store_true", help="log connect/enable/home/watchdog events")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    if args.verbose:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    from tactilereflex_gym.apps.dry_run import run_dry_run, run_grasp_session

    if args.dry_run:
        size = tuple(args.tactile_size) if args.tactile_size else (120, 160)
        report = run_dry_run(duration_s=args.duration, params=args.params, reflex=not args.no_reflex,
                             seed=args.seed, tactile_size=size, lift_s=args.lift_s, e_nominal=args.effort,
                             env_kwargs={"strict": args.strict})
        return 0 if report.fault is None and (report.held or args.no_reflex) else 1
    if not args.yes:
        print(ERR_NEED_CONFIRM)
        return 2
    from tactilereflex_gym.envs.piper_env import PiperEnv
    from tactilereflex_gym.wrappers import TactileReflexWrapper

    size = tuple(args.tactile_size) if args.tactile_size else (480, 640)
    with PiperEnv(can_channel=args.can, can_bustype="socketcan", cameras=(args.left_camera, args.right_camera),
                  tactile_size=size, max_episode_s=args.duration, strict=args.strict) as env:
        wrapped = TactileReflexWrapper(env, params=args.params, enabled=not args.no_reflex)
        try:
            report = run_grasp_session(wrapped, lift_s=args.lift_s, e_nominal=args.effort, seed=args.seed)
        finally:
            wrapped.close()
    for line in report.lines():
        print(line)
    return 0 if report.fault is None else 1
