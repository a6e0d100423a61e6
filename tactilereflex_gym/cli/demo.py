"""`tactilereflex demo`: the README's main job. The simulated pour at 45 and 90 ml with the
frozen-effort baseline and with the reflex (config D), on the shipped calibration; prints the
table and saves the figure, the videos and the per-trial CSV into a results folder."""

from __future__ import annotations

import argparse

from tactilereflex_gym.cli.backend_options import describe
from tactilereflex_gym.cli.pour import add_common_pour_args

DEMO_TRIALS = 3
"""Trials per volume and condition in the demo (kept small so it runs in minutes on 2 cores;
`tactilereflex pour --trials 5` is the paper's N)."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "demo",
        help="main job: simulated pour with and without the reflex (table, figure, video)",
        description=__doc__,
    )
    add_common_pour_args(p, trials=DEMO_TRIALS, out="results/demo")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from tactilereflex_gym.cli.pour import run as run_pour_cli

    print(f"TactileReflex demo: pour {args.volumes} ml, frozen effort vs reflex (config D), "
          f"{args.trials} trial(s) each, {describe(args)} -> {args.out}")
    return run_pour_cli(args)
