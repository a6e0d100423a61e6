"""Fingerprint of seeded rollouts: one hash of every tactile image and every privileged state value.

A speed change that claims "same physics, same images" must print the same hashes before and after:

    MUJOCO_GL=egl .venv/bin/python benchmarks/fingerprint_rollout.py [--steps 400]

Rollouts: the calibration protocol (scripted squeeze, liftoff, pushes) at 640x480 and 160x120, and
a pour with the reflex at 160x120 (tilt, pose drift, weight transfer).
"""

from __future__ import annotations

import argparse
import hashlib
from typing import Any

import gymnasium
import numpy as np

from tactilereflex_gym.envs.registration import register_envs
from tactilereflex_gym.experiments.phase1_calibration import ScriptedGrasp
from tactilereflex_gym.sim.tactile import TactileConfig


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
    from tactilereflex_gym.experiments.common import shipped_params_path
    from tactilereflex_gym.experiments.phase3_pour import demo_policy
    from tactilereflex_gym.policies.learning_env import LearningEnvConfig, make_deploy_env

    params = str(shipped_params_path("soft").with_name("calibrated_soft_160x120.json"))
    cfg = LearningEnvConfig(params=params, tactile_resolution=(120, 160), policy_tactile_size=(120, 160))
    env = make_deploy_env(cfg, volume_ml=90.0)
    policy, _ = demo_policy(env.unwrapped.demo_trajectory(), cfg.control_hz)
    return _rollout(env, policy, steps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400)
    args = ap.parse_args()
    register_envs()
    print(f"calibration 640x480 : {calibration((640, 480), args.steps)}")
    print(f"calibration 160x120 : {calibration((160, 120), args.steps)}")
    print(f"pour reflex 160x120 : {pour(args.steps)}")


if __name__ == "__main__":
    main()
