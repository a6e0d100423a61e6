"""Tables, paired statistics and the summary figure of the stress suite.

Per condition and controller: success, deformed, dropped (k/N with 95 % Wilson intervals), drift in
the grip, effort, channel firings, cost. Against the reference controller (the first one, D by
default), per condition and pooled: Fisher's exact test (one-sided: fewer deformed-or-dropped;
two-sided: success) and the exact McNemar test on the paired trials (the same seed under both
controllers), which uses the pairing Fisher's test ignores.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tactilereflex_gym.experiments.stats import (
    fisher_exact,
    format_count,
    format_mean_sd,
    format_p,
    wilson_interval,
)

ERR_PAIRING = "paired test needs the same trials under both controllers, got {a} and {b}"


def _flag(v: Any) -> bool:
    if isinstance(v, str):
        return v.strip().lower() in ("1", "true")
    return bool(v)


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def mcnemar_exact(pairs: Sequence[tuple[bool, bool]]) -> tuple[int, int, float]:
    """Exact McNemar test on paired binary outcomes ``(reference, other)``.

    Returns ``(b, c, p)``: b = pairs where only the reference has the outcome, c = only the other,
    p = one-sided P(X >= b) for X ~ Binomial(b + c, 1/2) (the other has the outcome less often)."""
    b = sum(1 for r, o in pairs if r and not o)
    c = sum(1 for r, o in pairs if o and not r)
    n = b + c
    if n == 0:
        return b, c, 1.0
    p = sum(math.comb(n, k) for k in range(b, n + 1)) / 2**n
    return b, c, min(1.0, p)


def _select(rows: Sequence[dict[str, Any]], cond: str | None, ctl: str) -> list[dict[str, Any]]:
    return sorted((r for r in rows if (cond is None or r["condition"] == cond) and r["controller"] == ctl),
                  key=lambda r: (r["condition"], int(r["trial"])))


def _pairs(ref: list[dict[str, Any]], other: list[dict[str, Any]], key: str) -> list[tuple[bool, bool]]:
    ids_r = [(r["condition"], int(r["trial"])) for r in ref]
    ids_o = [(r["condition"], int(r["trial"])) for r in other]
    if ids_r != ids_o:
        raise ValueError(ERR_PAIRING.format(a=len(ids_r), b=len(ids_o)))
    return [(_flag(a[key]), _flag(b[key])) for a, b in zip(ref, other, strict=True)]


def _count(rs: list[dict[str, Any]], key: str) -> int:
    return sum(_flag(r[key]) for r in rs)


def stress_table(rows: Sequence[dict[str, Any]], controllers: Sequence[str], conditions: Sequence[str]) -> str:
    """The markdown report: the per-condition table, then the paired comparisons with the reference."""
    head = ("| condition | controller | success [95 % Wilson] | deformed | dropped | deformed or dropped | "
            "max drift (°) | max effort | N_slip | N_prot | N_rel | N_ceil | cost |\n"
            "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    lines = []
    for cond in conditions:
        for ctl in controllers:
            rs = _select(rows, cond, ctl)
            if not rs:
                continue
            n = len(rs)
            lines.append(
                f"| {cond} | {ctl} | {format_count(_count(rs, 'success'), n)} | {_count(rs, 'deformed')}/{n} | "
                f"{_count(rs, 'dropped')}/{n} | {format_count(_count(rs, 'damaged'), n)} | "
                f"{format_mean_sd([_num(r['drift_max_deg']) for r in rs])} | "
                f"{format_mean_sd([_num(r['effort_max']) for r in rs], digits=0)} | "
                f"{format_mean_sd([_num(r['n_slip']) for r in rs], digits=0)} | "
                f"{format_mean_sd([_num(r['n_protect']) for r in rs], digits=0)} | "
                f"{format_mean_sd([_num(r['n_release']) for r in rs], digits=0)} | "
                f"{format_mean_sd([_num(r['n_ceiling']) for r in rs], digits=0)} | "
                f"{format_mean_sd([_num(r['cost_sum']) for r in rs], digits=0)} |"
            )
    text = head + "\n".join(lines) + "\n"
    if len(controllers) > 1:
        text += "\n" + comparison_table(rows, controllers, conditions)
    return text


def comparison_table(rows: Sequence[dict[str, Any]], controllers: Sequence[str], conditions: Sequence[str]) -> str:
    """Each other controller against the first, per condition and pooled over the suite."""
    ref = controllers[0]
    out = []
    for ctl in controllers[1:]:
        out.append(f"**{ctl} vs {ref}** (paired by seed). Damage = deformed or dropped; p(damage): one-sided, "
                   f"{ctl} damaged less often; p(success): Fisher two-sided. McNemar b/c: pairs where only "
                   f"{ref} / only {ctl} was damaged.\n")
        out.append("| condition | damage " + ref + " | damage " + ctl + " | Fisher p(damage) | McNemar b/c, p | "
                   "success " + ref + " | success " + ctl + " | Fisher p(success) |\n|---|---:|---:|---:|---:|---:|---:|---:|")
        for cond in [*conditions, None]:
            a, b = _select(rows, cond, ref), _select(rows, cond, ctl)
            if not a or not b:
                continue
            n1, n2 = len(b), len(a)
            dmg_a, dmg_b = _count(a, "damaged"), _count(b, "damaged")
            suc_a, suc_b = _count(a, "success"), _count(b, "success")
            p_dmg = fisher_exact(n1 - dmg_b, n1, n2 - dmg_a, n2, alternative="greater").p_value
            p_suc = fisher_exact(suc_b, n1, suc_a, n2).p_value
            mb, mc, mp = mcnemar_exact(_pairs(a, b, "damaged"))
            name = "**pooled**" if cond is None else cond
            out.append(f"| {name} | {dmg_a}/{n2} | {dmg_b}/{n1} | {format_p(p_dmg)} | {mb}/{mc}, {format_p(mp)} | "
                       f"{suc_a}/{n2} | {suc_b}/{n1} | {format_p(p_suc)} |")
        a, b = _select(rows, None, ref), _select(rows, None, ctl)
        dmg_a, dmg_b = _count(a, "damaged"), _count(b, "damaged")
        ratio = "∞" if dmg_b == 0 and dmg_a > 0 else (f"{dmg_a / dmg_b:.1f}" if dmg_b else "—")
        out.append(f"\nPooled: {ref} damaged {dmg_a}, {ctl} {dmg_b} of {len(a)} paired trials (ratio {ratio}x).\n")
    return "\n".join(out) + "\n"


COLOURS = {"D": "tab:green", "R": "tab:blue", "Rc": "tab:cyan", "Ra": "tab:purple",
           "A": "tab:red", "B": "tab:orange", "C": "tab:pink"}


def summary_figure(rows: Sequence[dict[str, Any]], controllers: Sequence[str], conditions: Sequence[str],
                   path: str | Path) -> Path:
    """Deformed-or-dropped and success rates per condition and controller, 95 % Wilson error bars."""
    from tactilereflex_gym.experiments.plots import _pyplot, _save

    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(max(8.0, 0.7 * len(conditions) + 2), 6.5), sharex=True)
    width = 0.8 / max(1, len(controllers))
    for ax, key, label in ((axes[0], "damaged", "deformed or dropped"), (axes[1], "success", "success")):
        for j, ctl in enumerate(controllers):
            xs, ys, lo, hi = [], [], [], []
            for i, cond in enumerate(conditions):
                rs = _select(rows, cond, ctl)
                if not rs:
                    continue
                k, n = _count(rs, key), len(rs)
                lw, up = wilson_interval(k, n)
                xs.append(i + (j - (len(controllers) - 1) / 2) * width)
                ys.append(k / n)
                lo.append(k / n - lw)
                hi.append(up - k / n)
            ax.bar(xs, ys, width=width, color=COLOURS.get(ctl, None), label=ctl, yerr=[lo, hi], capsize=2,
                   error_kw={"elinewidth": 0.8})
        ax.set_ylabel(label)
        ax.set_ylim(0, 1.05)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(ncol=len(controllers))
    axes[1].set_xticks(range(len(conditions)))
    axes[1].set_xticklabels(conditions, rotation=45, ha="right")
    return _save(plt, fig, path, "Stress suite: per condition, 95 % Wilson intervals")
