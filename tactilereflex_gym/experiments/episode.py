"""Per-step recording of one trial: the reflex telemetry (``info["reflex"]``) and the privileged
simulator state, as flat numpy time series that the metrics, figures and CSV are computed from.

Missing values are recorded as NaN, never as 0, so a channel the wrapper did not report cannot
masquerade as "no slip" or "no force" in the metrics.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from tactilereflex_gym.reflex.record import as_float as _num
from tactilereflex_gym.reflex.record import as_pair as _pair

STATE_CODES = {"IDLE": 0, "CLOSING": 1, "HOLDING": 2, "FROZEN": 3, "OFF": 4}
"""Integer codes of the wrapper's state labels in the ``state`` series (-1: unknown / not reported).
FROZEN is the frozen-effort baseline after its hold; OFF a disabled (pass-through) reflex."""

# series name -> candidate keys in the flattened info["reflex"] (first present wins). The
# wrapper logs the proxies under "proxies" with these very names; the bare ReflexCommand.to_dict()
# spellings (left_fn_raw, ...) are accepted too so that other telemetry sources can be recorded.
_PROXY_SERIES: dict[str, tuple[str, ...]] = {
    "fn_raw_l": ("left_fn_raw",),
    "fn_raw_r": ("right_fn_raw",),
    "sy_raw_l": ("left_sy_raw",),
    "sy_raw_r": ("right_sy_raw",),
    "contact_l": ("left_in_contact",),
    "contact_r": ("right_in_contact",),
    "support_l": ("left_support",),
    "support_r": ("right_support",),
    "fn_ema_max": (),
    "sy_ema_max": (),
    "cop_y_mean": (),
}
_REFLEX_KEYS: dict[str, tuple[str, ...]] = {
    **{
        name: (f"proxies_{name}", name, *alts, *(f"proxies_{a}" for a in alts))
        for name, alts in _PROXY_SERIES.items()
    },
    "dcy": ("dcy",),
    "cop_ref": ("cop_ref",),
    "p_hold": ("p_hold",),
    "n_slip": ("n_slip",),
    "n_protect": ("n_protect",),
    "n_ceiling": ("n_ceiling",),
    "n_release": ("n_release",),
    "n_frozen_slip": ("n_frozen_slip",),
}

_INFO_KEYS = (
    "drift_angle_deg",
    "permanent_set_mm",
    "deformed",
    "dropped",
    "water_poured_ml",
    "water_spilled_ml",
    "water_remaining_ml",
    "slip_speed",
    "physics_unstable",
    "cost",
)
_COST_TERMS = ("force", "slip", "contact")
"""Terms of ``info["cost_terms"]`` (the reflex wrapper's safety cost) recorded as ``cost_<term>``."""


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings (and objects with ``to_dict``) flattened with ``_``-joined keys."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if hasattr(v, "to_dict") and callable(v.to_dict):
            v = v.to_dict()
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "_"))
        else:
            out[key] = v
    return out



def _state_code(v: Any) -> int:
    if v is None:
        return -1
    name = getattr(v, "name", None) or str(v).split(".")[-1]
    return STATE_CODES.get(name.upper(), -1)


class EpisodeRecorder:
    """Append one row per env step; :meth:`arrays` returns the time series."""

    def __init__(self) -> None:
        self.rows: list[dict[str, float]] = []

    def record(self, info: Mapping[str, Any], action: np.ndarray | None = None) -> dict[str, float]:
        reflex = info.get("reflex")
        flat = flatten(reflex) if isinstance(reflex, Mapping) else {}
        # the env's simulated clock is authoritative; the wrapper's step count / control_hz is a fallback
        row: dict[str, float] = {"t": _num(info.get("time", flat.get("t")))}
        for name, keys in _REFLEX_KEYS.items():
            row[name] = next((_num(flat[k]) for k in keys if k in flat), math.nan)
        sent = reflex.get("sent_cmd") if isinstance(reflex, Mapping) else None
        if sent is None and action is not None and len(action) >= 8:
            sent = (action[6], action[7])
        row["position"], row["effort"] = _pair(sent)
        policy = reflex.get("policy_cmd") if isinstance(reflex, Mapping) else None
        row["policy_position"], row["policy_effort"] = _pair(policy)
        row["state"] = float(_state_code(reflex.get("state") if isinstance(reflex, Mapping) else None))
        fired = reflex.get("fired", ()) if isinstance(reflex, Mapping) else ()
        fired = tuple(fired or ())
        for ch in ("slip", "release", "protect"):
            row[f"fired_{ch}"] = float(ch in fired)
        row["intervened"] = _num(flat.get("intervened", math.nan))
        row["fault"] = float(bool(flat.get("fault"))) if "fault" in flat else math.nan
        measured = reflex.get("measured") if isinstance(reflex, Mapping) else None
        row["measured_position"], row["measured_effort"] = _pair(measured)
        for k in _INFO_KEYS:
            row[k] = _num(info.get(k))
        row["pad_fn_l"], row["pad_fn_r"] = _pair(info.get("pad_normal_force"))
        terms = info.get("cost_terms")
        for term in _COST_TERMS:
            row[f"cost_{term}"] = _num(terms.get(term)) if isinstance(terms, Mapping) else math.nan
        self.rows.append(row)
        return row

    def __len__(self) -> int:
        return len(self.rows)

    def arrays(self) -> dict[str, np.ndarray]:
        if not self.rows:
            return {}
        keys = list(self.rows[0])
        return {k: np.array([r.get(k, math.nan) for r in self.rows], dtype=float) for k in keys}


def gated_slip(series: Mapping[str, np.ndarray], theta_s: float) -> np.ndarray:
    """Per-frame slip flag of eq. (slip_detect): a sensor in contact with raw S_y >= theta_s.

    Frames whose proxies are missing (NaN) count as slip: an unobserved frame must not look safe.
    """
    flags = []
    for side in ("l", "r"):
        sy = series[f"sy_raw_{side}"]
        contact = series.get(f"contact_{side}")
        gate = np.ones_like(sy, bool) if contact is None else ~(contact == 0)
        flags.append(np.where(np.isnan(sy), True, (sy >= theta_s) & gate))
    return flags[0] | flags[1]
