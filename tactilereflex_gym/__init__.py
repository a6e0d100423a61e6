"""TactileReflex-Gym: tactile reflex control of fragile objects, in simulation and on the AgileX Piper."""

from tactilereflex_gym.envs.registration import register_envs

__version__ = "0.1.0"

register_envs()
