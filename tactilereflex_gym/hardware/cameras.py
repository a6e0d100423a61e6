"""USB tactile cameras through OpenCV, and the left/right pair the real env reads.

Exposure and white balance are fixed where the backend allows (the proxies difference every frame
against a no-contact reference, so auto exposure would read as contact). Frames are converted to
grayscale and stamped with ``time.monotonic()`` in the grab thread.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactilereflex_gym.hardware.frames import NOISE_CAPTURE_FRAMES, Frame, FrameSource, PlaybackSource
from tactilereflex_gym.hardware.watchdog import WatchdogConfig

log = logging.getLogger(__name__)

ERR_CAMERA_OPEN = (
    "cannot open the {name} tactile camera {spec!r}: check its USB cable, the camera index or path "
    "(`ls /dev/video*`, `v4l2-ctl --list-devices`) and that no other program uses it"
)
ERR_CAMERA_SPEC = (
    "{name} tactile camera: {spec!r} is neither a device index, a /dev/video path, a video/.npy/.npz file, "
    "nor a FrameSource"
)
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".webm", ".npy", ".npz")


@dataclass(frozen=True)
class CameraSettings:
    """Fixed capture settings; None leaves a property to the driver."""

    exposure: float | None = -6.0
    """V4L2 absolute exposure (backend units); auto exposure is switched off when set."""
    white_balance: float | None = 4500.0
    """Colour temperature (K); auto white balance is switched off when set."""
    fps: float | None = 30.0


class OpenCVCamera(FrameSource):
    """A USB tactile camera (``cv2.VideoCapture``) read in a background thread."""

    def __init__(self, name: str, source: int | str, shape: tuple[int, int] | None = (480, 640),
                 settings: CameraSettings | None = None, config: WatchdogConfig | None = None) -> None:
        super().__init__(name, source, shape=shape, config=config)
        self.settings = settings or CameraSettings()
        self._cap = None

    def _open(self) -> None:
        import cv2

        cap = cv2.VideoCapture(self.spec)
        if not cap.isOpened():
            cap.release()
            raise RuntimeError(ERR_CAMERA_OPEN.format(name=self.name, spec=self.spec))
        s = self.settings
        if self.shape is not None:
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.shape[0])
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.shape[1])
        if s.fps:
            cap.set(cv2.CAP_PROP_FPS, s.fps)
        applied = {}
        if s.exposure is not None:
            # V4L2 convention: 1 = manual; some backends use 0.25; set both, the driver keeps the valid one
            applied["auto_exposure"] = cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, 1) or cap.set(
                cv2.CAP_PROP_AUTO_EXPOSURE, 0.25)
            applied["exposure"] = cap.set(cv2.CAP_PROP_EXPOSURE, s.exposure)
        if s.white_balance is not None:
            applied["auto_wb"] = cap.set(cv2.CAP_PROP_AUTO_WB, 0)
            applied["wb"] = cap.set(cv2.CAP_PROP_WB_TEMPERATURE, s.white_balance)
        not_applied = [k for k, ok in applied.items() if not ok]
        if not_applied:
            log.warning("%s camera %r: the backend refused %s; lighting changes may read as contact",
                        self.name, self.spec, ", ".join(not_applied))
        self._cap = cap

    def _grab(self) -> np.ndarray | None:
        ok, img = self._cap.read()
        return img if ok else None

    def _close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


def make_frame_source(spec, name: str, shape: tuple[int, int] | None, config: WatchdogConfig | None = None,
                      settings: CameraSettings | None = None) -> FrameSource:
    """A frame source from a device index, a /dev/video path, a recorded file, or a FrameSource."""
    if isinstance(spec, FrameSource):
        if shape is not None and spec.shape is None:
            spec.shape = tuple(shape)
        return spec
    if isinstance(spec, np.ndarray):
        return PlaybackSource(name, spec, shape=shape, config=config)
    if isinstance(spec, (int, np.integer)) or (isinstance(spec, str) and spec.isdigit()):
        return OpenCVCamera(name, int(spec), shape=shape, settings=settings, config=config)
    if isinstance(spec, (str, os.PathLike)):
        path = Path(spec)
        if str(path).startswith("/dev/"):
            return OpenCVCamera(name, str(path), shape=shape, settings=settings, config=config)
        if path.suffix.lower() in VIDEO_SUFFIXES:
            if not path.is_file():
                raise FileNotFoundError(ERR_CAMERA_OPEN.format(name=name, spec=str(spec)))
            return PlaybackSource(name, path, shape=shape, config=config)
    raise ValueError(ERR_CAMERA_SPEC.format(name=name, spec=spec))


class TactilePair:
    """Left and right tactile streams with a synchronisation tolerance."""

    def __init__(self, left: FrameSource, right: FrameSource, sync_tolerance: float = 0.05) -> None:
        self.left, self.right = left, right
        self.sync_tolerance = float(sync_tolerance)

    def start(self) -> None:
        self.left.start()
        try:
            self.right.start()
        except Exception:
            self.left.stop()
            raise

    def stop(self) -> None:
        self.left.stop()
        self.right.stop()

    def latest(self) -> tuple[Frame | None, Frame | None]:
        return self.left.latest(), self.right.latest()

    def skew(self) -> float:
        left, right = self.latest()
        if left is None or right is None:
            return float("inf")
        return abs(left.t - right.t)

    def health(self):
        return [self.left.health(), self.right.health()]

    def capture_noise(self, n_frames: int = NOISE_CAPTURE_FRAMES, timeout: float = 1.0) -> bool:
        """Set both cameras' noise thresholds from their next ``n_frames`` frames (no contact: the
        gripper must be open); False when a camera did not deliver them within ``timeout`` s."""
        for cam in (self.left, self.right):
            cam.capture_noise(n_frames)
        deadline = time.monotonic() + timeout
        while (self.left.capturing or self.right.capturing) and time.monotonic() < deadline:
            time.sleep(0.005)
        late = [cam.name for cam in (self.left, self.right) if cam.capturing]
        if late:
            log.warning("no-contact noise capture incomplete for the %s camera(s)", ", ".join(late))
        return not late
