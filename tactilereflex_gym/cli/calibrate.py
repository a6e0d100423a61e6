"""`tactilereflex calibrate`: Phase 1 noise-statistics calibration (simulation, or the real robot with --real)."""

from __future__ import annotations

import argparse
import sys

from tactilereflex_gym.sim.cup import CUP_TYPES

ERR_RESOLUTION = "--resolution must look like 640x480 (width x height in pixels), got {value!r}"


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(ERR_RESOLUTION.format(value=text)) from None
    return w, h


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "calibrate",
        help="Phase 1: derive every reflex threshold from a static-hold-and-unload protocol",
        description=__doc__,
    )
    p.add_argument("--cup", choices=CUP_TYPES, default="soft")
    p.add_argument("--out", required=True, help="folder for params.json and the report")
    p.add_argument("--episodes", type=int, default=6, help="protocol trials (simulation; the paper ran 19 trials)")
    p.add_argument("--static-hold-s", type=float, default=20.0,
                   help="static hold per trial in seconds (6 x 20 s = the paper's 2 min)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first trial (trial i uses seed + i)")
    p.add_argument("--resolution", type=_resolution, default=(640, 480), help="tactile image WxH (simulation)")
    p.add_argument("--flow-backend", default=None, choices=("farneback_roi", "farneback_full", "dis"),
                   help="shear backend to calibrate for (default: the parameters' default)")
    p.add_argument("--no-progress", action="store_true")
    real = p.add_argument_group("real robot (--real)")
    real.add_argument("--real", action="store_true", help="run the protocol on the real Piper + MC-Tac sensors")
    real.add_argument("--can-channel", default="can0", help="SocketCAN channel of the Piper")
    real.add_argument("--cameras", nargs=2, type=str, default=None, metavar=("LEFT", "RIGHT"),
                      help="left and right tactile cameras: OpenCV indices, /dev/videoN paths or video files")
    from tactilereflex_gym.apps.real_calibration import add_real_calibration_args

    add_real_calibration_args(real)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    if args.real:
        from tactilereflex_gym.apps.real_calibration import run_real_calibration

        try:
            return int(run_real_calibration(args) or 0)
        except (RuntimeError, ConnectionError, ValueError) as exc:
            print(f"tactilereflex calibrate --real: error: {exc}", file=sys.stderr)
            return 2

    from tactilereflex_gym.experiments.phase1_calibration import run_sim_calibration
    from tactilereflex_gym.reflex import ReflexParams
    from tactilereflex_gym.sim.tactile import TactileConfig

    base = ReflexParams() if args.flow_backend is None else ReflexParams(flow_backend=args.flow_backend)
    try:
        result, paths = run_sim_calibration(
            cup=args.cup, out_dir=args.out, episodes=args.episodes, seed=args.seed,
            static_hold_s=args.static_hold_s, base=base, progress=not args.no_progress,
            tactile=TactileConfig(width=args.resolution[0], height=args.resolution[1]),
        )
    except (ValueError, RuntimeError) as exc:
        print(f"tactilereflex calibrate: error: {exc}", file=sys.stderr)
        return 2
    p = result.params
    print(f"theta_s={p.theta_s:.4f} theta_q={p.theta_q:.4f} theta_c={p.theta_c:.3f} px "
          f"f_lim={p.f_lim:.4g} f_stop={p.f_stop:.4g} tau={p.tau:g} n_min={p.n_min}")
    ho = result.heldout
    print(f"held-out theta_s: TPR {ho.tpr} over {ho.n_events} slips, FPR {ho.fpr} over {ho.n_frames} frames")
    for name, path in paths.items():
        print(f"{name:>15}: {path}")
    return 0
