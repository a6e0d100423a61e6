"""The fidelity scorecard: the paper's statistics beside the simulation's, judged in or out.

Rule (:func:`judge`), the same for every row:

* a point value counts as *in* when the simulated value is within +-30 % of it (exactly equal when
  the paper's value is 0, e.g. 0/5 successes or a 0 % FPR);
* a range counts as *in* when the simulated value lies inside it (ends included); one-sided ranges
  (">= 55", "> 90x", "< 0.20") likewise;
* the simulated value is the statistic stated in the row (a mean over trials or events, a pooled
  percentile, a weakest peak, a rate k/n); a statistic the runs do not produce is *not measured*
  and counts neither in nor out.

Outputs: :func:`markdown` (summary per source, every row, then why the misses miss: the measured
diagnoses of :mod:`~tactilereflex_gym.experiments.fidelity_misses`), :func:`write_csv` and
:func:`figure` (every measured row as a dot with its s.d. against the paper's accepted interval,
normalised by the paper's value).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from tactilereflex_gym.experiments.fidelity_misses import DIAGNOSES, Diagnosis, diagnosis_for
from tactilereflex_gym.experiments.fidelity_reference import POINT_TOLERANCE, REFERENCES, SOURCES, Reference
from tactilereflex_gym.experiments.fidelity_stats import Measurement
from tactilereflex_gym.experiments.stats import wilson_interval

IN, OUT, NOT_MEASURED = "in", "out", "not measured"
NM_NO_MEASUREMENT = "no measurement of this statistic is implemented"
ERR_NO_ROWS = "the scorecard has no rows to write to {path}"

CSV_COLUMNS = (
    "key", "source", "cite", "statistic", "cup", "paper_kind", "paper_text", "paper_value", "paper_lo", "paper_hi",
    "accepted_lo", "accepted_hi", "unit", "sim_value", "sim_sd", "sim_n", "sim_k", "wilson_lo", "wilson_hi",
    "verdict", "detail", "diagnosis",
)
RULE_TEXT = (
    f"A point value of the paper counts as **in** when the simulated value is within ±{100 * POINT_TOLERANCE:.0f} % "
    "of it (equal to it when the paper's value is 0); a range (or a one-sided bound) counts as **in** when the "
    "simulated value lies inside it. The simulated value is the statistic the row names (a mean over trials or "
    "events, a pooled percentile, a weakest or strongest peak, a rate k/n). Rows the runs cannot produce are "
    "*not measured* and count neither way."
)


@dataclass(frozen=True)
class ScoreRow:
    """One statistic: the paper's side, the simulation's side, the verdict."""

    ref: Reference
    meas: Measurement
    verdict: str

    @property
    def wilson(self) -> tuple[float, float] | None:
        """95 % Wilson interval of a simulated rate (None for other statistics)."""
        m = self.meas
        if not self.ref.rate or m.k is None or m.n < 1:
            return None
        return wilson_interval(m.k, m.n)

    @property
    def diagnosis(self) -> Diagnosis | None:
        """Why this row misses, where it does and the cause is measured."""
        return diagnosis_for(self.ref.key) if self.verdict == OUT else None


def judge(ref: Reference, meas: Measurement) -> str:
    """``"in"``, ``"out"`` or ``"not measured"`` by the module's rule."""
    if not meas.measured:
        return NOT_MEASURED
    v = meas.value
    eps = 1e-9 * max(1.0, abs(v))  # float noise must not flip a boundary value (e.g. 3.0 == 0.3 * 10)
    if ref.kind == "point":
        if ref.value == 0:
            return IN if abs(v) <= eps else OUT
        return IN if abs(v - ref.value) <= POINT_TOLERANCE * abs(ref.value) + eps else OUT
    if ref.kind == "range":
        return IN if ref.lo - eps <= v <= ref.hi + eps else OUT
    if ref.kind == "at_least":
        return IN if v >= ref.lo - eps else OUT
    return IN if v < ref.hi else OUT  # "below": strictly, as printed ("p < 0.001", "< 0.20")


