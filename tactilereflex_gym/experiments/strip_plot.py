"""A strip plot of the reflex signals up to the current frame, drawn with OpenCV (a matplotlib
figure per video frame would cost more than the simulation step it shows).

Four panels share the time axis: effort (sent, and the policy's), F_n (left, right, EMA max;
F_lim and F_stop), S_y (left, right; theta_s and theta_q) and dC_y (theta_c), over a strip of
channel firings (slip, release, protect). Rows are the per-step dicts of
:class:`~tactilereflex_gym.experiments.episode.EpisodeRecorder`; threshold lines come from the
parameters the episode runs with, never typed in.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from tactilereflex_gym.reflex.params import ReflexParams

# RGB
_GRID = (60, 60, 60)
_TEXT = (230, 230, 230)
_GRID_TEXT = (150, 150, 150)
_LEFT = (90, 170, 255)
_RIGHT = (255, 150, 60)
_EXTRA = (230, 230, 230)
_THRESH = (220, 60, 60)
_THRESH2 = (200, 160, 40)
CHANNEL_COLOURS = {"slip": (255, 170, 0), "release": (60, 200, 90), "protect": (240, 50, 50)}
"""Firing marks, RGB (the colours of the matplotlib figures' markers)."""
_FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class Panel:
    """One panel: (series key, colour, legend) lines and (value, colour, legend) threshold lines."""

    title: str
    lines: tuple[tuple[str, tuple[int, int, int], str], ...]
    thresholds: tuple[tuple[float, tuple[int, int, int], str], ...]
    floor: tuple[float, float]
    """y range always shown (data outside it widens the axis)."""


def reflex_panels(params: ReflexParams) -> tuple[Panel, ...]:
    """The four panels with the thresholds of ``params``."""
    p = params
    return (
        Panel("effort", (("effort", _LEFT, "sent"), ("policy_effort", _EXTRA, "policy")),
              ((p.e_init, _THRESH2, "e_init"),), (0.0, float(p.e_init) * 1.5)),
        Panel("F_n", (("fn_raw_l", _LEFT, "L"), ("fn_raw_r", _RIGHT, "R"), ("fn_ema_max", _EXTRA, "EMA max")),
              ((p.f_lim, _THRESH, "F_lim"), (p.f_stop, _THRESH2, "F_stop")), (0.0, float(p.f_lim) * 1.2)),
        Panel("S_y", (("sy_raw_l", _LEFT, "L"), ("sy_raw_r", _RIGHT, "R")),
              ((p.theta_s, _THRESH, "theta_s"), (p.theta_q, _THRESH2, "theta_q")), (0.0, float(p.theta_s) * 2.5)),
        Panel("dC_y", (("dcy", _EXTRA, "px"),), ((p.theta_c, _THRESH, "theta_c"),),
              (float(p.theta_c) * 2.0, -float(p.theta_c) * 1.0)),
    )


class StripPlot:
    """Collects rows with :meth:`push` and draws everything so far with :meth:`render`.

    ``horizon_s``: the time axis spans [0, horizon_s] (the episode length when known), widened
    when the episode runs past it."""

    EVENT_STRIP = 18
    LABEL_W = 64

    def __init__(self, params: ReflexParams, width: int, height: int, horizon_s: float | None = None) -> None:
        self.params = params
        self.width, self.height = int(width), int(height)
        self.horizon_s = float(horizon_s) if horizon_s and horizon_s > 0 else 10.0
        self.panels = reflex_panels(params)
        self._keys = sorted({k for pn in self.panels for k, _, _ in pn.lines}
                            | {"t", "fired_slip", "fired_release", "fired_protect"})
        self._cols: dict[str, list[float]] = {k: [] for k in self._keys}

    def reset(self) -> None:
        self._cols = {k: [] for k in self._keys}

    def push(self, row: Mapping[str, float]) -> None:
        for k in self._keys:
            v = row.get(k, math.nan)
            try:
                self._cols[k].append(float(v))
            except (TypeError, ValueError):
                self._cols[k].append(math.nan)

    def __len__(self) -> int:
        return len(self._cols["t"])

    def render(self) -> np.ndarray:
        img = np.zeros((self.height, self.width, 3), np.uint8)
        cols = {k: np.asarray(v, float) for k, v in self._cols.items()}
        t = cols["t"]
        t_max = max(self.horizon_s, float(np.nanmax(t)) if t.size and np.isfinite(t).any() else 0.0)
        x0, x1 = self.LABEL_W, self.width - 6
        ph = (self.height - self.EVENT_STRIP - 14) // len(self.panels)

        def xs(tt: np.ndarray) -> np.ndarray:
            return x0 + (x1 - x0) * np.clip(tt / t_max, 0.0, 1.0)

        for i, pn in enumerate(self.panels):
            top = i * ph
            self._panel(img, pn, cols, xs(t), top + 4, top + ph - 4, x0, x1)
        self._events(img, cols, xs(t), len(self.panels) * ph, x0, x1)
        # time axis labels
        y = self.height - 3
        for k in range(0, int(t_max) + 1, max(1, int(round(t_max / 8)))):
            cv2.putText(img, f"{k}s", (int(xs(np.array([k]))[0]) - 6, y), _FONT, 0.32, _TEXT, 1, cv2.LINE_AA)
        if t.size and np.isfinite(t[-1]):
            xc = int(xs(t[-1:])[0])
            cv2.line(img, (xc, 0), (xc, self.height - 14), (255, 255, 255), 1)
        return img

    def _panel(self, img, pn: Panel, cols, x, y0: int, y1: int, x0: int, x1: int) -> None:
        lo, hi = pn.floor
        for key, _, _ in pn.lines:
            v = cols[key]
            if v.size and np.isfinite(v).any():
                lo, hi = min(lo, float(np.nanmin(v))), max(hi, float(np.nanmax(v)))
        for val, _, _ in pn.thresholds:
            lo, hi = min(lo, float(val)), max(hi, float(val))
        pad = 0.06 * (hi - lo or 1.0)
        lo, hi = lo - pad, hi + pad

        def ys(v: np.ndarray) -> np.ndarray:
            return y1 - (y1 - y0) * (v - lo) / (hi - lo)

        cv2.rectangle(img, (x0, y0), (x1, y1), _GRID, 1)
        cv2.putText(img, pn.title, (4, (y0 + y1) // 2 + 4), _FONT, 0.45, _TEXT, 1, cv2.LINE_AA)
        for val, yy in ((hi, y0 + 9), (lo, y1)):
            text = f"{val:.3g}"
            cv2.putText(img, text, (x0 - 6 * len(text) - 3, yy), _FONT, 0.3, _GRID_TEXT, 1, cv2.LINE_AA)
        for val, colour, label in pn.thresholds:
            yv = int(round(float(ys(np.array([val]))[0])))
            _dashed(img, x0, x1, yv, colour)
            cv2.putText(img, label, (x1 - 8 * len(label) - 2, yv - 2), _FONT, 0.32, colour, 1, cv2.LINE_AA)
        lx = x0 + 4
        for key, colour, label in pn.lines:
            v = cols[key]
            _polyline(img, x, ys(v), colour)
            cv2.putText(img, label, (lx, y0 + 11), _FONT, 0.34, colour, 1, cv2.LINE_AA)
            lx += 9 * len(label) + 10

    def _events(self, img, cols, x, top: int, x0: int, x1: int) -> None:
        y0, y1 = top + 2, top + self.EVENT_STRIP - 2
        cv2.putText(img, "fired", (4, y1 - 2), _FONT, 0.4, _TEXT, 1, cv2.LINE_AA)
        cv2.rectangle(img, (x0, y0), (x1, y1), _GRID, 1)
        third = (y1 - y0) / 3
        for j, ch in enumerate(("slip", "release", "protect")):
            fired = np.nan_to_num(cols[f"fired_{ch}"], nan=0.0) > 0.5
            for xi in x[fired]:
                ya, yb = int(y0 + j * third) + 1, int(y0 + (j + 1) * third)
                cv2.line(img, (int(xi), ya), (int(xi), yb), CHANNEL_COLOURS[ch], 2)
        lx = x1 - 190
        for ch, colour in CHANNEL_COLOURS.items():
            cv2.putText(img, ch, (lx, top - 3), _FONT, 0.34, colour, 1, cv2.LINE_AA)
            lx += 9 * len(ch) + 8


def _polyline(img, x: np.ndarray, y: np.ndarray, colour) -> None:
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 1:
        return
    # NaN gaps split the line: a frame without a reading is not drawn as a value
    idx = np.flatnonzero(ok)
    breaks = np.flatnonzero(np.diff(idx) > 1) + 1
    for seg in np.split(idx, breaks):
        pts = np.stack([x[seg], y[seg]], 1).round().astype(np.int32)
        if len(pts) == 1:
            cv2.circle(img, tuple(int(v) for v in pts[0]), 1, colour, -1)
        else:
            cv2.polylines(img, [pts], False, colour, 1, cv2.LINE_AA)


def _dashed(img, x0: int, x1: int, y: int, colour, dash: int = 6) -> None:
    for xa in range(x0, x1, 2 * dash):
        cv2.line(img, (xa, y), (min(xa + dash, x1), y), colour, 1)
