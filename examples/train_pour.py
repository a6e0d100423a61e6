"""Train PPO (or SAC) on Pour-v0 with the TactileReflex safety layer on or off.

    python examples/train_pour.py --reflex on  --total-timesteps 200000 --out runs/pour_on
    python examples/train_pour.py --reflex off --total-timesteps 200000 --out runs/pour_off
    python examples/train_pour.py --compare runs/pour_on runs/pour_off --png runs/reflex_vs_none.png

Outputs (per run): final/ and best/ policy bundles (load with policies.SB3Policy), checkpoints/,
tb/ (tensorboard --logdir runs), eval/evaluations.npz, training_episodes.csv, summary.json.
See docs/learning.md.
"""

from __future__ import annotations

import argparse
import json
import sys

from policies.learning_report import compare_runs
from policies.rl_training import add_arguments, train


def main(argv: list[str] | None = None) -> int:
    p = add_arguments(argparse.ArgumentParser(description=__doc__.splitlines()[0]))
    p.add_argument("--compare", nargs="+", metavar="RUN", help="plot finished runs instead of training")
    p.add_argument("--png", default="runs/training_curves.png", help="output of --compare")
    args = p.parse_args(argv)
    if args.compare:
        table = compare_runs(args.compare, args.png)
        print(json.dumps(table, indent=2))
        print(f"curves: {args.png}")
        return 0
    summary = train(args)
    print(json.dumps({k: summary[k] for k in ("total_timesteps", "wall_s", "steps_per_s", "training")}, indent=2))
    print(f"saved: {args.out}/final (SB3Policy bundle)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