def build(measurements: Mapping[str, Measurement], references: Iterable[Reference] = REFERENCES) -> list[ScoreRow]:
    """One row per reference, in reference order; a reference without a measurement is not measured."""
    rows = []
    for ref in references:
        meas = measurements.get(ref.key) or Measurement(reason=NM_NO_MEASUREMENT)
        rows.append(ScoreRow(ref, meas, judge(ref, meas)))
    return rows


@dataclass(frozen=True)
class Tally:
    n_in: int
    n_measured: int
    n_not: int

    def line(self) -> str:
        pct = f" ({100 * self.n_in / self.n_measured:.0f} %)" if self.n_measured else ""
        return f"{self.n_in} in / {self.n_measured} measured{pct}, {self.n_not} not measured"


def tally(rows: Sequence[ScoreRow]) -> Tally:
    n_in = sum(r.verdict == IN for r in rows)
    n_not = sum(r.verdict == NOT_MEASURED for r in rows)
    return Tally(n_in, len(rows) - n_not, n_not)


def tally_by_source(rows: Sequence[ScoreRow]) -> dict[str, Tally]:
    """Tallies per primary source, in :data:`SOURCES` order."""
    order = list(SOURCES) + sorted({r.ref.source for r in rows} - set(SOURCES))
    return {s: tally([r for r in rows if r.ref.source == s]) for s in order if any(r.ref.source == s for r in rows)}


def summary_line(rows: Sequence[ScoreRow]) -> str:
    """``"N in / N total"``: the headline of the scorecard."""
    t = tally(rows)
    return f"Fidelity scorecard: {t.n_in} in / {t.n_measured} measured statistics ({t.n_not} not measured)"


# ---------------------------------------------------------------------- formatting
def _num(x: float, unit: str = "") -> str:
    if not math.isfinite(x):
        return "—"
    if unit == "counts":
        return f"{x:.0f}"
    if abs(x) != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
        return f"{x:.2e}"
    # three significant digits, trailing zeros kept (1.00x, not 1x: the precision is the point)
    return f"{x:#.3g}".rstrip(".") if abs(x) < 100 else f"{x:.0f}"


def _pct(x: float) -> str:
    """A fraction in per cent, with enough digits that a small non-zero rate does not read as 0."""
    v = 100.0 * x
    if v == 0 or v >= 10:
        return f"{v:.0f}"
    return f"{v:.1f}" if v >= 1 else f"{v:.2f}"


def format_sim(row: ScoreRow) -> str:
    """The simulated side as the table shows it."""
    m = row.meas
    if not m.measured:
        return "not measured"
    unit = row.ref.unit
    if row.ref.rate and m.k is not None:
        lo, hi = row.wilson
        return f"{m.k}/{m.n} = {_pct(m.value)} % [{_pct(lo)}–{_pct(hi)} %]"
    suffix = {"%": " %", "x": "×"}.get(unit, "")
    text = _num(m.value, unit) + suffix
    if math.isfinite(m.sd):
        text += f" ± {_num(m.sd, unit)}{suffix}"
    return text


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown(rows: Sequence[ScoreRow], header: str = "") -> str:
    """The whole scorecard: summary, rule, per-source tallies, every row, the not-measured list."""
    lines = ["# Fidelity scorecard: simulation vs the paper's measured statistics", ""]
    if header:
        lines += [header.rstrip(), ""]
    t = tally(rows)
    lines += [f"**{t.n_in} of {t.n_measured}** measured statistics are inside the paper's range "
              f"({t.n_not} not measured, {len(rows)} rows).", "", f"Rule: {RULE_TEXT}", "",
              "| source | in | measured | not measured |", "|---|---:|---:|---:|"]
    for source, st in tally_by_source(rows).items():
        lines.append(f"| {source} | {st.n_in} | {st.n_measured} | {st.n_not} |")
    lines.append(f"| **all** | **{t.n_in}** | **{t.n_measured}** | **{t.n_not}** |")
    lines.append("")
    for source in tally_by_source(rows):
        lines += [f"## {source}", "",
                  "| statistic | cup | paper (where) | paper | simulation | n | in/out | how it was measured |",
                  "|---|---|---|---|---|---:|---|---|"]
        for r in rows:
            if r.ref.source != source:
                continue
            verdict = {IN: "in", OUT: "**out**", NOT_MEASURED: "not measured"}[r.verdict]
            unit = "" if r.ref.unit in ("", "x", "%", "counts") else f" {r.ref.unit}"
            how = r.meas.reason if r.verdict == NOT_MEASURED else r.meas.detail
            n = str(r.meas.n) if r.meas.measured else ""
            sim = format_sim(r) + (unit if r.meas.measured and not r.ref.rate else "")
            lines.append(f"| {_cell(r.ref.statistic)} | {r.ref.cup} | {_cell(r.ref.cite)} | {_cell(r.ref.paper_text)} "
                         f"| {_cell(sim)} | {n} | {verdict} | {_cell(how)} |")
        lines.append("")
    lines += _misses(rows)
    missing = [r for r in rows if r.verdict == NOT_MEASURED]
    if missing:
        lines += ["## Not measured", ""]
        lines += [f"- `{r.ref.key}` ({r.ref.statistic}): {r.meas.reason}" for r in missing]
        lines.append("")
    return "\n".join(lines)


