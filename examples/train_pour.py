"""Train PPO (or SAC) on Pour-v0 with the TactileReflex safety layer on or off.

    python examples/train_pour.py --reflex on  --total-timesteps 200000 --out runs/pour_on
    python examples/train_pour.py --reflex off --total-timesteps 200000 --out runs/pour_off
    python examples/train_pour.py --compare runs/pour_on runs/pour_off --png runs/reflex_vs_none.png
    python examples/train_pour.py --evaluate runs/pour_on/checkpoints/ppo_100000_steps.zip \
        --stochastic --eval-reflex on --eval-episodes 40 --seed 300

Outputs (per run): final/ and best/ policy bundles (load with tactilereflex_gym.policies.SB3Policy), checkpoints/,
tb/ (tensorboard --logdir runs), eval/evaluations.npz, training_episodes.csv, summary.json.
See docs/learning.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from tactilereflex_gym.policies.evaluation import evaluate_policy
from tactilereflex_gym.policies.learning_report import compare_runs
from tactilereflex_gym.policies.rl_training import add_arguments, train


def main(argv: list[str] | None = None) -> int:
    p = add_arguments(argparse.ArgumentParser(description=__doc__.splitlines()[0]))
    p.add_argument("--compare", nargs="+", metavar="RUN", help="plot finished runs instead of training")
    p.add_argument("--png", default="runs/training_curves.png", help="output of --compare")
    p.add_argument("--evaluate", metavar="MODEL",
                   help="evaluate a saved bundle folder or checkpoint .zip (--eval-episodes, --seed) instead of training")
    p.add_argument("--stochastic", action="store_true",
                   help="with --evaluate: sample actions as in training (seeded per episode) instead of the mean")
    p.add_argument("--eval-reflex", choices=("on", "off"), default=None,
                   help="with --evaluate: override the model's reflex setting")
    args = p.parse_args(argv)
    if args.compare:
        table = compare_runs(args.compare, args.png)
        print(json.dumps(table, indent=2))
        print(f"curves: {args.png}")
        return 0
    if args.evaluate:
        return _evaluate(args)
    summary = train(args)
    print(json.dumps({k: summary[k] for k in ("total_timesteps", "wall_s", "steps_per_s", "training")}, indent=2))
    print(f"saved: {args.out}/final (SB3Policy bundle)")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from tactilereflex_gym.policies import SB3Policy

    try:
        policy = SB3Policy(args.evaluate, deterministic=not args.stochastic)
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    cfg = policy.config
    if args.eval_reflex is not None:
        cfg = dataclasses.replace(cfg, reflex=args.eval_reflex == "on")
    result = evaluate_policy(policy, cfg, n_episodes=args.eval_episodes, seed=args.seed)
    for row in result["episodes"]:
        print(json.dumps(row))
    summary = {k: result[k] for k in ("success_rate", "deformed", "dropped")}
    summary.update(model=args.evaluate, reflex=cfg.reflex, stochastic=args.stochastic, episodes=len(result["episodes"]))
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
