"""The runners' videos: scene camera, both tactile images and a strip plot of the reflex signals.

:class:`VideoRecorder` writes the dashboard layout (:func:`compose_dashboard`, 1280x720 by
default) as H.264 mp4 through the optional ``imageio-ffmpeg`` package (the ``video`` extra),
frame by frame; without it (``fmt="auto"``) it falls back to a half-size GIF through Pillow and
says so once (:data:`NOTICE_GIF_FALLBACK`). :func:`compose_frame` is the small legacy layout.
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
NOTICE_GIF_FALLBACK = (
    "note: imageio-ffmpeg is not installed, so the videos are half-size GIFs; "
    "`pip install 'tactilereflex-gym[video]'` gives 1280x720 H.264 mp4"
)
ERR_SIZE = "video size must be at least 640x360 pixels (width, height), got {size!r}"

DASHBOARD_SIZE = (1280, 720)
"""(width, height) of the runners' videos."""
CAPTION_H = 26
MP4_CRF = 26
"""x264 constant-rate factor: the tactile texture stays readable at about 1 MB per 20 s clip."""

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


def announce_format(fmt: str = "auto", stream=None) -> str:
    """The format ``fmt`` resolves to here; prints :data:`NOTICE_GIF_FALLBACK` (one line, stderr)
    when ``"auto"`` has to fall back to GIF. The runners call it once, before the trials."""
    import sys

    resolved = ("mp4" if has_mp4() else "gif") if fmt == "auto" else fmt
    if fmt == "auto" and resolved == "gif":
        print(NOTICE_GIF_FALLBACK, file=stream or sys.stderr)
    return resolved


def dashboard_layout(size: tuple[int, int] = DASHBOARD_SIZE) -> dict[str, tuple[int, int, int, int]]:
    """Pane rectangles ``name -> (x, y, width, height)`` of :func:`compose_dashboard`: the scene
    top left, the strip plot under it, the two 4:3 tactile images stacked on the right."""
    w, h = (int(v) for v in size)
    if w < 640 or h < 360:
        raise ValueError(ERR_SIZE.format(size=size))
    body = h - CAPTION_H
    th = body // 2
    tw = th * 4 // 3
    lw = w - tw
    scene_h = int(round(body * 0.6))
    return {
        "caption": (0, 0, w, CAPTION_H),
        "scene": (0, CAPTION_H, lw, scene_h),
        "plot": (0, CAPTION_H + scene_h, lw, body - scene_h),
        "left": (lw, CAPTION_H, tw, th),
        "right": (lw, CAPTION_H + th, tw, body - th),
    }


