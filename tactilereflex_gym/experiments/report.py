"""Per-trial CSV and the paper-layout markdown tables (``tab:ablation``, ``tab:pour_results``)."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tactilereflex_gym.experiments.stats import fisher_exact, format_count, format_mean_sd, format_p

ERR_NO_ROWS = "no trial rows to write to {path}"
ERR_MISSING_COLUMN = "trial row {index} lacks the column {column!r} needed for the table"

# Channel membership of the ablation configs (paper Table III); mirrors reflex.CHANNEL_SETS.
ABLATION_CHANNELS = {
    "A": ("Sy-only", True, False, False),
    "B": ("Sy+Prot.", True, False, True),
    "C": ("Sy+Rel.", True, True, False),
    "D": ("Full", True, True, True),
}


def write_csv(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """One row per trial; columns are the union of all keys in first-seen order."""
    path = Path(path)
    if not rows:
        raise ValueError(ERR_NO_ROWS.format(path=path))
    columns: list[str] = []
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _csv_value(v) for k, v in row.items()})
    return path


def read_csv(path: str | Path) -> list[dict[str, str]]:
    with Path(path).open(newline="") as fh:
        return list(csv.DictReader(fh))


def _csv_value(v: Any) -> Any:
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    return v


def _col(rows: Sequence[dict[str, Any]], column: str) -> list[Any]:
    out = []
    for i, r in enumerate(rows):
        if column not in r:
            raise KeyError(ERR_MISSING_COLUMN.format(index=i, column=column))
        out.append(r[column])
    return out


def _successes(rows: Sequence[dict[str, Any]]) -> int:
    return sum(bool(int(v)) if isinstance(v, str) else bool(v) for v in _col(rows, "success"))


def _num(rows: Sequence[dict[str, Any]], column: str) -> list[float]:
    vals = []
    for v in _col(rows, column):
        try:
            vals.append(float(v))
        except (TypeError, ValueError):
            vals.append(math.nan)
    return vals


def _opt(rows: Sequence[dict[str, Any]], column: str) -> list[float]:
    """Like :func:`_num` for a column that older CSVs may lack (shown as "—")."""
    return _num(rows, column) if all(column in r for r in rows) else []


def _check(flag: bool) -> str:
    return "✓" if flag else "✗"


def ablation_table(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown table in the layout of the paper's ``tab:ablation`` plus drop/deformation counts,
    Wilson intervals and Fisher's exact test of D against pooled A/B/C."""
    lines = [
        "| Config | Slip | Rel. | Prot. | N_slip | F_n^peak | Δe | Success [95 % Wilson] | Drops | Deformed "
        "| N_rel | N_prot | perm. set (mm) |",
        "|---|:-:|:-:|:-:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    by_cfg: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_cfg.setdefault(str(r["condition"]), []).append(r)
    for cfg in sorted(by_cfg):
        rs = by_cfg[cfg]
        name, slip, rel, prot = ABLATION_CHANNELS.get(cfg, (cfg, True, True, True))
        n = len(rs)
        lines.append(
            f"| {cfg}: {name} | {_check(slip)} | {_check(rel)} | {_check(prot)} "
            f"| {format_mean_sd(_num(rs, 'n_slip'), 1)} | {format_mean_sd(_num(rs, 'fn_peak'), 1)} "
            f"| {format_mean_sd(_num(rs, 'effort_range'), 0)} | {format_count(_successes(rs), n)} "
            f"| {sum(bool(v) for v in _num(rs, 'dropped'))}/{n} "
            f"| {sum(bool(v) for v in _num(rs, 'deformed'))}/{n} "
            f"| {format_mean_sd(_opt(rs, 'n_release'), 1)} | {format_mean_sd(_opt(rs, 'n_protect'), 1)} "
            f"| {format_mean_sd(_opt(rs, 'permanent_set_mm'), 2)} |"
        )
    lines.append("")
    if "D" in by_cfg and any(c in by_cfg for c in "ABC"):
        d = by_cfg["D"]
        pooled = [r for c in "ABC" for r in by_cfg.get(c, [])]
        kd, nd, kp, np_ = _successes(d), len(d), _successes(pooled), len(pooled)
        two = fisher_exact(kd, nd, kp, np_, "two-sided")
        one = fisher_exact(kd, nd, kp, np_, "greater")
        lines.append(
            f"Fisher exact test, D {kd}/{nd} vs pooled A/B/C {kp}/{np_}: "
            f"p = {format_p(two.p_value)} (two-sided), p = {format_p(one.p_value)} (one-sided, D better)."
        )
    return "\n".join(lines) + "\n"


POUR_CONDITIONS = ("frozen", "reflex")


def pour_table(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown table in the layout of the paper's ``tab:pour_results`` plus the privileged drift
    angle and poured volume, Wilson intervals and Fisher's exact test (reflex vs frozen)."""
    lines = [
        "| Volume | Reflex | Success [95 % Wilson] | Slip % | Δe | S_y^peak | min F_n (weaker) "
        "| max drift (°) | poured (ml) | Drops | Deformed | N_slip | N_rel | N_prot |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    volumes = sorted({float(r["volume_ml"]) for r in rows})
    fisher_lines = []
    totals = {c: [0, 0] for c in POUR_CONDITIONS}
    for vol in volumes:
        per = {c: [r for r in rows if float(r["volume_ml"]) == vol and r["condition"] == c] for c in POUR_CONDITIONS}
        for cond in POUR_CONDITIONS:
            rs = per[cond]
            if not rs:
                continue
            n, k = len(rs), _successes(rs)
            totals[cond][0] += k
            totals[cond][1] += n
            lines.append(
                f"| {vol:g} ml | {'ON' if cond == 'reflex' else 'OFF'} | {format_count(k, n)} "
                f"| {format_mean_sd(_num(rs, 'slip_pct'), 0)} | {format_mean_sd(_num(rs, 'effort_range'), 0)} "
                f"| {format_mean_sd(_num(rs, 'sy_peak'), 2)} | {format_mean_sd(_num(rs, 'fn_min_weaker'), 2)} "
                f"| {format_mean_sd(_num(rs, 'drift_max_deg'), 1)} | {format_mean_sd(_num(rs, 'water_poured_ml'), 1)} "
                f"| {sum(bool(v) for v in _num(rs, 'dropped'))}/{n} | {sum(bool(v) for v in _num(rs, 'deformed'))}/{n} "
                f"| {format_mean_sd(_opt(rs, 'n_slip'), 1)} | {format_mean_sd(_opt(rs, 'n_release'), 1)} "
                f"| {format_mean_sd(_opt(rs, 'n_protect'), 1)} |"
            )
        if per["frozen"] and per["reflex"]:
            fisher_lines.append(_fisher_line(f"{vol:g} ml", per["reflex"], per["frozen"]))
    if len(volumes) > 1 and all(totals[c][1] for c in POUR_CONDITIONS):
        pooled = {c: [r for r in rows if r["condition"] == c] for c in POUR_CONDITIONS}
        fisher_lines.append(_fisher_line("all volumes", pooled["reflex"], pooled["frozen"]))
    return "\n".join(lines + [""] + fisher_lines) + "\n"


def _fisher_line(what: str, reflex: Sequence[dict[str, Any]], frozen: Sequence[dict[str, Any]]) -> str:
    kr, nr, kf, nf = _successes(reflex), len(reflex), _successes(frozen), len(frozen)
    two = fisher_exact(kr, nr, kf, nf, "two-sided")
    one = fisher_exact(kr, nr, kf, nf, "greater")
    return (
        f"Fisher exact test ({what}), reflex {kr}/{nr} vs frozen {kf}/{nf}: "
        f"p = {format_p(two.p_value)} (two-sided), p = {format_p(one.p_value)} (one-sided, reflex better).  "
    )


def params_summary(params: Any) -> str:
    """One line naming the thresholds the trials ran with, flagging any the calibration kept at
    its base value instead of deriving (``notes["calibration"][name]["derived"]``)."""
    calib = params.notes.get("calibration", {}) if isinstance(getattr(params, "notes", None), dict) else {}
    parts = []
    for name, fmt in (("theta_s", ".3f"), ("theta_q", ".3f"), ("theta_c", ".2f"), ("f_lim", ".3g"),
                      ("f_stop", ".3g"), ("tau", "g"), ("n_min", "d")):
        value = getattr(params, name)
        derived = calib.get(name, {}).get("derived") if isinstance(calib.get(name), dict) else None
        flag = " (not derived: base value)" if derived is False else ""
        parts.append(f"{name} = {value:{fmt}}{flag}")
    return f"Thresholds ({params.source}, flow backend {params.flow_backend}): " + ", ".join(parts) + "."


def write_markdown(text: str, path: str | Path, title: str | None = None) -> Path:
    path = Path(path)
    body = (f"# {title}\n\n" if title else "") + text
    path.write_text(body)
    return path


def save_series(results: Sequence[Any], path: str | Path) -> Path:
    """All trials' time series in one ``.npz``: key ``<condition>/[<volume>ml/]trial<i>/<series>``."""
    import numpy as np

    arrays = {}
    for r in results:
        vol = "" if r.spec.volume_ml is None else f"{r.spec.volume_ml:g}ml/"
        for k, v in r.series.items():
            arrays[f"{r.spec.condition}/{vol}trial{r.spec.trial}/{k}"] = v
    path = Path(path)
    np.savez_compressed(path, **arrays)
    return path
