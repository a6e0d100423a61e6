"""How close the simulated pour's grip comes to sliding: the friction use of each pad's contact.

    MUJOCO_GL=egl .venv/bin/python benchmarks/pour_friction_margin.py [--trials 5] [--volumes 45 90]

Replays Phase 3's pour (``tactilereflex pour``: the shipped demonstration, the shipped 640x480 soft
calibration, seeds 0..trials-1, frozen effort and the reflex) and reads, on every execution frame,
the tactile model's friction use of both pads (``TactileSensorModel.friction_use``: the soft-finger
limit surface's load ratio |(F_t / (mu F_n), T / (mu F_n r_t))|, 1 = sliding). It prints, per
volume and condition, the median and P90 of the more loaded pad's friction use, the fraction of
frames above 0.9 and at the limit, and the fraction of frames the reflex counts as slip
(S_y >= theta_s). This is the measurement behind the scorecard's diagnosis of the reflex pour's
slip and effort rows (docs/simulator.md, Limitations): a grip far from its limit neither slips
nor makes the reflex raise the effort again.
"""

from __future__ import annotations

import argparse
import math
import os

import numpy as np

from tactilereflex_gym.experiments.episode import STATE_CODES, flatten
from tactilereflex_gym.experiments.phase3_pour import ENV_ID, HOLD_S, demo_policy, execution_mask
from tactilereflex_gym.experiments.trial import make_env, sim_env_kwargs, wrap_env
from tactilereflex_gym.reflex.params import ReflexParams

DEFAULT_PARAMS = "tactilereflex_gym/data/calibrated_soft.json"


def friction_use(volume_ml: float, condition: str, seed: int, params: ReflexParams) -> tuple[np.ndarray, np.ndarray]:
    """Per execution frame (``phase3_pour.execution_mask``) with both pads in contact: the larger
    friction use of the two pads, and the larger raw S_y."""
    env = wrap_env(make_env(ENV_ID, cup="soft", volume_ml=volume_ml, **sim_env_kwargs(params, {})),
                   condition, params, hold_s=HOLD_S)
    sensor = env.unwrapped.sensor
    _, info = env.reset(seed=seed)
    policy, n_steps = demo_policy(env.unwrapped.demo_trajectory(), env.unwrapped.control_hz)
    rows = []   # (t, state code, both pads in contact, friction use, S_y)
    obs = None
    for _ in range(n_steps):
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        flat = flatten(info.get("reflex", {}))
        rows.append((info["time"], STATE_CODES.get(flat.get("state"), -1), all(info["pad_contact"]),
                     max(sensor.friction_use),
                     max(flat.get("proxies_sy_raw_l", math.nan), flat.get("proxies_sy_raw_r", math.nan))))
        if terminated or truncated:
            break
    env.close()
    t, state, both, use, sy = (np.asarray(col) for col in zip(*rows, strict=True))
    keep = execution_mask({"t": t, "state": state}, HOLD_S) & both.astype(bool)
    return use[keep], sy[keep]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=5)
    p.add_argument("--volumes", type=float, nargs="+", default=[45.0, 90.0])
    p.add_argument("--params", default=DEFAULT_PARAMS)
    args = p.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    params = ReflexParams.load(args.params)
    print(f"{'volume':>7} {'condition':<9} {'frames':>6} {'median':>7} {'P90':>6} {'>0.9':>6} {'>=0.99':>7} {'S_y>=theta_s':>13}")
    for volume in args.volumes:
        for condition in ("frozen", "reflex"):
            runs = [friction_use(volume, condition, seed, params) for seed in range(args.trials)]
            use = np.concatenate([u for u, _ in runs])
            sy = np.concatenate([s for _, s in runs])
            if not use.size:
                print(f"{volume:>5g}ml {condition:<9} no execution frame with both pads in contact")
                continue
            print(f"{volume:>5g}ml {condition:<9} {use.size:>6d} {np.median(use):>7.2f} {np.percentile(use, 90):>6.2f} "
                  f"{np.mean(use > 0.9):>6.0%} {np.mean(use >= 0.99):>7.0%} {np.mean(sy >= params.theta_s):>13.0%}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
