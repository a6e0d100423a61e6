"""Gymnasium environments: MuJoCo pouring / perturbation / calibration scenes and the real Piper."""

from tactilereflex_gym.envs.registration import ENV_IDS, register_envs

__all__ = ["ENV_IDS", "register_envs"]
