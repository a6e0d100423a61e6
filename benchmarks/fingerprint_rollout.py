"""Fingerprint of seeded rollouts: one hash of every tactile image and every privileged state value.

A speed change that claims "same physics, same images" must print the same hashes before and after:

    MUJOCO_GL=egl .venv/bin/python benchmarks/fingerprint_rollout.py [--steps 400] [--check | --write]

Rollouts: the calibration protocol (scripted squeeze, liftoff, pushes) at 640x480 and 160x120, and
a pour with the reflex at 160x120 on the shipped 160x120 calibration (tilt, pose drift, weight
transfer). The pour hash depends on that calibration, so a regeneration records it *after* the
calibrations are shipped.

``benchmarks/fingerprints.json`` records the hashes of the shipped tree with the MuJoCo / OpenCV
versions and the calibration they were made with; ``--check`` compares against it (exit 1 on a
difference, naming a version or calibration change as the likely cause), ``--write`` records the
current ones after a deliberate model change. tests/test_fingerprint.py runs the check.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from tactilereflex_gym.envs.registration import register_envs
from tactilereflex_gym.experiments.phase1_calibration import ScriptedGrasp
from tactilereflex_gym.sim.tactile import TactileConfig
from tactilereflex_gym.sim.versions import engine_versions


def _update(h: Any, obs: dict, info: dict) -> None:
    h.update(np.ascontiguousarray(obs["tactile"]).tobytes())
    for key in sorted(info):
        v = info[key]
        if isinstance(v, (bool, int, float, np.floating, np.integer)):
            h.update(np.float64(v).tobytes())
        elif isinstance(v, np.ndarray) and v.dtype.kind in "fiub":
            h.update(np.ascontiguousarray(v, np.float64).tobytes())


def _rollout(env: Any, act: Any, steps: int) -> str:
    """Hash of up to ``steps`` steps of ``env`` from seed 0 under ``act(obs, info)``; closes ``env``."""
    obs, info = env.reset(seed=0)
    h = hashlib.sha256()
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(act(obs, info))
        _update(h, obs, info)
        if term or trunc:
            break
    env.close()
    return h.hexdigest()[:16]


def calibration(size: tuple[int, int], steps: int) -> str:
    # a 4 s static hold, so that liftoff, pushes and press-releases fall inside the rollout
    env = gymnasium.make("TactileReflex/CalibrationProtocol-v0", static_hold_s=4.0,
                         tactile=TactileConfig(width=size[0], height=size[1]))
    grasp = ScriptedGrasp(effort=2500.0)
    return _rollout(env, lambda obs, info: grasp(env, None), steps)


def pour(steps: int) -> str:
    from tactilereflex_gym.experiments.phase3_pour import demo_policy
    from tactilereflex_gym.policies.learning_env import LearningEnvConfig, make_deploy_env

    params = str(_pour_params())
    cfg = LearningEnvConfig(params=params, tactile_resolution=(120, 160), policy_tactile_size=(120, 160))
    env = make_deploy_env(cfg, volume_ml=90.0)
    policy, _ = demo_policy(env.unwrapped.demo_trajectory(), cfg.control_hz)
    return _rollout(env, policy, steps)


RECORD = Path(__file__).with_name("fingerprints.json")
DEFAULT_STEPS = 400


def _pour_params() -> Path:
    from tactilereflex_gym.experiments.common import shipped_params_path

    return shipped_params_path("soft").with_name("calibrated_soft_160x120.json")


def provenance() -> dict[str, str]:
    """What the hashes depend on besides the code: engine versions and the pour's calibration file."""
    return {**engine_versions(), "pour_params_sha256": hashlib.sha256(_pour_params().read_bytes()).hexdigest()[:16]}


def fingerprints(steps: int = DEFAULT_STEPS) -> dict[str, str]:
    register_envs()
    return {"calibration 640x480": calibration((640, 480), steps),
            "calibration 160x120": calibration((160, 120), steps),
            "pour reflex 160x120": pour(steps)}


def compare(record: dict, current: dict[str, str], prov: dict[str, str]) -> list[str]:
    """Lines describing each difference from ``record`` (empty: identical)."""
    out = [f"{k}: {current.get(k)} (recorded {v})" for k, v in record["fingerprints"].items() if current.get(k) != v]
    if out:
        out += [f"  {k} is {prov[k]}, the record's is {record[k]}" for k in ("mujoco", "opencv", "pour_params_sha256")
                if record.get(k) != prov[k]]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=DEFAULT_STEPS)
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--check", action="store_true", help=f"compare with {RECORD.name}; exit 1 on a difference")
    mode.add_argument("--write", action="store_true", help=f"record the current hashes in {RECORD.name}")
    args = ap.parse_args()
    record = json.loads(RECORD.read_text()) if args.check else None
    if record is not None and record["steps"] != args.steps:  # before the rollouts, not after them
        sys.exit(f"{RECORD.name} was recorded with --steps {record['steps']}, not {args.steps}")
    current = fingerprints(args.steps)
    prov = provenance()
    for k, v in current.items():
        print(f"{k:20s}: {v}")
    print(f"(mujoco {prov['mujoco']}, opencv {prov['opencv']}, pour calibration {prov['pour_params_sha256']})")
    if args.write:
        RECORD.write_text(json.dumps({**prov, "steps": args.steps, "fingerprints": current}, indent=2) + "\n")
        print(f"recorded in {RECORD}")
    elif record is not None:
        diff = compare(record, current, prov)
        print("\n".join(["differs from the record:", *diff]) if diff else f"identical to {RECORD.name}")
        sys.exit(1 if diff else 0)


if __name__ == "__main__":
    main()
