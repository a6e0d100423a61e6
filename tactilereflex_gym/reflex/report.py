"""Human-readable calibration report: params.json, report.txt, report.md and calibration.png."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from tactilereflex_gym.reflex.calibration import CalibrationResult, SlipValidation

WARN_NO_MATPLOTLIB = "matplotlib is not installed: calibration.png was not written (pip install matplotlib)"

_ORDER = ("tau", "n_min", "theta_s", "theta_q", "theta_c", "f_lim", "f_stop")


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}%"


def _validation_line(label: str, v: SlipValidation) -> str:
    return (f"{label}: theta_s={v.theta_s:.4f}  TPR {_pct(v.tpr)} ({v.detected}/{v.n_events} slip events)  "
            f"FPR {_pct(v.fpr)} ({v.false_alarms}/{v.n_frames} non-slip frames)")


STATIC_LABEL = "held-out, static-hold frames only (the paper's FPR)"


def _validations(result: CalibrationResult, in_sample_label: str) -> list[str]:
    out = [_validation_line("held-out (rule fitted on the other split)", result.heldout)]
    if result.heldout_static is not None:
        out.append(_validation_line(STATIC_LABEL, result.heldout_static))
    return [*out, _validation_line(in_sample_label, result.insample)]


def rows(result: CalibrationResult) -> list[tuple[str, str, str, str, str, str]]:
    """(name, value, rule, percentile, samples, events) per threshold, in a fixed order."""
    out = []
    for name in _ORDER:
        d = result.derivations.get(name)
        if d is None:
            continue
        pct = "" if d.percentile is None else f"P{d.percentile:g}"
        value = f"{d.value:.4g}" + ("" if d.derived else " (kept)")
        out.append((name, value, d.rule, pct, str(d.n_samples), str(d.n_events)))
    return out


def format_text(result: CalibrationResult) -> str:
    lines = [f"TactileReflex calibration ({result.params.source})", ""]
    for name, value, rule, pct, n, ev in rows(result):
        lines.append(f"{name:8s} = {value:12s} {rule}  [{pct or '-'}; {n} samples, {ev} events]")
        for k, v in result.derivations[name].details.items():
            lines.append(f"{'':23s}{k}: {v:.4g}")
    lines += ["", *_validations(result, "in-sample (final theta_s, all labelled frames)")]
    return "\n".join(lines) + "\n"


def format_markdown(result: CalibrationResult) -> str:
    lines = [f"# TactileReflex calibration\n\n{result.params.source}\n",
             "| threshold | value | rule | percentile | samples | events |", "|---|---|---|---|---|---|"]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows(result)]
    lines += ["", "## Slip detection (theta_s)", "",
              *("- " + v for v in _validations(result, "in-sample (final theta_s)")), "",
              "![noise histograms](calibration.png)", ""]
    return "\n".join(lines)


def plot(result: CalibrationResult, path: Path) -> Path | None:
    """Noise histograms with their percentile lines and the event levels (slip peaks, dips, onsets)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        warnings.warn(WARN_NO_MATPLOTLIB, stacklevel=2)
        return None
    s, d, p = result.samples, result.derivations, result.params
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    ax = axes[0, 0]
    if result.noise:
        for i, nf in enumerate(result.noise):
            levels = np.arange(256)
            ax.step(levels, np.maximum(nf.histogram, 0.5), where="mid", label=f"sensor {i} dI noise")
        ax.axvline(p.tau, color="r", ls="--", label=f"tau = P98 = {p.tau:g}")
        ax.set_yscale("log")
        ax.set_xlim(0, max(4 * p.tau, 10))
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no pixel-noise histogram recorded", ha="center", transform=ax.transAxes)
    ax.set_title("pixel noise |I - I_ref| (no contact)")
    ax.set_xlabel("grey levels")

    ax = axes[0, 1]
    ax.hist(s["static_sy"], bins=60, color="0.6", label="static-hold S_y (noise)")
    for x, c, lab in ((p.theta_q, "g", "theta_q = P95"), (d["theta_s"].details["noise_p99_9"], "orange", "P99.9"),
                      (p.theta_s, "r", "theta_s")):
        ax.axvline(x, color=c, ls="--", label=f"{lab} = {x:.3f}")
    peaks = s.get("slip_peaks", np.array([]))
    ax.plot(peaks, np.full(peaks.size, 0.96), "kv", ms=9, transform=ax.get_xaxis_transform(), label=f"slip peaks (n={peaks.size})")
    ax.set_yscale("log")
    ax.set_xlabel("S_y raw (px/frame)")
    ax.set_title("shear: noise vs slip")
    ax.legend(fontsize=8)

    ax = axes[1, 0]
    ax.hist(s["static_fn"], bins=60, color="0.6", label="static-hold max F_n")
    ax.axvline(p.f_lim, color="r", ls="--", label=f"f_lim = P99.9 = {p.f_lim:.3g}")
    onsets = s.get("onset_fn", np.array([]))
    if onsets.size:
        ax.plot(onsets, np.full(onsets.size, 0.04), "b^", ms=9, transform=ax.get_xaxis_transform(), label="closing onsets min F_n")
        ax.axvline(p.f_stop, color="b", ls=":", label=f"f_stop = {p.f_stop:.3g}")
    ax.set_xlabel("F_n raw")
    ax.set_title("contact intensity")
    ax.legend(fontsize=8)

    ax = axes[1, 1]
    if s.get("static_dcy") is not None and s["static_dcy"].size:
        ax.hist(s["static_dcy"], bins=60, color="0.6", label="static-hold dC_y")
    dips = s.get("release_dips", np.array([]))
    if dips.size:
        ax.plot(dips, np.full(dips.size, 0.96), "mv", ms=9, transform=ax.get_xaxis_transform(), label="load-decrease dips")
    ax.axvline(p.theta_c, color="r", ls="--", label=f"theta_c = {p.theta_c:.3g} px")
    ax.set_xlabel("dC_y (px)")
    ax.set_title("centre of pressure")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_calibration(result: CalibrationResult, out_dir: str | Path) -> dict[str, Path]:
    """Write params.json, report.txt, report.md and calibration.png into ``out_dir``; their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"params": result.params.save(out_dir / "params.json")}
    paths["text"] = out_dir / "report.txt"
    paths["text"].write_text(format_text(result))
    paths["markdown"] = out_dir / "report.md"
    paths["markdown"].write_text(format_markdown(result))
    png = plot(result, out_dir / "calibration.png")
    if png is not None:
        paths["png"] = png
    return paths
