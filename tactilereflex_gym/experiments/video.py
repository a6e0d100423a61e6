"""Side-by-side video of the scene camera and both tactile images, written as mp4 or gif.

GIF goes through Pillow and always works offline; mp4 needs the optional ``imageio-ffmpeg``
package and is used only when it is importable (``fmt="auto"``).
"""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import cv2
import numpy as np

ERR_FORMAT = "video format must be 'auto', 'gif' or 'mp4', got {fmt!r}"
ERR_NO_FFMPEG = "mp4 output needs imageio-ffmpeg (`pip install imageio-ffmpeg`); use fmt='gif' instead"
ERR_FRAME = "{name} frame must be a uint8 array of shape (H, W) or (H, W, 3), got {shape} {dtype}"
ERR_NO_FRAMES = "no frames to write to {path}"
WARN_NO_SCENE = "scene camera frame missing (no EGL/OSMesa?): the video shows the tactile images only"

VIDEO_FORMATS = ("auto", "gif", "mp4")


def has_mp4() -> bool:
    """Whether imageio can write mp4 here (needs the ffmpeg binary shipped by imageio-ffmpeg)."""
    return importlib.util.find_spec("imageio_ffmpeg") is not None


def _to_rgb(img: np.ndarray, name: str) -> np.ndarray:
    img = np.asarray(img)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (3, 4)):
        raise ValueError(ERR_FRAME.format(name=name, shape=img.shape, dtype=img.dtype))
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    return np.ascontiguousarray(img[..., :3])


def _fit_height(img: np.ndarray, height: int) -> np.ndarray:
    h, w = img.shape[:2]
    if h == height:
        return img
    width = max(2, int(round(w * height / h)))
    return cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)


def compose_frame(
    scene: np.ndarray | None,
    left: np.ndarray,
    right: np.ndarray,
    caption: str = "",
    height: int = 240,
) -> np.ndarray:
    """One RGB frame: the scene at ``height`` beside the left tactile image stacked over the right
    one (each ``height / 2`` high), caption bar on top. Without a scene: left | right at ``height``."""
    tact_h = height // 2 if scene is not None else height
    tactile = []
    for name, img in (("left", left), ("right", right)):
        panel = _fit_height(_to_rgb(img, f"{name} tactile"), tact_h).copy()
        cv2.putText(panel, name, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 0), 1, cv2.LINE_AA)
        tactile.append(panel)
    if scene is None:
        frame = np.concatenate(tactile, axis=1)
    else:
        stack = np.concatenate(tactile, axis=0)
        scene_p = _fit_height(_to_rgb(scene, "scene"), stack.shape[0])
        frame = np.concatenate([scene_p, stack], axis=1)
    if caption:
        bar = np.zeros((22, frame.shape[1], 3), np.uint8)
        cv2.putText(bar, caption, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        frame = np.concatenate([bar, frame], axis=0)
    # even dimensions keep yuv420 encoders (mp4) happy
    return frame[: frame.shape[0] // 2 * 2, : frame.shape[1] // 2 * 2]


def write_video(frames: list[np.ndarray], path: str | Path, fps: float = 12.0, fmt: str = "auto") -> Path:
    """Write RGB ``frames``; the suffix of ``path`` is replaced by the chosen format's."""
    if fmt not in VIDEO_FORMATS:
        raise ValueError(ERR_FORMAT.format(fmt=fmt))
    path = Path(path)
    if not frames:
        raise ValueError(ERR_NO_FRAMES.format(path=path))
    if fmt == "auto":
        fmt = "mp4" if has_mp4() else "gif"
    if fmt == "mp4" and not has_mp4():
        raise RuntimeError(ERR_NO_FFMPEG)
    path = path.with_suffix("." + fmt)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "gif":
        _write_gif(frames, path, fps)
    else:
        import imageio.v3 as iio

        iio.imwrite(path, np.stack(frames), extension=".mp4", fps=fps, codec="libx264")
    return path


def _write_gif(frames: list[np.ndarray], path: Path, fps: float) -> None:
    # Pillow's default adaptive palette costs ~40 ms a frame here; a fast-octree palette without
    # dithering is ~10x cheaper and keeps the tactile texture readable
    from PIL import Image

    images = [
        Image.fromarray(f).quantize(colors=128, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
        for f in frames
    ]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000.0 / fps)), loop=0)


class VideoRecorder:
    """Collects composed frames of one trial, every ``stride``-th step, and writes them at the end."""

    def __init__(self, path: str | Path, fps: float = 12.0, stride: int = 1, height: int = 240, fmt: str = "auto"):
        if fmt not in VIDEO_FORMATS:
            raise ValueError(ERR_FORMAT.format(fmt=fmt))
        self.path = Path(path)
        self.fps = fps / max(1, stride)
        self.stride = max(1, int(stride))
        self.height = height
        self.fmt = fmt
        self.frames: list[np.ndarray] = []
        self._n = 0
        self._warned = False

    def due(self) -> bool:
        """Whether the next :meth:`add` keeps its frame (render the scene only then)."""
        return self._n % self.stride == 0

    def skip(self) -> None:
        """Advance the stride counter without a frame (the step was not :meth:`due`)."""
        self._n += 1

    def add(self, scene: np.ndarray | None, left: np.ndarray, right: np.ndarray, caption: str = "") -> None:
        if self.due():
            if scene is None and not self._warned:
                warnings.warn(WARN_NO_SCENE, RuntimeWarning, stacklevel=2)
                self._warned = True
            self.frames.append(compose_frame(scene, left, right, caption, self.height))
        self._n += 1

    def close(self) -> Path | None:
        if not self.frames:
            return None
        return write_video(self.frames, self.path, fps=self.fps, fmt=self.fmt)
