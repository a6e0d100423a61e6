"""Framework-free reflex core (numpy + OpenCV only): proxies, controller, parameters, calibration."""

from tactilereflex_gym.reflex.params import ReflexParams

__all__ = ["ReflexParams"]
