"""Across-seed statistics of the learning sweeps: interquartile mean and bootstrap 95 % intervals.

The estimators are those of Agarwal et al., "Deep RL at the Edge of the Statistical Precipice"
(NeurIPS 2021) as the ``rliable`` library implements them: the IQM is the mean of the middle 50 %
of the runs (``scipy.stats.trim_mean(x, 0.25)``: with 5 seeds, the mean of the middle 3), and the
interval is the percentile bootstrap over runs (resampling seeds with replacement). ``rliable``
itself is not a dependency: it pulls ``arch``, which does not import against pandas 3 (Dec 2026).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

BOOTSTRAP_REPS = 2000
CONFIDENCE = 0.95


def iqm(x: Sequence[float] | np.ndarray, axis: int = -1) -> np.ndarray | float:
    """Interquartile mean along ``axis``: drop the lowest and highest ``floor(n / 4)`` values, average the rest."""
    a = np.sort(np.asarray(x, float), axis=axis)
    n = a.shape[axis]
    if n == 0:
        return math.nan
    cut = int(0.25 * n)
    mid = np.take(a, np.arange(cut, n - cut), axis=axis)
    out = mid.mean(axis=axis)
    return float(out) if np.ndim(out) == 0 else out


def bootstrap_ci(x: Sequence[float] | np.ndarray, stat=iqm, reps: int = BOOTSTRAP_REPS,
                 confidence: float = CONFIDENCE, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of ``stat`` over the runs in ``x`` (seeded: a table repeats)."""
    a = np.asarray(x, float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    samples = a[rng.integers(0, a.size, size=(reps, a.size))]
    values = np.asarray(stat(samples, axis=1), float)
    lo, hi = np.percentile(values, [50 * (1 - confidence), 50 * (1 + confidence)])
    return float(lo), float(hi)


def band(curves: np.ndarray, reps: int = 500, confidence: float = CONFIDENCE, seed: int = 0
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IQM and its bootstrap interval at every point of ``curves`` (runs x points; NaN = no data yet)."""
    curves = np.asarray(curves, float)
    n_runs, n_pts = curves.shape
    mid, lo, hi = (np.full(n_pts, np.nan) for _ in range(3))
    for j in range(n_pts):
        col = curves[:, j][np.isfinite(curves[:, j])]
        if col.size:
            mid[j] = iqm(col)
            lo[j], hi[j] = bootstrap_ci(col, reps=reps, confidence=confidence, seed=seed + j)
    return mid, lo, hi


def format_interval(value: float, ci: tuple[float, float], pct: bool = False) -> str:
    """``"0.83 [0.71, 0.95]"`` (or ``"83 % [71, 95]"``)."""
    if not math.isfinite(value):
        return "n/a"
    if pct:
        return f"{100 * value:.0f} % [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]"
    return f"{value:.3g} [{ci[0]:.3g}, {ci[1]:.3g}]"