def tactile_pane(img: np.ndarray, size: tuple[int, int], label: str = "", mask: np.ndarray | None = None) -> np.ndarray:
    """One tactile image resized to ``size`` (width, height), the contact mask's outline drawn in
    green and ``label`` on top."""
    w, h = size
    pane = cv2.resize(_to_rgb(img, f"{label or 'tactile'} tactile"), (w, h), interpolation=cv2.INTER_AREA)
    if mask is not None and np.asarray(mask).ndim == 2:
        m = cv2.resize(np.asarray(mask, np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
        contours, _ = cv2.findContours((m > 0).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(pane, contours, -1, (0, 255, 0), 1, cv2.LINE_AA)
    if label:
        cv2.rectangle(pane, (0, 0), (w, 20), (0, 0, 0), -1)
        cv2.putText(pane, label, (6, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.48, (255, 255, 0), 1, cv2.LINE_AA)
    cv2.rectangle(pane, (0, 0), (w - 1, h - 1), (40, 40, 40), 1)
    return pane


def compose_dashboard(
    scene: np.ndarray | None,
    left: np.ndarray,
    right: np.ndarray,
    plot: np.ndarray | None = None,
    caption: str = "",
    size: tuple[int, int] = DASHBOARD_SIZE,
    labels: tuple[str, str] = ("left", "right"),
    masks: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """One RGB frame of ``size``: caption bar, scene, strip plot, both tactile images
    (:func:`dashboard_layout`). A missing scene or plot leaves its pane dark."""
    lay = dashboard_layout(size)
    frame = np.zeros((size[1], size[0], 3), np.uint8)

    def put(name: str, img: np.ndarray) -> None:
        x, y, w, h = lay[name]
        if img.shape[:2] != (h, w):
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        frame[y:y + h, x:x + w] = img

    if scene is not None:
        put("scene", _to_rgb(scene, "scene"))
    if plot is not None:
        put("plot", _to_rgb(plot, "plot"))
    for i, (name, img) in enumerate((("left", left), ("right", right))):
        x, y, w, h = lay[name]
        put(name, tactile_pane(img, (w, h), labels[i], None if masks is None else masks[i]))
    if caption:
        cv2.putText(frame, caption, (8, CAPTION_H - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1,
                    cv2.LINE_AA)
    return frame


class _Mp4Stream:
    """Frames straight into ffmpeg (a 720p episode held in memory would be ~0.5 GB per worker)."""

    def __init__(self, path: Path, fps: float) -> None:
        import imageio.v2 as iio2

        self._writer = iio2.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                       pixelformat="yuv420p", macro_block_size=2, quality=None,
                                       output_params=["-crf", str(MP4_CRF), "-preset", "veryfast"],
                                       ffmpeg_log_level="error")

    def append(self, frame: np.ndarray) -> None:
        self._writer.append_data(frame)

    def close(self) -> None:
        self._writer.close()


class VideoRecorder:
    """The video of one trial, every ``stride``-th step, in the :func:`compose_dashboard` layout.

    ``params`` (the reflex parameters the trial runs with) turns on the strip plot, fed by the
    ``row`` given to :meth:`add` (an :class:`~tactilereflex_gym.experiments.episode.EpisodeRecorder`
    row); ``horizon_s`` is its time axis (the episode length when known). mp4 frames are encoded
    as they come; GIF frames (the fallback) are kept at half size until :meth:`close`.
    """

    def __init__(
        self,
        path: str | Path,
        fps: float = 12.0,
        stride: int = 1,
        fmt: str = "auto",
        size: tuple[int, int] = DASHBOARD_SIZE,
        params=None,
        horizon_s: float | None = None,
    ):
        if fmt not in VIDEO_FORMATS:
            raise ValueError(ERR_FORMAT.format(fmt=fmt))
        self.layout = dashboard_layout(size)
        self.size = (int(size[0]), int(size[1]))
        self.path = Path(path)
        self.fps = fps / max(1, stride)
        self.stride = max(1, int(stride))
        self.fmt = ("mp4" if has_mp4() else "gif") if fmt == "auto" else fmt
        if self.fmt == "mp4" and not has_mp4():
            raise RuntimeError(ERR_NO_FFMPEG)
        self.plot = None
        if params is not None:
            from tactilereflex_gym.experiments.strip_plot import StripPlot

            _, _, pw, ph = self.layout["plot"]
            self.plot = StripPlot(params, pw, ph, horizon_s=horizon_s)
        self.frames: list[np.ndarray] = []
        self.n_frames = 0
        self.last_frame: np.ndarray | None = None
        self._mp4: _Mp4Stream | None = None
        self._n = 0
        self._warned = False

    @property
    def scene_size(self) -> tuple[int, int]:
        """(width, height) of the scene pane: render the scene camera at this size."""
        _, _, w, h = self.layout["scene"]
        return w, h

    def due(self) -> bool:
        """Whether the next :meth:`add` keeps its frame (render the scene only then)."""
        return self._n % self.stride == 0

    def skip(self, row: dict | None = None) -> None:
        """Advance the stride counter without a frame (the step was not :meth:`due`); ``row``
        still goes into the strip plot."""
        if row is not None and self.plot is not None:
            self.plot.push(row)
        self._n += 1

    def add(self, scene: np.ndarray | None, left: np.ndarray, right: np.ndarray, caption: str = "",
            row: dict | None = None, masks=None, labels: tuple[str, str] = ("left", "right")) -> None:
        if row is not None and self.plot is not None:
            self.plot.push(row)
        if self.due():
            if scene is None and not self._warned:
                warnings.warn(WARN_NO_SCENE, RuntimeWarning, stacklevel=2)
                self._warned = True
            plot = self.plot.render() if self.plot is not None else None
            frame = compose_dashboard(scene, left, right, plot, caption, self.size, labels=labels, masks=masks)
            self._write(frame)
        self._n += 1

    def _write(self, frame: np.ndarray) -> None:
        self.n_frames += 1
        self.last_frame = frame
        if self.fmt == "mp4":
            if self._mp4 is None:
                self.path = self.path.with_suffix(".mp4")
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._mp4 = _Mp4Stream(self.path, self.fps)
            self._mp4.append(frame)
        else:
            h, w = frame.shape[:2]
            self.frames.append(cv2.resize(frame, (w // 2 // 2 * 2, h // 2 // 2 * 2), interpolation=cv2.INTER_AREA))

    def close(self) -> Path | None:
        """Finish the file; returns its path (None when no frame was added)."""
        if self._mp4 is not None:
            self._mp4.close()
            self._mp4 = None
            return self.path
        if not self.frames:
            return None
        path = write_video(self.frames, self.path, fps=self.fps, fmt="gif")
        self.frames = []
        return path
