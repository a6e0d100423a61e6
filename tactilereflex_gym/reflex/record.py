"""What the grasp supervisor logs per cycle: the flat proxy fields of a reading and the episode counters."""

from __future__ import annotations

import math
from typing import Any

from tactilereflex_gym.reflex.proxies import ProxyReading

PROXY_FIELDS = (
    "fn_raw_l", "fn_raw_r", "fn_ema_max", "sy_raw_l", "sy_raw_r", "sy_ema_max", "cop_y_l", "cop_y_r",
    "cop_y_mean", "support_l", "support_r", "contact_l", "contact_r", "dual_contact",
)  # fmt: skip
"""Keys of :func:`proxy_fields` (``info["reflex"]["proxies"]``, telemetry columns)."""


def proxy_fields(reading: ProxyReading | None) -> dict[str, Any]:
    """Flat per-sensor proxy values of ``reading`` (``_l``/``_r`` suffixes; None where undefined).

    The compact view the supervisor logs each cycle; ``ProxyReading.to_dict`` is the full dump.
    """
    if reading is None:
        out: dict[str, Any] = dict.fromkeys(PROXY_FIELDS)
        out.update(support_l=0, support_r=0, contact_l=False, contact_r=False, dual_contact=False)
        return out
    left, right = reading.left, reading.right
    return {
        "fn_raw_l": float(left.fn_raw),
        "fn_raw_r": float(right.fn_raw),
        "fn_ema_max": float(reading.fn_ema_max),
        "sy_raw_l": float(left.sy_raw),
        "sy_raw_r": float(right.sy_raw),
        "sy_ema_max": float(reading.sy_ema_max),
        "cop_y_l": None if left.cop is None else float(left.cop[1]),
        "cop_y_r": None if right.cop is None else float(right.cop[1]),
        "cop_y_mean": None if reading.cop_y_mean is None else float(reading.cop_y_mean),
        "support_l": int(left.support),
        "support_r": int(right.support),
        "contact_l": bool(left.in_contact),
        "contact_r": bool(right.in_contact),
        "dual_contact": bool(reading.dual_contact),
    }


class EpisodeCounters:
    """Counts since the episode's reset: firings per channel, slip frames, faults, interventions,
    the peak raw F_n and the sent effort's range over grasping cycles."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.values: dict[str, Any] = {
            "n_steps": 0,
            "n_slip": 0,
            "n_release": 0,
            "n_protect": 0,
            "n_ceiling": 0,
            "n_slip_frames": 0,
            "n_frozen_slip": 0,
            "n_faults": 0,
            "n_interventions": 0,
            "fn_peak": None,
            "effort_min": None,
            "effort_max": None,
        }

    def count(
        self,
        *,
        fired: tuple[str, ...],
        slip: tuple[bool, bool],
        frozen_slip: bool,
        faulted: bool,
        intervened: bool,
        proxies: dict[str, Any],
        grasp_effort: float | None,
    ) -> dict[str, Any]:
        """Add one cycle; ``grasp_effort`` is the sent effort of a grasping cycle (else None).
        Returns a copy of the counters after it."""
        k = self.values
        k["n_steps"] += 1
        k["n_slip"] += "slip" in fired
        k["n_release"] += "release" in fired
        k["n_protect"] += "protect" in fired
        k["n_ceiling"] += "ceiling" in fired  # the improved controller's image-independent ceiling
        k["n_slip_frames"] += any(slip)
        k["n_frozen_slip"] += frozen_slip
        k["n_faults"] += faulted
        k["n_interventions"] += intervened
        fns = [v for v in (proxies["fn_raw_l"], proxies["fn_raw_r"], k["fn_peak"]) if v is not None]
        k["fn_peak"] = max(fns) if fns else None
        if grasp_effort is not None:
            e = grasp_effort
            k["effort_min"] = e if k["effort_min"] is None else min(k["effort_min"], e)
            k["effort_max"] = e if k["effort_max"] is None else max(k["effort_max"], e)
        return dict(k)


def as_float(v: Any) -> float:
    """``float(v)``, NaN for None or anything that is not a number (a record's missing value)."""
    if v is None:
        return math.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def as_pair(v: Any) -> tuple[float, float]:
    """Two floats from a (position, effort)-like pair, (NaN, NaN) when ``v`` is not one."""
    try:
        a, b = v
        return as_float(a), as_float(b)
    except (TypeError, ValueError):
        return math.nan, math.nan
