"""Record demonstrations under the reflex into a local Minari dataset (never downloaded).

    python examples/record_demos.py --out data/demos --dataset-id tactilereflex/pour-replay-v0 \
        --episodes 20 --demonstrator replay --speed-range 0.8 1.2

Demonstrators: ``replay`` (the env's shipped demo trajectory at a random speed, with a random
arm offset towards the target: TrajectoryPolicy) or ``scripted`` (ScriptedPourPolicy with a random
tilt profile). Tactile frames are stored downsampled (--tactile-size); the dataset's metadata
names the env, its kwargs and the reflex parameters. See docs/learning.md.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from policies.demos import record_demonstrations
from policies.demos_source import control_hz_of, demo_trajectory_of
from policies.learning_env import LearningEnvConfig
from policies.trajectory import JointTrajectory, TrajectoryPolicy


def replay_demonstrator(speed_range: tuple[float, float], offset_rad: float):
    """TrajectoryPolicy on the env's demo, randomised per episode (speed, base-joint offset)."""

    def make(env, rng: np.random.Generator):
        demo = demo_trajectory_of(env)
        q = demo.q.copy()
        q[:, 0] += rng.uniform(-offset_rad, offset_rad)  # pour towards a slightly different target
        varied = JointTrajectory(demo.t, q, demo.stroke, demo.effort, meta=demo.meta)
        hz = control_hz_of(env)
        return TrajectoryPolicy(varied, control_hz=hz, speed=float(rng.uniform(*speed_range)))

    return make


def scripted_demonstrator(tilt_range_deg: tuple[float, float]):
    from policies.scripted_pour import ScriptedPourPolicy, TiltProfile

    def make(env, rng: np.random.Generator):
        profile = TiltProfile(tilt_deg=float(rng.uniform(*tilt_range_deg)))
        return ScriptedPourPolicy(env, profile=profile)

    return make


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="local folder that holds the Minari datasets")
    p.add_argument("--dataset-id", default="tactilereflex/pour-replay-v0")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--demonstrator", choices=("replay", "scripted"), default="replay")
    p.add_argument("--speed-range", type=float, nargs=2, default=(0.8, 1.2))
    p.add_argument("--offset-rad", type=float, default=0.05, help="random base-joint offset of the replay")
    p.add_argument("--tilt-range-deg", type=float, nargs=2, default=(90.0, 120.0))
    p.add_argument("--env-id", default="TactileReflex/Pour-v0", help="gymnasium id, or 'stub'")
    p.add_argument("--env-kwargs", default="{}", help="JSON object of env kwargs (cup, volume_ml, ...)")
    p.add_argument("--params", default="soft", help="reflex parameters: preset or calibrated JSON path")
    p.add_argument("--reflex", choices=("on", "off"), default="on")
    p.add_argument("--obs", choices=("tactile", "lowdim"), default="tactile")
    p.add_argument("--tactile-size", type=int, nargs=2, default=(48, 64), metavar=("H", "W"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--overwrite", action="store_true")
    args = p.parse_args(argv)
    cfg = LearningEnvConfig(
        env_id=args.env_id,
        reflex=args.reflex == "on",
        params=args.params,
        obs_mode=args.obs,
        action_mode="absolute",
        policy_tactile_size=tuple(args.tactile_size),
        env_kwargs=json.loads(args.env_kwargs),
    )
    if args.demonstrator == "replay":
        make = replay_demonstrator(tuple(args.speed_range), args.offset_rad)
    else:
        make = scripted_demonstrator(tuple(args.tilt_range_deg))
    summary = record_demonstrations(
        args.out,
        args.dataset_id,
        cfg,
        make,
        n_episodes=args.episodes,
        seed=args.seed,
        overwrite=args.overwrite,
        algorithm_name=f"{args.demonstrator} demonstrator under TactileReflex (reflex={args.reflex})",
    )
    ok = sum(e["success"] for e in summary["episodes"])
    print(f"recorded {len(summary['episodes'])} episodes into {args.out}/{args.dataset_id}: "
          f"{ok} successful, {sum(e['deformed'] for e in summary['episodes'])} deformed, "
          f"{sum(e['dropped'] for e in summary['episodes'])} dropped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
