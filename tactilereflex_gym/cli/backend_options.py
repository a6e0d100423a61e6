"""The ``--backend / --address / --workers`` options shared by the trial runners' sub-commands."""

from __future__ import annotations

import argparse

from tactilereflex_gym.experiments.common import default_workers, where_text
from tactilereflex_gym.experiments.executor import BACKENDS

BACKEND_HELP = (
    "where trials run: 'process' (this machine, --workers processes) or 'ray' (Ray tasks: a local Ray "
    "instance, or the cluster at --address; needs the [scale] extra)"
)


def add_backend_args(p: argparse.ArgumentParser, what: str = "trial") -> None:
    p.add_argument("--workers", type=int, default=None,
                   help=f"parallel {what}s (process backend: processes, default {default_workers()}; "
                        "ray: at most this many in flight, default the cluster's CPUs)")
    p.add_argument("--backend", choices=BACKENDS, default="process", help=BACKEND_HELP)
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="Ray cluster to run on ('auto', 'HOST:6379', 'ray://HOST:10001'); "
                        "default with --backend ray: a local instance for this run")


RUN_ERRORS = (FileNotFoundError, ValueError, ImportError, RuntimeError)
"""What a runner reports as ``error:`` and exit 2: bad input, a missing file or extra (Ray), a
trial that failed (named with its seed)."""


def resolved_workers(args: argparse.Namespace) -> int | None:
    """``--workers``, or the backend's default (one per CPU here, at most 4; Ray: no cap)."""
    if args.workers is not None:
        return args.workers
    return default_workers() if args.backend == "process" else None


def describe(args: argparse.Namespace) -> str:
    """Where the trials ran, for the runners' last line ("2 worker(s)", "Ray (local instance)")."""
    return where_text(args.backend, resolved_workers(args), args.address)


def print_run(res, args: argparse.Namespace, width: int) -> None:
    """A finished runner's table, where and how long it ran, and its files (names ``width`` wide)."""
    print(res.files["table"].read_text())
    print(f"wall time: {res.wall_s:.1f} s ({describe(args)})")
    for name, path in res.files.items():
        print(f"{name:>{width}}: {path}")
