"""Gymnasium wrappers: the TactileReflex safety layer, the frozen-effort baseline, telemetry (CSV and Rerun)."""

from tactilereflex_gym.wrappers.frozen_effort import FrozenEffortWrapper
from tactilereflex_gym.wrappers.plotting import plot_reflex_timeseries
from tactilereflex_gym.wrappers.reflex_wrapper import TactileReflexWrapper
from tactilereflex_gym.wrappers.rerun_recorder import RerunRecorder
from tactilereflex_gym.wrappers.safety_cost import CostPenaltyWrapper
from tactilereflex_gym.wrappers.telemetry import TelemetryRecorder, read_telemetry

__all__ = [
    "CostPenaltyWrapper",
    "FrozenEffortWrapper",
    "RerunRecorder",
    "TactileReflexWrapper",
    "TelemetryRecorder",
    "plot_reflex_timeseries",
    "read_telemetry",
]
