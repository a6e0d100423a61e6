"""Gymnasium wrappers: the TactileReflex safety layer, the frozen-effort baseline, telemetry."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from wrappers.frozen_effort import FrozenEffortWrapper  # noqa: E402
from wrappers.plotting import plot_reflex_timeseries  # noqa: E402
from wrappers.reflex_wrapper import TactileReflexWrapper  # noqa: E402
from wrappers.telemetry import TelemetryRecorder, read_telemetry  # noqa: E402

__all__ = [
    "FrozenEffortWrapper",
    "TactileReflexWrapper",
    "TelemetryRecorder",
    "plot_reflex_timeseries",
    "read_telemetry",
]
