"""The MuJoCo and OpenCV versions the shipped results were made with, and a warning on any other.

The same seed rolls a different world on another MuJoCo release (4.0.1, 4.1.0 and 4.2.0 each give
other fingerprints, calibrations and tables), and OpenCV 4.14 computes a different Farneback flow
than 5.0-5.1. pyproject.toml pins both; an environment that installs around the pins (``--no-deps``,
conda, a shared site-packages) still runs, but its numbers are its own: recalibrate before comparing.
"""

from __future__ import annotations

import warnings

import cv2
import mujoco

TESTED_MUJOCO = "4.1.0"
"""MuJoCo release of every shipped calibration, table, clip and fingerprint (benchmarks/fingerprints.json)."""
TESTED_OPENCV = ("5.0", "5.1")
"""OpenCV major.minor releases measured to give the shipped fingerprints (identical to each other)."""

WARN_UNTESTED_ENGINE = (
    "TactileReflex-Gym's shipped calibrations, tables and fingerprints were made with {tested}; this "
    "process runs {installed}, whose physics or optical flow differ, so the same seed gives other numbers. "
    "Install the pinned versions (`pip install -e .` in a fresh venv) or recalibrate "
    "(`tactilereflex calibrate`) before comparing results with docs/."
)

_warned = False


def engine_versions() -> dict[str, str]:
    """The installed MuJoCo and OpenCV, as a results folder's run.json records them."""
    return {"mujoco": mujoco.__version__, "opencv": cv2.__version__}


def untested_engines() -> list[tuple[str, str, str]]:
    """(package, installed version, tested version(s)) for each of MuJoCo / OpenCV off the tested releases."""
    out = []
    if mujoco.__version__ != TESTED_MUJOCO:
        out.append(("mujoco", mujoco.__version__, TESTED_MUJOCO))
    if ".".join(cv2.__version__.split(".")[:2]) not in TESTED_OPENCV:
        out.append(("opencv", cv2.__version__, " or ".join(f"{v}.x" for v in TESTED_OPENCV)))
    return out


def warn_if_untested() -> None:
    """One ``UserWarning`` per process when MuJoCo or OpenCV is not a tested release."""
    global _warned
    if _warned:
        return
    off = untested_engines()
    if not off:
        return
    _warned = True
    warnings.warn(WARN_UNTESTED_ENGINE.format(
        tested=", ".join(f"{p} {t}" for p, _, t in off),
        installed=", ".join(f"{p} {v}" for p, v, _ in off)), stacklevel=3)