def _misses(rows: Sequence[ScoreRow]) -> list[str]:
    """The section that explains the out rows: each diagnosis with its rows, then the undiagnosed."""
    out = [(r.ref.key, r.diagnosis) for r in rows if r.verdict == OUT]
    if not out:
        return []
    rest = [k for k, d in out if d is None]
    lines = ["## Why the misses miss", "",
             f"{len(out) - len(rest)} of the {len(out)} misses have a measured cause "
             "(`experiments/fidelity_misses.py`)" + ("; the rest are not diagnosed yet." if rest else "."), ""]
    for diag in DIAGNOSES:
        keys = [k for k, d in out if d is diag]
        if keys:
            lines += [f"**{diag.name}** ({', '.join(f'`{k}`' for k in keys)}). {diag.text} ({diag.docs})", ""]
    if rest:
        lines += ["**Not diagnosed yet:** " + ", ".join(f"`{k}`" for k in rest) + ".", ""]
    return lines


def _csv_num(x: float | None) -> str:
    return "" if x is None or not math.isfinite(x) else f"{x:.6g}"


def write_csv(rows: Sequence[ScoreRow], path: str | Path) -> Path:
    """One line per statistic (columns :data:`CSV_COLUMNS`)."""
    path = Path(path)
    if not rows:
        raise ValueError(ERR_NO_ROWS.format(path=path))
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
        w.writeheader()
        for r in rows:
            ref, m = r.ref, r.meas
            acc_lo, acc_hi = ref.accepted
            wil = r.wilson
            w.writerow({
                "key": ref.key, "source": ref.source, "cite": ref.cite, "statistic": ref.statistic, "cup": ref.cup,
                "paper_kind": ref.kind, "paper_text": ref.paper_text, "paper_value": _csv_num(ref.value),
                "paper_lo": _csv_num(ref.lo), "paper_hi": _csv_num(ref.hi), "accepted_lo": _csv_num(acc_lo),
                "accepted_hi": _csv_num(acc_hi), "unit": ref.unit,
                "sim_value": _csv_num(m.value) if m.measured else "", "sim_sd": _csv_num(m.sd) if m.measured else "",
                "sim_n": m.n if m.measured else "", "sim_k": "" if m.k is None else m.k,
                "wilson_lo": _csv_num(wil[0]) if wil else "", "wilson_hi": _csv_num(wil[1]) if wil else "",
                "verdict": r.verdict, "detail": m.reason if r.verdict == NOT_MEASURED else m.detail,
                "diagnosis": r.diagnosis.name if r.diagnosis else "",
            })
    return path


# ---------------------------------------------------------------------- figure
FIG_CLIP = (-0.3, 3.0)
"""x range of the figure (normalised units); values beyond are drawn at the edge as arrows."""


