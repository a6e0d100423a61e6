"""The real-robot options, defined once for ``tactilereflex real`` and ``tactilereflex calibrate --real``.

:func:`add_real_robot_arguments` puts them on a parser; :func:`config_from_args` turns the parsed
options into the :class:`~tactilereflex_gym.envs.piper_env.PiperConfig` the env is built from.
"""

from __future__ import annotations

import argparse
from typing import Any

from tactilereflex_gym.envs.piper_config import PiperConfig

ERR_RESOLUTION = "--resolution must look like 640x480 (width x height in pixels), got {value!r}"

DRY_RUN_RESOLUTION = (160, 120)
"""Width x height of the dry run's synthetic tactile frames (its shipped calibration has this size)."""

_DEFAULT = PiperConfig()


def parse_resolution(text: str) -> tuple[int, int]:
    """``"640x480"`` -> ``(640, 480)`` (width, height); argparse type of ``--resolution``."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(ERR_RESOLUTION.format(value=text)) from None
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(ERR_RESOLUTION.format(value=text))
    return w, h


def add_real_robot_arguments(parser: argparse.ArgumentParser | Any) -> None:
    """``--dry-run``, ``--can-channel``, ``--cameras``, ``--resolution`` and ``--control-hz``."""
    h, w = _DEFAULT.tactile_size
    parser.add_argument("--dry-run", action="store_true",
                        help="simulated Piper on python-can's virtual bus with synthetic tactile cameras, no hardware")
    parser.add_argument("--can-channel", default=_DEFAULT.can_channel, help="SocketCAN channel of the Piper")
    parser.add_argument("--cameras", nargs=2, default=[str(c) for c in _DEFAULT.cameras], metavar=("LEFT", "RIGHT"),
                        help="left and right tactile cameras: OpenCV indices, /dev/videoN paths or video files")
    parser.add_argument("--resolution", type=parse_resolution, default=None, metavar="WxH",
                        help=f"tactile frame size (default {w}x{h}; "
                             f"{DRY_RUN_RESOLUTION[0]}x{DRY_RUN_RESOLUTION[1]} in the dry run)")
    parser.add_argument("--control-hz", type=float, default=_DEFAULT.control_hz, help="control rate (Hz)")


def config_from_args(args: argparse.Namespace, **changes: Any) -> PiperConfig:
    """The :class:`PiperConfig` the options of :func:`add_real_robot_arguments` describe, ``changes`` laid over."""
    if args.resolution is not None:
        w, h = args.resolution
    elif args.dry_run:
        w, h = DRY_RUN_RESOLUTION
    else:
        h, w = _DEFAULT.tactile_size
    return PiperConfig(can_channel=args.can_channel, cameras=tuple(args.cameras), tactile_size=(h, w),
                       control_hz=args.control_hz).replace(**changes)
