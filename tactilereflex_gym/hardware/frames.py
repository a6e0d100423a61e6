"""Threaded tactile frame streams: the base class, recorded playback, and rendered frames.

Every source grabs frames in its own thread, so a slow camera never blocks the control loop;
:meth:`FrameSource.latest` returns the newest grayscale frame with its monotonic timestamp, and
:meth:`FrameSource.health` what the watchdog needs (age, time since the content changed, garbage,
noise). Each frame is classified before it is published, so whoever reads a bad frame finds it
already reported; a bad frame stays reported for ``camera_stale_s``, so that no poll misses it.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactilereflex_gym.hardware.watchdog import FrameHealth, WatchdogConfig
from tactilereflex_gym.reflex.frame_noise import ROW_STEP, noise_threshold, noisy_rows, row_noise_level

log = logging.getLogger(__name__)

ERR_FIRST_FRAME = (
    "{name} tactile camera ({spec}) delivered no frame within {timeout:.1f} s: check its USB cable and "
    "the camera index (`ls /dev/video*`, `v4l2-ctl --list-devices`)"
)
ERR_FRAME_SIZE = (
    "{name} tactile camera ({spec}) gives {got[1]}x{got[0]} frames but the env expects {want[1]}x{want[0]}: "
    "set the env's tactile_size=({got[0]}, {got[1]}) or configure the camera to {want[1]}x{want[0]}"
)
ERR_PLAYBACK_EMPTY = "no frames to play from {spec}: give a non-empty (N, H, W) uint8 array or a video file"
ERR_VIDEO_OPEN = "cannot open tactile video {path}: check the path and that OpenCV can decode it"
NOISE_DETAIL = (
    "{n} of {rows} sampled rows are noise (median |horizontal difference| over {limit:.1f} grey levels; this "
    "camera's own no-contact level is {level:.1f}): a bad cable or a USB transfer error?"
)

NOISE_CAPTURE_FRAMES = 5
"""Frames of the no-contact capture that sets a camera's noise threshold."""


@dataclass(frozen=True)
class Frame:
    image: np.ndarray
    """uint8 (H, W) grayscale."""
    t: float
    """time.monotonic() when it was grabbed."""
    seq: int


def to_gray(img: np.ndarray) -> np.ndarray:
    """uint8 (H, W) from gray or BGR(A) input."""
    import cv2

    img = np.asarray(img)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    elif img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    return img