def normalised(row: ScoreRow) -> tuple[float, float, float, float]:
    """(value, s.d., accepted lo, accepted hi) divided by the paper's scale: |value| for points,
    the larger |bound| for ranges, 1 for rates and zeros; negative statistics (theta_c) are
    mirrored so every accepted interval lies on the positive side."""
    ref, m = row.ref, row.meas
    lo, hi = ref.accepted
    anchors = [abs(x) for x in (ref.value, ref.lo, ref.hi) if x is not None]
    scale = 1.0 if ref.rate or not anchors or max(anchors) == 0 else max(anchors)
    sign = -1.0 if any(x is not None and x < 0 for x in (ref.value, ref.lo, ref.hi)) else 1.0
    a, b = sorted((sign * lo / scale, sign * hi / scale))
    sd = m.sd / scale if math.isfinite(m.sd) else 0.0
    if ref.rate:
        sd = 0.0  # the Wilson interval is drawn instead
    return sign * m.value / scale, sd, a, b


def figure(rows: Sequence[ScoreRow], path: str | Path, title: str = "") -> Path | None:
    """Dot plot of every measured statistic against the paper's accepted interval (grey bar)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    shown = [r for r in rows if r.verdict != NOT_MEASURED]
    if not shown:
        return None
    lo_clip, hi_clip = FIG_CLIP
    fig, ax = plt.subplots(figsize=(10.5, 0.19 * len(shown) + 1.2))
    labels, y = [], 0
    last_source = None
    for r in shown:
        if r.ref.source != last_source:
            if last_source is not None:
                ax.axhline(y - 0.5, color="0.8", lw=0.6)
            last_source = r.ref.source
        v, sd, a, b = normalised(r)
        ax.plot([max(a, lo_clip), min(b, hi_clip)], [y, y], color="0.75", lw=5, solid_capstyle="butt", zorder=1)
        if a == b:  # a paper value of 0 accepts only 0
            ax.plot([a], [y], "|", color="0.45", ms=9, mew=3, zorder=1)
        colour = "tab:green" if r.verdict == IN else "tab:red"
        if r.ref.rate and r.wilson is not None:
            wl, wh = r.wilson
            ax.plot([wl, wh], [y, y], color=colour, lw=1, alpha=0.6, zorder=2)
        elif sd > 0:
            ax.plot([max(v - sd, lo_clip), min(v + sd, hi_clip)], [y, y], color=colour, lw=1, alpha=0.6, zorder=2)
        if v > hi_clip:
            ax.plot([hi_clip], [y], ">", color=colour, ms=5, zorder=3)
        elif v < lo_clip:
            ax.plot([lo_clip], [y], "<", color=colour, ms=5, zorder=3)
        else:
            ax.plot([v], [y], "o", color=colour, ms=4, zorder=3)
        cup = f" [{r.ref.cup}]" if r.ref.cup else ""
        labels.append(f"{r.ref.statistic}{cup} · {r.ref.source}")
        y += 1
    ax.set_yticks(range(len(labels)))
    ax.set_yticklabels(labels, fontsize=6)
    ax.set_ylim(len(labels) - 0.5, -0.5)
    ax.set_xlim(lo_clip - 0.05, hi_clip + 0.1)
    ax.axvline(0, color="0.85", lw=0.6)
    ax.axvline(1, color="0.85", lw=0.6, ls=":")
    ax.set_xlabel("simulation / paper scale (rates as fractions; grey: the paper's accepted interval; "
                  "bars: s.d. or 95 % Wilson; arrows: off-scale)", fontsize=7)
    t = tally(rows)
    ax.set_title(title or f"Fidelity scorecard: {t.n_in} in / {t.n_measured} measured "
                          f"({t.n_not} not measured)", fontsize=9)
    # long statistic names: a fixed left margin instead of tight_layout, which would clip them
    fig.subplots_adjust(left=0.42, right=0.98, top=1 - 0.45 / fig.get_figheight(), bottom=0.7 / fig.get_figheight())
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
