"""Framework-free reflex core (numpy + OpenCV only): proxies, controller, grasp supervisor, parameters,
calibration."""

from tactilereflex_gym.reflex.calibration import (
    CalibrationRecording,
    CalibrationResult,
    NoiseFloor,
    calibrate_thresholds,
    estimate_noise_floor,
)
from tactilereflex_gym.reflex.controller import CHANNEL_SETS, ReflexCommand, ReflexController, ReflexState
from tactilereflex_gym.reflex.hold import FrozenHold, HoldStrategy, ReflexHold
from tactilereflex_gym.reflex.params import ReflexParams
from tactilereflex_gym.reflex.proxies import ProxyReading, SensorReading, TactileProxies
from tactilereflex_gym.reflex.report import write_calibration
from tactilereflex_gym.reflex.sensing import SensingError
from tactilereflex_gym.reflex.supervisor import GraspSupervisor, SupervisorState, SupervisorStep

__all__ = [
    "CHANNEL_SETS",
    "CalibrationRecording",
    "CalibrationResult",
    "FrozenHold",
    "GraspSupervisor",
    "HoldStrategy",
    "NoiseFloor",
    "ProxyReading",
    "ReflexCommand",
    "ReflexController",
    "ReflexHold",
    "ReflexParams",
    "ReflexState",
    "SensingError",
    "SensorReading",
    "SupervisorState",
    "SupervisorStep",
    "TactileProxies",
    "calibrate_thresholds",
    "estimate_noise_floor",
    "write_calibration",
]
