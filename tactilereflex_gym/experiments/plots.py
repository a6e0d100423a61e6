"""Figures of the Phase 2 / Phase 3 runs (matplotlib, Agg backend, PNG).

* :func:`ablation_figure`: the paper's ``fig:ablation_ts``, one column per config (A-D), rows
  effort, F_n (EMA max, with F_lim), raw S_y (with theta_s), and the cup's permanent set.
* :func:`pour_figure`: drift angle and effort over time, frozen vs reflex, one column per volume.
Threshold lines are drawn from the parameters the trials ran with, never typed in.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from tactilereflex_gym.reflex.params import ReflexParams

CONFIG_COLOURS = {"A": "tab:red", "B": "tab:orange", "C": "tab:purple", "D": "tab:green"}
POUR_COLOURS = {"frozen": "tab:red", "reflex": "tab:blue"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _events(ax, series: Mapping[str, np.ndarray]) -> None:
    t = series["t"]
    marks = (("fired_slip", "v", "tab:orange", "slip"), ("fired_release", "^", "tab:green", "release"),
             ("fired_protect", "x", "tab:red", "protect"))
    ymin, ymax = ax.get_ylim()
    for key, marker, colour, label in marks:
        sel = series.get(key)
        if sel is None:
            continue
        sel = sel > 0.5
        if sel.any():
            ax.plot(t[sel], np.full(sel.sum(), ymax - 0.04 * (ymax - ymin)), marker, color=colour, ms=4,
                    ls="none", label=label)


EVENT_COLOURS = {"liftoff": "tab:blue", "pull": "tab:red", "press": "tab:purple", "release": "tab:green",
                 "push": "tab:orange", "lift": "tab:blue", "tilt": "tab:orange", "pour": "tab:cyan",
                 "return": "tab:purple"}


def _shade(ax, timeline: Sequence[tuple[float, float, str]]) -> None:
    for t0, t1, event in timeline:
        if event in ("none", "static", "end", "grasp") or t1 <= t0:
            continue
        colour = next((c for k, c in EVENT_COLOURS.items() if k in event), "0.5")
        ax.axvspan(t0, t1, color=colour, alpha=0.08, lw=0)


def _label_events(ax, timeline: Sequence[tuple[float, float, str]]) -> None:
    for t0, t1, event in timeline:
        if event not in ("none", "static", "end") and t1 > t0:
            ax.text(0.5 * (t0 + t1), 1.0, event, transform=ax.get_xaxis_transform(), ha="center", va="bottom",
                    fontsize=6, color="0.3")


def ablation_figure(
    series_by_config: Mapping[str, Mapping[str, np.ndarray]],
    params: ReflexParams,
    path: str | Path,
    title: str = "",
    timeline: Sequence[tuple[float, float, str]] = (),
    deform_threshold_mm: float | None = None,
) -> Path:
    """One column per config, one representative trial each; the env's perturbation timeline
    (same seed in every column) shaded behind every panel."""
    plt = _pyplot()
    configs = sorted(series_by_config)
    fig, axes = plt.subplots(4, len(configs), figsize=(3.4 * len(configs), 8.5), sharex="col", sharey="row",
                             squeeze=False)
    for j, cfg in enumerate(configs):
        s = series_by_config[cfg]
        t = s["t"]
        colour = CONFIG_COLOURS.get(cfg, "k")
        ax = axes[0, j]
        ax.plot(t, s["effort"], color=colour)
        ax.axhline(params.e_max, color="0.6", ls=":", lw=0.8)
        ax.axhline(params.e_init, color="0.6", ls=":", lw=0.8)
        ax.set_title(f"{cfg}", pad=12)
        _label_events(ax, timeline)
        _events(ax, s)
        ax = axes[1, j]
        ax.plot(t, s["fn_ema_max"], color=colour)
        ax.axhline(params.f_lim, color="k", ls="--", lw=0.8, label="F_lim")
        ax = axes[2, j]
        ax.plot(t, s["sy_raw_l"], color=colour, lw=0.8, label="L")
        ax.plot(t, s["sy_raw_r"], color=colour, lw=0.8, ls="--", alpha=0.7, label="R")
        ax.axhline(params.theta_s, color="k", ls="--", lw=0.8, label="θ_s")
        ax = axes[3, j]
        ax.plot(t, s["permanent_set_mm"], color=colour)
        if deform_threshold_mm is not None and np.isfinite(deform_threshold_mm):
            ax.axhline(deform_threshold_mm, color="k", ls="--", lw=0.8, label="deformed at")
        ax.set_xlabel("time (s)")
        for ax in axes[:, j]:
            _shade(ax, timeline)
    for i, label in enumerate(("effort (counts)", "F_n EMA max", "S_y raw (px/frame)", "permanent set (mm)")):
        axes[i, 0].set_ylabel(label)
    axes[0, 0].legend(loc="lower right", fontsize=7)
    axes[1, 0].legend(loc="upper right", fontsize=7)
    axes[2, 0].legend(loc="upper right", fontsize=7)
    if deform_threshold_mm is not None and np.isfinite(deform_threshold_mm):
        axes[3, 0].legend(loc="upper left", fontsize=7)
    return _save(plt, fig, path, title)


def pour_figure(
    series: Mapping[float, Mapping[str, Sequence[Mapping[str, np.ndarray]]]],
    params: ReflexParams,
    path: str | Path,
    title: str = "",
    timeline: Sequence[tuple[float, float, str]] = (),
) -> Path:
    """``series[volume][condition]`` = list of per-trial time series; every trial drawn thin; the
    demonstration's phases (grasp, lift, tilt, pour, return) shaded."""
    plt = _pyplot()
    volumes = sorted(series)
    fig, axes = plt.subplots(3, len(volumes), figsize=(5.0 * len(volumes), 8.0), sharex="col", squeeze=False)
    for j, vol in enumerate(volumes):
        for cond, trials in series[vol].items():
            colour = POUR_COLOURS.get(cond, "k")
            for k, s in enumerate(trials):
                lab = cond if k == 0 else None
                axes[0, j].plot(s["t"], s["drift_angle_deg"], color=colour, lw=1, alpha=0.7, label=lab)
                axes[1, j].plot(s["t"], s["effort"], color=colour, lw=1, alpha=0.7, label=lab)
                axes[2, j].plot(s["t"], s["water_poured_ml"], color=colour, lw=1, alpha=0.7, label=lab)
        axes[0, j].set_title(f"{vol:g} ml", pad=12)
        _label_events(axes[0, j], timeline)
        for ax in axes[:, j]:
            _shade(ax, timeline)
        axes[1, j].axhline(params.e_max, color="0.6", ls=":", lw=0.8)
        axes[2, j].set_xlabel("time (s)")
        axes[0, j].legend(loc="upper left", fontsize=8)
    axes[0, 0].set_ylabel("cup drift in grip (°)")
    axes[1, 0].set_ylabel("effort sent (counts)")
    axes[2, 0].set_ylabel("water poured (ml)")
    return _save(plt, fig, path, title)


def _save(plt, fig, path: str | Path, title: str) -> Path:
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
