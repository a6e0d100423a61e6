"""Count what happens to the cup during training: successes, irreversible deformations, drops.

:class:`SafetyStatsCallback` reads each finished episode's final ``info`` (``is_success``,
``deformed``, ``dropped`` and the reflex's episode counters when present) from the SB3 VecEnv and
appends one CSV row per episode. These are the figures that say what the safety layer buys a
learner: the same budget and seeds, with and without the reflex.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from tactilereflex_gym.contract import episode_success, success_rate

EPISODES_CSV = "training_episodes.csv"
FIELDS = (
    "timesteps",
    "episode",
    "env_index",
    "success",
    "deformed",
    "dropped",
    "length",
    "water_poured_ml",
    "n_slip",
    "n_protect",
    "n_release",
)


def episode_row(info: dict[str, Any]) -> dict[str, Any]:
    """The per-episode fields of a final ``info`` (missing entries read as 0 / False; an unknown
    success, ``is_success`` None or missing, as NaN: neither a success nor a failure)."""
    reflex = info.get("reflex") or {}
    success = episode_success(info)
    return {
        "success": math.nan if success is None else int(success),
        "deformed": int(bool(info.get("deformed", False))),
        "dropped": int(bool(info.get("dropped", False))),
        "length": int((info.get("episode") or {}).get("l", 0)),
        "water_poured_ml": float(info.get("water_poured_ml", 0.0) or 0.0),
        "n_slip": int(reflex.get("n_slip", 0) or 0),
        "n_protect": int(reflex.get("n_protect", 0) or 0),
        "n_release": int(reflex.get("n_release", 0) or 0),
    }


class SafetyStatsCallback(BaseCallback):
    """Appends one row per finished training episode to ``folder/training_episodes.csv``."""

    def __init__(self, folder: str | Path, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.path = Path(folder) / EPISODES_CSV
        self.rows: list[dict[str, Any]] = []
        self._fh = None
        self._writer = None

    def _on_training_start(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("w", newline="")
        self._writer = csv.DictWriter(self._fh, fieldnames=FIELDS)
        self._writer.writeheader()

    def _on_step(self) -> bool:
        dones = self.locals.get("dones")
        infos = self.locals.get("infos", [])
        if dones is None:
            return True
        for i, done in enumerate(dones):
            if not done:
                continue
            row = {"timesteps": self.num_timesteps, "episode": len(self.rows), "env_index": i}
            row.update(episode_row(infos[i]))
            self.rows.append(row)
            self._writer.writerow(row)
        self._fh.flush()
        return True

    def _on_training_end(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def summary(self) -> dict[str, Any]:
        """Totals over the run so far."""
        n = len(self.rows)
        dd = sum(r["deformed"] or r["dropped"] for r in self.rows)
        outcomes = [None if math.isnan(r["success"]) else bool(r["success"]) for r in self.rows]
        return {
            "episodes": n,
            "successes": sum(v is True for v in outcomes),
            "unlabelled": sum(v is None for v in outcomes),
            "deformed": sum(r["deformed"] for r in self.rows),
            "dropped": sum(r["dropped"] for r in self.rows),
            "deformed_or_dropped_episodes": dd,
            "success_rate": success_rate(outcomes),
        }
