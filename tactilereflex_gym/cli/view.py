"""`tactilereflex view`: watch an episode live in MuJoCo's viewer, with the tactile images and the
reflex signals beside the scene; keyboard teleoperation (grasp intent only, the reflex owns the
force), pause, single step and reset."""

from __future__ import annotations

import argparse
import sys

from tactilereflex_gym.sim.cup import CUP_TYPES

VIEW_EPILOG = (
    "Keys: Space pause/run, '.' one step, Backspace reset; with --policy teleop: arrows x/y, "
    "Page Up/Down z, Insert/Delete roll, Home/End pitch, Enter close/open the grip. "
    "Without a display, record instead: tactilereflex pour --rerun runs/pour.rrd (docs/viewing.md)."
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    from tactilereflex_gym.apps.viewer_session import ENV_CHOICES

    p = subparsers.add_parser(
        "view",
        help="live viewer: MuJoCo scene + tactile images + reflex signals, teleop keys",
        description=__doc__,
        epilog=VIEW_EPILOG,
    )
    p.add_argument("--env", choices=ENV_CHOICES, default=ENV_CHOICES[0], help="simulated env")
    p.add_argument("--policy", default="demo", metavar="demo|teleop|PATH",
                   help="demo: replay the env's demonstration (Pour-v0) or hold still (GraspPerturb-v0); "
                        "teleop: keyboard; PATH: a trajectory .npz or an SB3 bundle")
    p.add_argument("--reflex", choices=("on", "off"), default="on",
                   help="off: the policy's gripper command is sent unchanged (proxies still shown)")
    p.add_argument("--cup", choices=CUP_TYPES, default="soft")
    p.add_argument("--volume", type=float, default=45.0, help="water volume (ml, Pour-v0)")
    p.add_argument("--params", default=None, help="calibrated params.json (default: the env's shipped calibration)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--effort", type=float, default=1200.0, help="nominal grasp effort of the teleop close intent")
    p.add_argument("--max-steps", type=int, default=None, help="stop stepping after N steps (window stays open)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    # MuJoCo's viewer opens its own GLFW window whatever MUJOCO_GL says (that only picks the
    # backend of offscreen renderers), so the command line's headless default can stay.
    from tactilereflex_gym.apps.viewer import NoDisplayError, run_viewer
    from tactilereflex_gym.apps.viewer_session import ViewerOptions

    opts = ViewerOptions(env_id=args.env, cup=args.cup, volume_ml=args.volume, policy=args.policy,
                         reflex=args.reflex == "on", seed=args.seed, params=args.params, effort=args.effort)
    try:
        return run_viewer(opts, max_steps=args.max_steps)
    except (NoDisplayError, FileNotFoundError, ValueError) as exc:
        print(f"tactilereflex view: error: {exc}", file=sys.stderr)
        return 2
