"""Framework-free reflex core (numpy + OpenCV only): proxies, controller, parameters, calibration."""

from tactilereflex_gym.reflex.calibration import (
    CalibrationRecording,
    CalibrationResult,
    NoiseFloor,
    calibrate_thresholds,
    estimate_noise_floor,
)
from tactilereflex_gym.reflex.controller import CHANNEL_SETS, ReflexCommand, ReflexController, ReflexState
from tactilereflex_gym.reflex.params import ReflexParams
from tactilereflex_gym.reflex.proxies import ProxyReading, SensorReading, TactileProxies
from tactilereflex_gym.reflex.report import write_calibration

__all__ = [
    "CHANNEL_SETS",
    "CalibrationRecording",
    "CalibrationResult",
    "NoiseFloor",
    "ProxyReading",
    "ReflexCommand",
    "ReflexController",
    "ReflexParams",
    "ReflexState",
    "SensorReading",
    "TactileProxies",
    "calibrate_thresholds",
    "estimate_noise_floor",
    "write_calibration",
]
