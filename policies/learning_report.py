"""Curves and figures of training runs: success rate over training, deformations + drops, eval success.

Reads only what the runs wrote (``training_episodes.csv``, ``eval/evaluations.npz``,
``summary.json``); nothing here decides a threshold.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from tactilereflex_gym.contract import success_rate

from .safety_stats import EPISODES_CSV

ERR_NOT_A_RUN = "{path} is not a finished training run (no {file}); run examples/train_pour.py --out {path}"

ROLLING_EPISODES = 20


def _outcomes(success: np.ndarray) -> list[bool | None]:
    """The CSV's success column (1 / 0, NaN = unknown) as True / False / None."""
    return [None if np.isnan(v) else bool(v) for v in success]


def load_run(folder: str | Path) -> dict[str, Any]:
    """Per-episode arrays, eval curve and summary of one run folder."""
    folder = Path(folder)
    csv_path = folder / EPISODES_CSV
    if not csv_path.is_file():
        raise FileNotFoundError(ERR_NOT_A_RUN.format(path=folder, file=EPISODES_CSV))
    with csv_path.open() as fh:
        rows = list(csv.DictReader(fh))
    col = {k: np.array([float(r[k]) for r in rows]) for k in (rows[0].keys() if rows else ())}
    run: dict[str, Any] = {"name": folder.name, "episodes": col}
    ev = folder / "eval" / "evaluations.npz"
    if ev.is_file():
        z = np.load(ev)
        run["eval_timesteps"] = z["timesteps"]
        run["eval_success"] = z["successes"].mean(axis=1) if "successes" in z.files and z["successes"].size else None
    summary = folder / "summary.json"
    run["summary"] = json.loads(summary.read_text()) if summary.is_file() else {}
    return run


def run_figures(run: dict[str, Any]) -> dict[str, Any]:
    """Totals of one run: episodes, successes, deformations, drops, final rolling success rate."""
    ep = run["episodes"]
    n = int(ep["success"].size) if "success" in ep else 0
    if n == 0:
        return {"run": run["name"], "episodes": 0}
    bad = np.logical_or(ep["deformed"] > 0, ep["dropped"] > 0)
    last = ep["success"][-ROLLING_EPISODES:]
    fig = {
        "run": run["name"],
        "episodes": n,
        "timesteps": int(ep["timesteps"][-1]),
        "success_rate_all": success_rate(_outcomes(ep["success"])),
        f"success_rate_last_{ROLLING_EPISODES}": success_rate(_outcomes(last)),
        "deformed": int(ep["deformed"].sum()),
        "dropped": int(ep["dropped"].sum()),
        "deformed_or_dropped_episodes": int(bad.sum()),
        "wall_s": run["summary"].get("wall_s"),
    }
    if run.get("eval_success") is not None and len(run["eval_success"]):
        fig["eval_success_last"] = float(run["eval_success"][-1])
        fig["eval_success_best"] = float(np.max(run["eval_success"]))
    return fig


def _rolling(x: np.ndarray, k: int) -> np.ndarray:
    """Success rate over the last ``k`` episodes, of those with a known outcome (NaN = unknown)."""
    x = x.astype(float)
    known = ~np.isnan(x)
    c = np.cumsum(np.insert(np.where(known, x, 0.0), 0, 0.0))
    m = np.cumsum(np.insert(known.astype(float), 0, 0.0))
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(idx - k, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (c[idx] - c[lo]) / (m[idx] - m[lo])


def compare_runs(folders: list[str | Path], png: str | Path) -> list[dict[str, Any]]:
    """Plot the runs side by side into ``png``; returns each run's :func:`run_figures`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [load_run(f) for f in folders]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for run in runs:
        ep = run["episodes"]
        if "success" not in ep or ep["success"].size == 0:
            continue
        t = ep["timesteps"]
        axes[0].plot(t, _rolling(ep["success"], ROLLING_EPISODES), label=run["name"])
        bad = np.logical_or(ep["deformed"] > 0, ep["dropped"] > 0)
        axes[1].plot(t, np.cumsum(bad), label=run["name"])
        if run.get("eval_success") is not None:
            axes[2].plot(run["eval_timesteps"], run["eval_success"], marker="o", label=run["name"])
    axes[0].set(title=f"training success (rolling {ROLLING_EPISODES} episodes)", xlabel="env steps", ylim=(-0.05, 1.05))
    axes[1].set(title="cumulative episodes with deformation or drop", xlabel="env steps")
    axes[2].set(title="evaluation success rate (deterministic)", xlabel="env steps", ylim=(-0.05, 1.05))
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    Path(png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return [run_figures(r) for r in runs]