class FrameSource:
    """Base: subclasses implement :meth:`_open`, :meth:`_grab` (may block) and :meth:`_close`."""

    def __init__(self, name: str, spec: object, shape: tuple[int, int] | None = None,
                 config: WatchdogConfig | None = None) -> None:
        self.name = name
        self.spec = spec
        self.shape = shape
        self.config = config or WatchdogConfig()
        self._latest: Frame | None = None
        self._last_change = -np.inf
        self._garbage: str | None = None
        self._noise: str | None = None
        self._bad_t = -np.inf
        self.noise_level: float | None = None
        """This camera's row noise level on its no-contact capture (grey levels), once captured."""
        self.noise_limit: float | None = None
        """Row level above which a frame is noise; None (no check) until a capture."""
        self._capture: list[float] | None = None
        self._capture_n = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._seq = 0
        self._fault: dict = {}
        self._fault_rng = np.random.default_rng(0)
        self.n_frames = 0
        self.max_gap = 0.0
        """Longest time between two frames so far (s), for diagnostics."""

    # ---------------------------------------------------------------- lifecycle
    def start(self, first_frame_timeout: float = 2.0) -> FrameSource:
        """Open, start the grab thread, wait for a first frame and check its size."""
        if self._thread is not None:
            return self
        self._open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"tactile-{self.name}", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + first_frame_timeout
        while self._latest is None and time.monotonic() < deadline:
            time.sleep(0.005)
        frame = self._latest
        if frame is None:
            self.stop()
            raise RuntimeError(ERR_FIRST_FRAME.format(name=self.name, spec=self.spec, timeout=first_frame_timeout))
        if self.shape is not None and frame.image.shape != tuple(self.shape):
            got = frame.image.shape
            self.stop()
            raise ValueError(ERR_FRAME_SIZE.format(name=self.name, spec=self.spec, got=got, want=tuple(self.shape)))
        if self.shape is None:
            self.shape = frame.image.shape
        log.info("%s tactile stream %s running at %dx%d", self.name, self.spec, frame.image.shape[1],
                 frame.image.shape[0])
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close()

    def __enter__(self) -> FrameSource:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ---------------------------------------------------------------- reading
    def latest(self) -> Frame | None:
        return self._latest

    def health(self, now: float | None = None) -> FrameHealth:
        now = time.monotonic() if now is None else now
        f = self._latest
        if f is None:
            return FrameHealth(self.name, np.inf, np.inf, None)
        recent = not (now - self._bad_t > self.config.camera_stale_s)
        # frozen = identical frames keep arriving; a stream that delivers nothing is caught by the age
        return FrameHealth(self.name, now - f.t, f.t - self._last_change, self._garbage if recent else None,
                           self._noise if recent else None)

    # ---------------------------------------------------------------- noise threshold
    def capture_noise(self, n_frames: int = NOISE_CAPTURE_FRAMES) -> None:
        """Measure this camera's own row noise level on its next ``n_frames`` usable frames, which
        must show no contact, and set :attr:`noise_limit` from it (see :mod:`~tactilereflex_gym.reflex.frame_noise`)."""
        with self._lock:
            self._capture, self._capture_n = [], max(1, int(n_frames))

    @property
    def capturing(self) -> bool:
        return self._capture is not None

    # ---------------------------------------------------------------- fault injection (tests, dry runs)
    def inject_fault(self, stop: bool = False, freeze: bool = False, garbage: str | None = None) -> None:
        """Simulate a stopped, frozen, or garbage stream (``garbage`` in "black", "saturated", "size",
        "noise": random bytes, "torn": the last tenth of the rows random bytes, as after a USB
        transfer error)."""
        self._fault = {"stop": stop, "freeze": freeze, "garbage": garbage}

    def clear_fault(self) -> None:
        self._fault = {}

    # ---------------------------------------------------------------- internals
    def _open(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _grab(self) -> np.ndarray | None:
        raise NotImplementedError

    def _classify(self, img: np.ndarray) -> str | None:
        c = self.config
        if self.shape is not None and img.shape != tuple(self.shape):
            return f"frame size {img.shape[1]}x{img.shape[0]} instead of {self.shape[1]}x{self.shape[0]}"
        if img.size == 0:
            return "empty frame"
        if int(img.max()) < c.black_max:
            return f"all black (max grey {int(img.max())} < {c.black_max}); is the sensor LED powered?"
        if int(img.min()) > c.saturated_min:
            return f"saturated (min grey {int(img.min())} > {c.saturated_min}); fix the exposure"
        return None

    def _noise_of(self, img: np.ndarray) -> str | None:
        limit = self.noise_limit
        if limit is None:
            return None
        n = noisy_rows(img, limit)
        if n == 0:
            return None
        return NOISE_DETAIL.format(n=n, rows=len(range(0, img.shape[0], ROW_STEP)), limit=limit, level=self.noise_level)

    def _capture_frame(self, img: np.ndarray) -> None:
        self._capture.append(row_noise_level(img))
        if len(self._capture) >= self._capture_n:
            self.noise_level = max(self._capture)
            self.noise_limit = noise_threshold(self.noise_level)
            self._capture = None
            log.info("%s tactile camera: no-contact row noise level %.1f grey levels; rows over %.1f are noise",
                     self.name, self.noise_level, self.noise_limit)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                img = self._grab()
            except Exception as exc:  # noqa: BLE001 - a failing camera is a stopped camera
                log.warning("%s tactile camera grab failed: %s", self.name, exc)
                img = None
            if img is None:
                self._stop.wait(0.005)
                continue
            fault = self._fault
            if fault.get("stop"):
                continue
            prev = self._latest
            if fault.get("freeze") and prev is not None:
                img = prev.image
            garbage = fault.get("garbage")
            if garbage == "black":
                img = np.zeros_like(img)
            elif garbage == "saturated":
                img = np.full_like(img, 255)
            elif garbage == "size":
                img = img[: img.shape[0] // 2]
            elif garbage == "noise":
                img = self._fault_rng.integers(0, 256, img.shape, dtype=np.uint8)
            elif garbage == "torn":
                img = img.copy()
                tail = img[9 * img.shape[0] // 10:]
                tail[...] = self._fault_rng.integers(0, 256, tail.shape, dtype=np.uint8)
            img = to_gray(img)
            now = time.monotonic()
            with self._lock:
                if prev is None or prev.image.shape != img.shape or not np.array_equal(prev.image, img):
                    self._last_change = now
                garbage = self._classify(img)
                noise = None if garbage is not None else self._noise_of(img)
                if garbage is not None or noise is not None:
                    self._garbage, self._noise, self._bad_t = garbage, noise, now
                if garbage is None and noise is None and self._capture is not None:
                    self._capture_frame(img)
                if prev is not None:
                    self.max_gap = max(self.max_gap, now - prev.t)
                self._seq += 1
                self._latest = Frame(img, now, self._seq)
                self.n_frames += 1


class PacedSource(FrameSource):
    """A source that produces frames itself at ``fps`` (playback, rendering)."""

    def __init__(self, name: str, spec: object, fps: float = 30.0, **kw) -> None:
        super().__init__(name, spec, **kw)
        self.period = 1.0 / float(fps)
        self._next = 0.0

    def _grab(self) -> np.ndarray | None:
        now = time.monotonic()
        if self._next == 0.0:
            self._next = now
        wait = self._next - now
        if wait > 0 and self._stop.wait(wait):
            return None
        self._next = max(self._next + self.period, time.monotonic() - self.period)
        return self._produce()

    def _produce(self) -> np.ndarray:
        raise NotImplementedError


class PlaybackSource(PacedSource):
    """Plays recorded tactile frames (an (N, H, W) array, a .npy/.npz file or a video) in a loop."""

    def __init__(self, name: str, frames: np.ndarray | Sequence[np.ndarray] | str | Path, fps: float = 30.0,
                 loop: bool = True, **kw) -> None:
        spec = str(frames) if isinstance(frames, (str, Path)) else f"{len(frames)} recorded frames"
        super().__init__(name, spec, fps=fps, **kw)
        self._frames = _load_frames(frames)
        if len(self._frames) == 0:
            raise ValueError(ERR_PLAYBACK_EMPTY.format(spec=spec))
        self.loop = loop
        self._i = 0

    def _produce(self) -> np.ndarray:
        img = self._frames[self._i]
        self._i += 1
        if self._i >= len(self._frames):
            self._i = 0 if self.loop else len(self._frames) - 1
        return img


class RenderedSource(PacedSource):
    """Frames from ``render(t)`` (e.g. a simulator or :class:`SyntheticGraspScene`), paced at ``fps``."""

    def __init__(self, name: str, render: Callable[[float], np.ndarray], fps: float = 30.0, **kw) -> None:
        super().__init__(name, getattr(render, "__qualname__", "renderer"), fps=fps, **kw)
        self._render = render

    def _produce(self) -> np.ndarray:
        return self._render(time.monotonic())


def _load_frames(frames) -> list[np.ndarray]:
    if isinstance(frames, (str, Path)):
        path = Path(frames)
        if path.suffix == ".npy":
            return [to_gray(f) for f in np.load(path)]
        if path.suffix == ".npz":
            with np.load(path) as z:
                return [to_gray(f) for f in z[z.files[0]]]
        import cv2

        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise FileNotFoundError(ERR_VIDEO_OPEN.format(path=path))
        out = []
        while True:
            ok, img = cap.read()
            if not ok:
                break
            out.append(to_gray(img))
        cap.release()
        return out
    return [to_gray(f) for f in frames]
