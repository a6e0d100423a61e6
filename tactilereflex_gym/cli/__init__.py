"""`tactilereflex` command line: one module per sub-command in this package.

Each sub-command module defines ``add_parser(subparsers)`` (registering its parser and setting
``func``); every name in :data:`SUBCOMMANDS` is a module here.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

SUBCOMMANDS = ("demo", "calibrate", "ablation", "pour", "fidelity", "stress", "sweep", "real", "doctor", "view")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tactilereflex", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in SUBCOMMANDS:
        importlib.import_module(f"tactilereflex_gym.cli.{name}").add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    # An application may pick the GL backend for the user: the runners render the scene camera
    # headless, and MuJoCo reads MUJOCO_GL when it is first imported.
    os.environ.setdefault("MUJOCO_GL", "egl")
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
