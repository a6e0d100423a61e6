"""Gymnasium ids of the package (registered lazily: the entry points import on first make)."""

from __future__ import annotations

import gymnasium

ENV_IDS = {
    "TactileReflex/Pour-v0": "tactilereflex_gym.envs.pour_env:PourEnv",
    "TactileReflex/GraspPerturb-v0": "tactilereflex_gym.envs.grasp_perturb_env:GraspPerturbEnv",
    "TactileReflex/CalibrationProtocol-v0": "tactilereflex_gym.envs.calibration_env:CalibrationProtocolEnv",
    "TactileReflex/PiperReal-v0": "tactilereflex_gym.envs.piper_env:PiperEnv",
}

# Episode lengths are owned by the envs (they terminate/truncate on their own timelines).


def register_envs() -> None:
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)
