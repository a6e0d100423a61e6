"""The paper's reflex time-series panels (Figs. liftoff / ablation) from recorded telemetry.

Panels, sharing the time axis: effort sent (and asked by the policy) with e_max; F_n raw per sensor
and EMA max with F_lim; S_y raw per sensor with theta_s (EMA max with theta_q); CoP shift dC_y with
theta_c; channel firings (slip, release, protect, FROZEN_SLIP, faults) as ticks. Thresholds come from
the parameters given, or from the telemetry file's sidecar.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from tactilereflex_gym.reflex import ReflexParams
from tactilereflex_gym.wrappers.telemetry import (
    TelemetryRecorder,
    _columns_to_arrays,
    flatten_reflex_info,
    read_telemetry,
)

ERR_DATA = (
    "plot_reflex_timeseries needs a TelemetryRecorder, a telemetry CSV path, a dict of columns or a "
    "list of info['reflex'] dicts; got {kind}"
)
ERR_COLUMNS = "telemetry lacks the column(s) {missing}: record info['reflex'] of a TactileReflexWrapper"
WARN_NO_PARAMS = "no reflex parameters given or stored with the telemetry: threshold lines are not drawn"

_REQUIRED = ("sent_e", "fn_raw_l", "fn_raw_r", "sy_raw_l", "sy_raw_r", "dcy")


def _load(data: Any) -> tuple[dict[str, np.ndarray], ReflexParams | None]:
    if isinstance(data, TelemetryRecorder):
        return data.as_arrays(), data.params
    if isinstance(data, (str, Path)):
        cols, meta = read_telemetry(data)
        params = ReflexParams.from_dict(meta["params"], source=str(data)) if "params" in meta else None
        return cols, params
    if isinstance(data, Mapping):
        return {k: np.asarray(v) for k, v in data.items()}, None
    if isinstance(data, Sequence) and data and isinstance(data[0], Mapping):
        rows = [flatten_reflex_info(r) for r in data]
        cols: dict[str, None] = {}
        for r in rows:
            for k in r:
                cols.setdefault(k, None)
        return _columns_to_arrays(cols, rows), None
    raise TypeError(ERR_DATA.format(kind=type(data).__name__))


def _hline(ax: Any, value: float | None, label: str, color: str) -> None:
    if value is not None:
        ax.axhline(value, color=color, ls="--", lw=1.0, label=label)


def plot_reflex_timeseries(
    data: Any,
    params: ReflexParams | str | Path | None = None,
    title: str | None = None,
    figsize: tuple[float, float] = (9.0, 9.0),
) -> Figure:
    """A matplotlib ``Figure`` with the five reflex panels (save it with ``fig.savefig``)."""
    cols, stored = _load(data)
    missing = [c for c in _REQUIRED if c not in cols]
    if missing:
        raise KeyError(ERR_COLUMNS.format(missing=missing))
    p = ReflexParams.resolve(params) if params is not None else stored
    if p is None:
        warnings.warn(WARN_NO_PARAMS, stacklevel=2)
    n = len(cols["sent_e"])
    t = cols["t"].astype(float) if "t" in cols else np.arange(n, dtype=float)

    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(5, 1, sharex=True, height_ratios=(1, 1, 1, 1, 0.6))
    ax_e, ax_f, ax_s, ax_c, ax_k = axes

    ax_e.step(t, cols["sent_e"], where="post", color="C0", label="effort sent")
    if "policy_e" in cols:
        ax_e.step(t, cols["policy_e"], where="post", color="0.6", ls=":", label="policy effort")
    _hline(ax_e, None if p is None else p.e_max, "$e_{max}$", "C3")
    ax_e.set_ylabel("effort (counts)")

    ax_f.plot(t, cols["fn_raw_l"], color="C0", lw=0.9, label="$F_n^{raw,L}$")
    ax_f.plot(t, cols["fn_raw_r"], color="C1", lw=0.9, label="$F_n^{raw,R}$")
    if "fn_ema_max" in cols:
        ax_f.plot(t, cols["fn_ema_max"], color="k", lw=1.2, label=r"$\tilde F_n^{max}$")
    _hline(ax_f, None if p is None else p.f_lim, "$F_{lim}$", "C3")
    ax_f.set_ylabel("$F_n$")

    ax_s.plot(t, cols["sy_raw_l"], color="C0", lw=0.9, label="$S_y^{raw,L}$")
    ax_s.plot(t, cols["sy_raw_r"], color="C1", lw=0.9, label="$S_y^{raw,R}$")
    if "sy_ema_max" in cols:
        ax_s.plot(t, cols["sy_ema_max"], color="k", lw=1.2, label=r"$\tilde S_y^{max}$")
    _hline(ax_s, None if p is None else p.theta_s, r"$\theta_s$", "C3")
    _hline(ax_s, None if p is None else p.theta_q, r"$\theta_q$", "C2")
    ax_s.set_ylabel("$S_y$ (px/frame)")

    ax_c.plot(t, cols["dcy"], color="C4", lw=1.0, label=r"$\Delta C_y$")
    _hline(ax_c, None if p is None else p.theta_c, r"$\theta_c$", "C3")
    ax_c.set_ylabel(r"$\Delta C_y$ (px)")

    rows = [(f"fired_{c}", c) for c in ("slip", "release", "protect")] + [("frozen_slip", "FROZEN_SLIP")]
    ticks, labels = [], []
    for i, (col, label) in enumerate(rows):
        if col in cols:
            hits = t[np.asarray(cols[col], dtype=float) > 0]
            ax_k.vlines(hits, i - 0.35, i + 0.35, color=f"C{i}", lw=1.5)
        ticks.append(i)
        labels.append(label)
    if "fault" in cols:
        faulty = t[np.asarray([str(v) not in ("", "nan") for v in cols["fault"]])]
        ax_k.vlines(faulty, len(rows) - 0.35, len(rows) + 0.35, color="k", lw=1.5)
        ticks.append(len(rows))
        labels.append("fault")
    ax_k.set_yticks(ticks, labels)
    ax_k.set_ylim(-0.6, len(ticks) - 0.4)
    ax_k.set_xlabel("time (s)" if "t" in cols else "step")

    for ax in axes[:4]:
        ax.legend(loc="upper left", fontsize=7, ncol=4)
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig
