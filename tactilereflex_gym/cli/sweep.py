"""`tactilereflex sweep`: multi-seed learning sweep, K seeds x {reflex on, off} x {PPO, SAC} (and BC),
with IQM and bootstrap 95 % intervals over seeds; restartable (finished runs are skipped).

Arguments after `--` go to every run's trainer (examples/train_pour.py's options), replacing the
default set-up (low-dimensional observation, 160x120 frames, one env per run)."""

from __future__ import annotations

import argparse
import sys

from tactilereflex_gym.cli.backend_options import add_backend_args, describe, resolved_workers


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "sweep",
        help="multi-seed learning sweep (reflex on/off x PPO/SAC/BC) with IQM and 95 %% intervals",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", default="runs/sweep", help="sweep folder: one subfolder per run, results.csv, table.md")
    p.add_argument("--seeds", type=int, default=5, help="seeds per arm (K)")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--algos", nargs="+", default=["ppo", "sac"], choices=["ppo", "sac", "bc"])
    p.add_argument("--timesteps", type=int, default=20_000, help="env steps per RL run (the budget)")
    p.add_argument("--bc-data", default=None, help="Minari dataset folder for --algos bc (examples/record_demos.py)")
    p.add_argument("--bc-dataset-id", default="tactilereflex/pour-replay-v0")
    p.add_argument("--bc-epochs", type=int, default=20)
    p.add_argument("--bc-eval-episodes", type=int, default=10)
    p.add_argument("--aggregate-only", action="store_true", help="only (re)write results.csv, table.md, curves.png")
    add_backend_args(p, what="run")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("train_args", nargs=argparse.REMAINDER,
                   help="-- then trainer options for every run (default: the README's set-up)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from tactilereflex_gym.experiments import learning_sweep as ls

    train_args = [a for a in args.train_args if a != "--"] or list(ls.DEFAULT_TRAIN_ARGS)
    bc = {"data": args.bc_data, "dataset_id": args.bc_dataset_id, "epochs": args.bc_epochs,
          "eval_episodes": args.bc_eval_episodes}
    try:
        if not args.aggregate_only:
            runs = ls.plan(args.out, args.seeds, args.algos, args.timesteps, train_args, bc=bc,
                           first_seed=args.first_seed)
            done = sum(ls.is_finished(r) for r in runs)
            print(f"sweep: {len(runs)} runs ({done} finished, skipped) on {describe(args)} -> {args.out}")
            failed = ls.run_sweep(runs, backend=args.backend, workers=resolved_workers(args), address=args.address,
                                  progress=not args.no_progress)
            for line in failed:
                print(line, file=sys.stderr)
        files = ls.aggregate(args.out)
    except (ValueError, RuntimeError, FileNotFoundError) as exc:
        print(f"tactilereflex sweep: error: {exc}", file=sys.stderr)
        return 2
    print(files["table"].read_text())
    for name, path in files.items():
        print(f"{name:>8}: {path}")
    return 1 if not args.aggregate_only and failed else 0
