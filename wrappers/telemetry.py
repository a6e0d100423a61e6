"""Per-step reflex telemetry of an episode: flat rows from ``info["reflex"]``, written as CSV.

Columns: every scalar of ``info["reflex"]``; pairs split into ``policy_p``/``policy_e``,
``sent_p``/``sent_e``, ``measured_p``/``measured_e``, ``slip_l``/``slip_r``; the proxies dict merged
in (``fn_raw_l``, ``sy_raw_r``, ...); ``fired`` as a ``|``-joined string plus 0/1 columns
``fired_slip``/``fired_release``/``fired_protect``; booleans as 0/1; undefined values empty (NaN).
Chosen scalar keys of the env's own ``info`` (``extra_info_keys``) are added with an ``env_`` prefix.
A sidecar ``<name>.meta.json`` keeps the reflex parameters, so a plot can draw the thresholds.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tactilereflex_gym.reflex import ReflexParams

ERR_NO_REFLEX = (
    "info has no 'reflex' entry: record the info returned by step() of a TactileReflexWrapper "
    "(or FrozenEffortWrapper), not of the bare env"
)
ERR_EMPTY = "no telemetry rows to write: call record(info) after each step first"
ERR_NO_FILE = "telemetry file {path} does not exist"

CHANNEL_NAMES = ("slip", "release", "protect")
_PAIRS = {
    "policy_cmd": ("policy_p", "policy_e"),
    "sent_cmd": ("sent_p", "sent_e"),
    "measured": ("measured_p", "measured_e"),
    "slip": ("slip_l", "slip_r"),
}
DEFAULT_EXTRA_INFO_KEYS = (
    "time",
    "event",
    "slip_speed",
    "drift_angle_deg",
    "permanent_set_mm",
    "deformed",
    "dropped",
    "water_poured_ml",
    "pad_normal_force",
)


def meta_path(path: str | Path) -> Path:
    """The sidecar metadata file of a telemetry CSV."""
    path = Path(path)
    return path.with_name(path.stem + ".meta.json")


def _scalar(value: Any) -> Any:
    if value is None:
        return math.nan
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def flatten_reflex_info(reflex: Mapping[str, Any]) -> dict[str, Any]:
    """One flat row (str -> number or str) of an ``info["reflex"]`` dict."""
    row: dict[str, Any] = {}
    for key, value in reflex.items():
        if key in _PAIRS:
            a, b = _PAIRS[key]
            row[a], row[b] = _scalar(value[0]), _scalar(value[1])
        elif key == "fired":
            fired = tuple(value)
            row["fired"] = "|".join(fired)
            for name in CHANNEL_NAMES:
                row[f"fired_{name}"] = int(name in fired)
        elif isinstance(value, Mapping):
            for sub, v in value.items():
                row[sub if sub not in reflex else f"{key}_{sub}"] = _scalar(v)
        elif isinstance(value, (tuple, list, np.ndarray)):
            for i, v in enumerate(np.asarray(value).ravel().tolist()):
                row[f"{key}_{i}"] = _scalar(v)
        else:
            row[key] = _scalar(value)
    return row


class TelemetryRecorder:
    """Collects one row per step from ``info["reflex"]`` and writes the episode as CSV.

    >>> rec = TelemetryRecorder(params=env.params)
    >>> obs, info = env.reset(seed=0)
    >>> for _ in range(n):
    ...     obs, r, term, trunc, info = env.step(policy(obs))
    ...     rec.record(info)
    >>> rec.to_csv("runs/ep0.csv")
    """

    def __init__(
        self,
        params: ReflexParams | None = None,
        extra_info_keys: Sequence[str] = DEFAULT_EXTRA_INFO_KEYS,
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        self.params = params
        self.extra_info_keys = tuple(extra_info_keys)
        self.metadata = dict(metadata or {})
        self.rows: list[dict[str, Any]] = []

    def clear(self) -> None:
        """Forget the rows (start a new episode)."""
        self.rows = []

    def record(self, info: Mapping[str, Any]) -> dict[str, Any]:
        """Append the row of one step's ``info`` (must carry ``info["reflex"]``); returns it."""
        if "reflex" not in info:
            raise KeyError(ERR_NO_REFLEX)
        row = flatten_reflex_info(info["reflex"])
        for key in self.extra_info_keys:
            if key not in info:
                continue
            value = info[key]
            if isinstance(value, (tuple, list, np.ndarray)):
                for i, v in enumerate(np.asarray(value).ravel().tolist()):
                    row[f"env_{key}_{i}"] = _scalar(v)
            elif isinstance(value, (str, int, float, bool, np.generic)) or value is None:
                row[f"env_{key}"] = _scalar(value)
        self.rows.append(row)
        return row

    def columns(self) -> list[str]:
        """Union of the rows' keys in first-seen order."""
        seen: dict[str, None] = {}
        for row in self.rows:
            for key in row:
                seen.setdefault(key, None)
        return list(seen)

    def as_arrays(self) -> dict[str, np.ndarray]:
        """Column name -> array (float where every value is numeric, else str)."""
        return _columns_to_arrays(self.columns(), self.rows)

    def to_csv(self, path: str | Path) -> Path:
        """Write the rows to ``path`` (CSV) and the parameters to the sidecar ``.meta.json``."""
        if not self.rows:
            raise ValueError(ERR_EMPTY)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        columns = self.columns()
        with path.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=columns, restval="")
            writer.writeheader()
            for row in self.rows:
                writer.writerow({k: _csv_cell(v) for k, v in row.items()})
        meta = dict(self.metadata)
        meta["n_rows"] = len(self.rows)
        if self.params is not None:
            meta["params"] = self.params.to_dict()
        meta_path(path).write_text(json.dumps(meta, indent=2, default=str) + "\n")
        return path


def _csv_cell(value: Any) -> Any:
    if isinstance(value, float) and math.isnan(value):
        return ""
    return value


def _parse(cell: str) -> Any:
    if cell == "":
        return math.nan
    try:
        return float(cell)
    except ValueError:
        return cell


def _columns_to_arrays(columns: Iterable[str], rows: Sequence[Mapping[str, Any]]) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for col in columns:
        values = [row.get(col, math.nan) for row in rows]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            out[col] = np.asarray(values, dtype=float)
        else:
            out[col] = np.asarray(["" if isinstance(v, float) and math.isnan(v) else str(v) for v in values])
    return out


def read_telemetry(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a telemetry CSV back: (column -> array, metadata dict; empty without sidecar)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(ERR_NO_FILE.format(path=path))
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        rows = [{k: _parse(v) for k, v in r.items()} for r in reader]
        columns = list(reader.fieldnames or [])
    meta_file = meta_path(path)
    meta = json.loads(meta_file.read_text()) if meta_file.is_file() else {}
    return _columns_to_arrays(columns, rows), meta
