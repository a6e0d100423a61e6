"""Behaviour cloning (torch) from a local Minari dataset, evaluated in the env with the reflex.

    python examples/train_bc.py --data data/demos --dataset-id tactilereflex/pour-replay-v0 \
        --epochs 20 --out runs/bc --eval-episodes 10
    python examples/train_bc.py --evaluate runs/bc --eval-env-kwargs '{"volume_ml": 90}' --reflex off

Writes runs/bc/bc_model.pt + bc_spec.json (load with tactilereflex_gym.policies.bc.BCPolicy) and
runs/bc/bc_report.json (loss per epoch, evaluation success rate, deformations, drops).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from tactilereflex_gym.policies.bc import DEFAULT_FEATURES, FEATURES, BCPolicy, save_bc_bundle, train_bc
from tactilereflex_gym.policies.demos import dataset_summary, load_demonstrations
from tactilereflex_gym.policies.evaluation import evaluate_policy
from tactilereflex_gym.policies.learning_env import LearningEnvConfig


def _evaluate(policy: BCPolicy, cfg: LearningEnvConfig, args: argparse.Namespace, env_kwargs: dict) -> dict:
    """Evaluate with the reflex on or off (``--reflex``) on the recorded env, ``env_kwargs`` laid over."""
    eval_cfg = LearningEnvConfig.from_dict(
        dict(cfg.to_dict(), reflex=args.reflex == "on", env_kwargs=dict(cfg.env_kwargs, **env_kwargs))
    )
    res = evaluate_policy(policy, eval_cfg, n_episodes=max(args.eval_episodes, 1), seed=args.seed + 50_000)
    print(f"BC evaluation ({len(res['episodes'])} episodes, reflex {args.reflex}, env {eval_cfg.env_kwargs}): "
          f"success {res['success_rate']:.0%}, deformed {res['deformed']}, dropped {res['dropped']}")
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", help="local folder holding the Minari dataset (required unless --evaluate)")
    p.add_argument("--evaluate", metavar="BUNDLE", help="only evaluate a trained BC bundle folder")
    p.add_argument("--eval-env-kwargs", default="{}",
                   help="JSON env kwargs laid over the recorded ones for evaluation (volume_ml, cup, ...)")
    p.add_argument("--dataset-id", default="tactilereflex/pour-replay-v0")
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--only-successful", action="store_true", help="clone only the episodes that poured")
    p.add_argument("--arm", choices=("absolute", "offset"), default="absolute",
                   help="regress joint targets (absolute) or their offset from the measured joints")
    p.add_argument("--features", nargs="+", choices=FEATURES, default=list(DEFAULT_FEATURES),
                   help="what the network reads (default: joints and phase; see docs/learning.md on copycat)")
    p.add_argument("--reflex", choices=("on", "off"), default="on", help="reflex during evaluation")
    p.add_argument("--out", default="runs/bc")
    args = p.parse_args(argv)
    try:
        eval_kwargs = json.loads(args.eval_env_kwargs)
        if not isinstance(eval_kwargs, dict):
            raise ValueError("not an object")
    except ValueError as exc:
        p.error(f"--eval-env-kwargs must be a JSON object such as '{{\"volume_ml\": 90}}' ({exc})")
    if args.evaluate is None and args.data is None:
        p.error("--data is required (or --evaluate BUNDLE to evaluate a trained clone)")

    import torch

    torch.set_num_threads(1)
    if args.evaluate is not None:
        try:
            policy = BCPolicy(args.evaluate)
        except (FileNotFoundError, ValueError) as exc:
            print(f"train_bc: {exc}", file=sys.stderr)
            return 2
        _evaluate(policy, policy.config, args, eval_kwargs)
        return 0
    dataset = load_demonstrations(args.data, args.dataset_id)
    recorded = dataset_summary(dataset)
    cfg = LearningEnvConfig.from_dict(recorded["env_config"])
    t0 = time.perf_counter()
    try:
        net, codec, losses = train_bc(
            dataset, args.epochs, args.batch_size, args.lr, seed=args.seed, only_successful=args.only_successful,
            arm_mode=args.arm, features=tuple(args.features),
        )
    except ValueError as exc:  # empty dataset, features it does not observe, bad epochs
        print(f"train_bc: {exc}", file=sys.stderr)
        return 2
    train_s = time.perf_counter() - t0
    out = save_bc_bundle(args.out, net, codec, cfg, extra={"dataset_id": args.dataset_id})
    report = {
        "dataset_id": args.dataset_id,
        "steps": dataset.total_steps,
        "only_successful": args.only_successful,
        "features": list(args.features),
        "arm_noise": recorded.get("arm_noise"),
        "losses": losses,
        "train_s": train_s,
        "demonstrator_success_rate": recorded.get("success_rate"),
    }
    if args.eval_episodes > 0:
        report["eval"] = _evaluate(BCPolicy(out), cfg, args, eval_kwargs)
    Path(out, "bc_report.json").write_text(json.dumps(report, indent=2, default=float))
    print(f"loss {losses[0]:.4f} -> {losses[-1]:.4f} in {train_s:.1f} s; saved {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
