"""The simulated side of the fidelity scorecard: every statistic computed from the runs alone.

Inputs (:class:`FidelityRuns`): per cup the Phase 1 calibration (its recording, the parameters it
derived, the held-out slip validation), the Exp. 2 liftoff trials run with the reflex on the fresh
thresholds, and the Phase 2 / Phase 3 trial results. :func:`measure_all` returns one
:class:`Measurement` per statistic key; a statistic the runs cannot produce comes back with a
``reason`` ("not measured"), never with a number from somewhere else. This module deliberately
does not import the paper's reference values (:mod:`.fidelity_reference`).

Definitions (docs/experiments.md, "Fidelity scorecard", lists them with the paper's):

* static frames: event ``static``, both sensors in contact, not labelled slip (the calibration's
  own selection); per-episode statistics need at least :data:`MIN_EPISODE_STATIC` of them;
* slip peaks per source: the calibration's labelled slip events grouped by the event they fell in
  (:func:`~tactilereflex_gym.experiments.phase1_calibration.separation_by_source`);
* release |dC_y|: the dips the calibration's theta_c rule looks at (:func:`release_dcy_dips`);
* liftoff response: first anti-slip firing in the env's liftoff window (:func:`liftoff_response`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tactilereflex_gym.experiments.common import TrialResult
from tactilereflex_gym.experiments.phase1_calibration import (
    liftoff_peaks,
    release_drops,
    separation_by_source,
)
from tactilereflex_gym.experiments.phase3_pour import execution_mask
from tactilereflex_gym.experiments.stats import fisher_exact, mean_sd
from tactilereflex_gym.reflex.calibration import (
    CalibrationRecording,
    SlipValidation,
    background_dcy,
    ema_max,
    release_dips,
)
from tactilereflex_gym.reflex.params import ReflexParams
from tactilereflex_gym.sim.cup import CUP_TYPES

CONFIGS = ("A", "B", "C", "D")
VOLUMES = (45.0, 90.0)
MIN_EPISODE_STATIC = 20
"""Fewest static frames for a per-episode statistic (a P95 of fewer is mostly the sample extreme)."""

NM_CUP = "the {cup} cup was not calibrated in this run (--cups {cups})"
NM_CALIBRATION_FAILED = "the {cup} cup's calibration failed: {error}"
NM_NEEDS_SOFT = " (needs the soft cup; --cups {cups})"
NM_SOFT_FAILED = " (the soft cup's calibration failed)"
NM_BOTH_CUPS = "needs both cups; this run calibrated {cups}"
NM_DESIGN = ("a design constant of the controller, not derived by the calibration: the simulation runs with "
             "ReflexParams' default, which is the paper's value, so it has no value of its own to compare")
NM_NOT_DERIVED = ("the calibration did not derive {name} ({rule}); the parameter file keeps the base value, which "
                  "is the paper's preset")
NM_NO_STATIC = "fewer than {need} static-hold frames with dual contact in any protocol episode"
NM_NO_EVENTS = "the calibration recording has no {what}"
NM_NO_TRIALS = "no {what} trials in this run{why}"
NM_NO_HELDOUT = "the calibration has no held-out split with {what}"
NM_NO_STATIC_VALIDATION = ("the saved run predates the static-hold validation of θ_s "
                           "(CupCalibration.heldout_static): rerun `tactilereflex fidelity`")
NM_NO_RESPONSE = "anti-slip never fired in the liftoff window of any of the {n} trial(s)"
NM_NO_RISE = "the effort did not rise in the liftoff window of any of the {n} trial(s)"
NM_NO_BOTH_CONTACT = "no execution frame with both sensors in contact"
NM_NO_FISHER = "needs trials of {what}"

LIFTOFF_EVENT = "liftoff"


# ---------------------------------------------------------------------- inputs and outputs
@dataclass
class CupCalibration:
    """One cup's fresh Phase 1 calibration, as the fidelity run made it."""

    cup: str
    params: ReflexParams
    recording: CalibrationRecording
    heldout: SlipValidation | None = None
    params_path: str = ""
    notes: list[str] = field(default_factory=list)
    """Warnings of the calibration (fallback rules, percentiles from few samples)."""
    heldout_static: SlipValidation | None = None
    """The held-out validation over static-hold frames only (the paper's FPR); None in runs saved before it."""


@dataclass
class FidelityRuns:
    """Everything the scorecard's simulated column is computed from."""

    cups: tuple[str, ...] = CUP_TYPES
    calibrations: dict[str, CupCalibration] = field(default_factory=dict)
    liftoff: dict[str, list[TrialResult]] = field(default_factory=dict)
    """Exp. 2: per cup, liftoff trials of the calibration env under the reflex (config D)."""
    ablation: list[TrialResult] = field(default_factory=list)
    pour: list[TrialResult] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    """Cups whose calibration raised, with the error text."""


@dataclass(frozen=True)
class Measurement:
    """One simulated statistic: ``value`` (a mean, or the statistic named in ``detail``), its s.d.
    over ``n`` samples, and for rates the count ``k`` (``value = k / n``). A non-empty ``reason``
    means not measured."""

    value: float = math.nan
    sd: float = math.nan
    n: int = 0
    k: int | None = None
    detail: str = ""
    reason: str = ""

    @property
    def measured(self) -> bool:
        return not self.reason and math.isfinite(self.value)


def missing(reason: str) -> Measurement:
    """A statistic the runs cannot produce, and why."""
    return Measurement(reason=reason)


def from_values(values: Sequence[float], detail: str = "", what: str = "values") -> Measurement:
    """Mean and s.d. (ddof = 1) of the finite ``values``; not measured when there is none."""
    clean = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not clean:
        return missing(f"no finite {what}")
    m, s = mean_sd(clean)
    # one sample has no spread: NaN, not the 0 that would read as "no variation"
    return Measurement(value=m, sd=s if len(clean) > 1 else math.nan, n=len(clean), detail=detail)


def single(value: float, n: int = 1, detail: str = "", what: str = "value") -> Measurement:
    """One number (a pooled percentile, an extreme, a ratio of means): no s.d."""
    if value is None or not math.isfinite(float(value)):
        return missing(f"no finite {what}")
    return Measurement(value=float(value), n=int(n), detail=detail)


def rate(k: int, n: int, detail: str = "") -> Measurement:
    """A proportion k / n."""
    return Measurement(value=k / n, n=int(n), k=int(k), detail=detail)


def _g(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}g}" if math.isfinite(x) else "nan"


# ---------------------------------------------------------------------- Phase 1 helpers
def static_mask(rec: CalibrationRecording) -> np.ndarray:
    """The static-hold frames the calibration's percentiles use."""
    return (rec.event == "static") & rec.in_contact.all(axis=1) & ~rec.slip_true


def episode_masks(rec: CalibrationRecording) -> list[np.ndarray]:
    """Static-frame masks of the episodes with at least MIN_EPISODE_STATIC static frames."""
    static = static_mask(rec)
    out = []
    for ep in np.unique(rec.episode):
        m = static & (rec.episode == ep)
        if m.sum() >= MIN_EPISODE_STATIC:
            out.append(m)
    return out


def release_dcy_dips(rec: CalibrationRecording, params: ReflexParams) -> tuple[np.ndarray, int]:
    """dC_y dip of each press-release as the calibration's theta_c rule sees it, and the number of
    releases whose shear never got quiet.

    The same computation as in ``calibrate_thresholds``: the background-tracked dC_y, on the frames
    of the release and the unlabelled frames after it where R3 could fire (EMA max S_y below the
    calibrated theta_q). Recomputed here because the core only keeps the dips when its rule
    succeeds (on the hard cup it falls back to another rule and the dips are lost)."""
    quiet = ema_max(rec.sy_raw, params.alpha, rec.episode) < params.theta_q
    return release_dips(rec, background_dcy(rec, params.alpha_bg), quiet)


def _calibration_rule(params: ReflexParams, name: str) -> tuple[bool, str]:
    calib = params.notes.get("calibration", {}) if isinstance(params.notes, dict) else {}
    entry = calib.get(name) if isinstance(calib, dict) else None
    if not isinstance(entry, dict):
        return False, "no calibration record in the parameter file"
    return bool(entry.get("derived", False)), str(entry.get("rule", ""))


def _threshold(cal: CupCalibration, name: str) -> Measurement:
    derived, rule = _calibration_rule(cal.params, name)
    if not derived:
        return missing(NM_NOT_DERIVED.format(name=name, rule=rule or "no rule recorded"))
    episodes = len(np.unique(cal.recording.episode))
    how = "fallback rule (press-plateau drop)" if rule.startswith("fallback") else "the calibration's rule"
    return single(getattr(cal.params, name), 1, f"one calibration over {episodes} protocol episode(s), {how}")


def _source_rows(rec: CalibrationRecording) -> dict[str, Any]:
    return {row.source: row for row in separation_by_source(rec)}


def measure_calibration(cal: CupCalibration) -> dict[str, Measurement]:
    """tab:thresholds, tab:sy_separation, the per-cup cells of tab:cross_material, Exp. 2/3."""
    cup, rec, p = cal.cup, cal.recording, cal.params
    out: dict[str, Measurement] = {}
    for name in ("theta_s", "theta_q", "theta_c", "f_lim", "f_stop"):
        out[f"thresholds/{name}/{cup}"] = _threshold(cal, name)
    out[f"thresholds/gamma/{cup}"] = missing(NM_DESIGN)
    out[f"thresholds/alpha/{cup}"] = missing(NM_DESIGN)

    static = static_mask(rec)
    eps = episode_masks(rec)
    static_sy = rec.sy_raw[static].ravel()
    per_ep_p95 = [float(np.percentile(rec.sy_raw[m].ravel(), 95)) for m in eps]
    if static_sy.size:
        pooled = float(np.percentile(static_sy, 95))
        _, sd = mean_sd(per_ep_p95)
        out[f"separation/noise_p95/{cup}"] = Measurement(
            pooled, sd if len(per_ep_p95) > 1 else math.nan, int(static_sy.size),
            detail=f"P95 over {static_sy.size} static samples (both sensors); s.d. over {len(per_ep_p95)} episodes")
        p999 = float(np.percentile(static_sy, 99.9))
        out[f"exp2/sy_p999/{cup}"] = single(p999, static_sy.size, f"P99.9 over {static_sy.size} static samples")
    else:
        pooled = math.nan
        out[f"separation/noise_p95/{cup}"] = missing(NM_NO_STATIC.format(need=1))
        out[f"exp2/sy_p999/{cup}"] = missing(NM_NO_STATIC.format(need=1))
    out[f"cross/sy_p95/{cup}"] = (from_values(per_ep_p95, f"P95 of static S_y per episode ({len(eps)} episodes)")
                                  if eps else missing(NM_NO_STATIC.format(need=MIN_EPISODE_STATIC)))

    rows = _source_rows(rec)
    for src in ("liftoff", "push"):
        row = rows.get(src)
        if row is None:
            out[f"separation/{src}_min/{cup}"] = missing(NM_NO_EVENTS.format(what=f"labelled {src} slip event"))
            out[f"separation/{src}_n/{cup}"] = single(0.0, 0, f"labelled {src} slip events in the recording")
            continue
        out[f"separation/{src}_min/{cup}"] = single(
            row.weakest, row.n_events, f"weakest of {row.n_events} {src} slip events (strongest {row.strongest:.3f})")
        out[f"separation/{src}_n/{cup}"] = single(
            float(row.n_events), row.n_events, f"labelled {src} slip events (set largely by the protocol's design)")
    lift = rows.get("liftoff")
    if lift is not None and math.isfinite(pooled) and pooled > 0:
        out[f"separation/liftoff_snr/{cup}"] = single(lift.weakest / pooled, lift.n_events,
                                                      f"{lift.weakest:.3f} / {pooled:.3f}")
    else:
        out[f"separation/liftoff_snr/{cup}"] = missing(NM_NO_EVENTS.format(what="liftoff slip event and static noise"))
    push = rows.get("push")
    if cup == "hard":
        out["exp3/push_max/hard"] = (single(push.strongest, push.n_events, f"strongest of {push.n_events} push slips")
                                     if push is not None else missing(NM_NO_EVENTS.format(what="push slip event")))

    # static F_n per (episode, sensor) and the L/R asymmetries per episode
    fn_means, fn_lr, area_lr, sy_lr = [], [], [], []
    for m in eps:
        fn = rec.fn_raw[m].mean(axis=0)
        area = rec.support[m].astype(float).mean(axis=0)
        sy = np.percentile(rec.sy_raw[m], 95, axis=0)
        fn_means += [float(fn[0]), float(fn[1])]
        fn_lr.append(float(fn.max() / max(fn.min(), 1e-12)))
        area_lr.append(float(area.max() / max(area.min(), 1e-12)))
        sy_lr.append(float(sy.max() / max(sy.min(), 1e-12)))
    if eps:
        out[f"cross/fn_static/{cup}"] = from_values(
            fn_means, f"mean static F_n per episode and sensor, range {min(fn_means):.3g}-{max(fn_means):.3g}")
        out[f"cross/fn_lr/{cup}"] = from_values(fn_lr, "per episode: larger / smaller mean static F_n")
        out[f"cross/area_lr/{cup}"] = from_values(area_lr, "per episode: larger / smaller mean contact support")
        out[f"cross/sy_lr/{cup}"] = from_values(sy_lr, "per episode: larger / smaller per-sensor P95 of static S_y")
    else:
        for k in ("fn_static", "fn_lr", "area_lr", "sy_lr"):
            out[f"cross/{k}/{cup}"] = missing(NM_NO_STATIC.format(need=MIN_EPISODE_STATIC))

    peaks = liftoff_peaks(rec)
    out[f"cross/liftoff_peak/{cup}"] = (
        from_values(peaks, f"in-contact S_y peak of each liftoff run ({peaks.size}), {peaks.min():.3f}-{peaks.max():.3f}")
        if peaks.size else missing(NM_NO_EVENTS.format(what="liftoff run")))
    dips, loud = release_dcy_dips(rec, p)
    drops = release_drops(rec)
    if dips.size:
        extra = f"; press-plateau CoP drop {drops.min():.2f} to {drops.max():.2f} px" if drops.size else ""
        out[f"cross/release_dcy/{cup}"] = from_values(
            np.abs(dips), f"|dC_y| dip per press-release as the θ_c rule sees it ({dips.size} releases, "
                          f"{loud} never quiet){extra}")
    else:
        out[f"cross/release_dcy/{cup}"] = missing(NM_NO_EVENTS.format(
            what=f"press-release with quiet shear ({loud} release(s) never quiet)"))

    ho = cal.heldout
    if ho is not None and ho.n_events:
        out[f"exp2/tpr/{cup}"] = rate(ho.detected, ho.n_events, f"held-out θ_s = {ho.theta_s:.3f}")
    else:
        out[f"exp2/tpr/{cup}"] = missing(NM_NO_HELDOUT.format(what="slip events"))
    hs = cal.heldout_static
    if hs is not None and hs.n_frames:
        quiet = (f"; over every quiet frame, the gaps after pushes and presses included: {ho.false_alarms}/{ho.n_frames}"
                 if ho is not None and ho.n_frames else "")
        out[f"exp2/fpr/{cup}"] = rate(hs.false_alarms, hs.n_frames,
                                      f"held-out θ_s = {hs.theta_s:.3f} over the held-out static-hold frames{quiet}")
    elif hs is None and ho is not None:
        out[f"exp2/fpr/{cup}"] = missing(NM_NO_STATIC_VALIDATION)
    else:
        out[f"exp2/fpr/{cup}"] = missing(NM_NO_HELDOUT.format(what="static-hold frames"))
    return out


def measure_cross(calibrations: Mapping[str, CupCalibration], per: Mapping[str, Mapping[str, Measurement]],
                  cups: Sequence[str]) -> dict[str, Measurement]:
    """The soft / hard ratios of tab:cross_material and Exp. 2's strongest-peak SNR, from the per-cup
    measurements ``per`` (:func:`measure_calibration` of each calibrated cup)."""
    out: dict[str, Measurement] = {}
    have = [c for c in CUP_TYPES if c in calibrations and c in per]
    if len(have) == 2:
        out["cross/sy_p95_ratio"] = _ratio(per, "cross/sy_p95", "soft", "hard", "mean per-episode P95, soft / hard")
        out["cross/fn_ratio"] = _ratio(per, "cross/fn_static", "hard", "soft", "mean static F_n, hard / soft")
        out["cross/release_ratio"] = _ratio(per, "cross/release_dcy", "soft", "hard", "mean |dC_y|, soft / hard")
    else:
        for k in ("cross/sy_p95_ratio", "cross/fn_ratio", "cross/release_ratio"):
            out[k] = missing(NM_BOTH_CUPS.format(cups=" ".join(cups) or "none"))
    snrs = []
    for c in have:
        row = _source_rows(calibrations[c].recording).get("liftoff")
        noise = per[c][f"separation/noise_p95/{c}"]
        if row is not None and noise.measured and noise.value > 0:
            snrs.append((row.strongest / noise.value, c))
    if snrs:
        best, cup = max(snrs)
        out["exp2/max_snr"] = single(best, len(snrs), f"largest over the {' and '.join(c for _, c in snrs)} cup: "
                                                      f"{cup}")
    else:
        out["exp2/max_snr"] = missing(NM_NO_EVENTS.format(what="liftoff slip event"))
    return out


def _ratio(per: Mapping[str, Mapping[str, Measurement]], stem: str, num: str, den: str, what: str) -> Measurement:
    a, b = per[num][f"{stem}/{num}"], per[den][f"{stem}/{den}"]
    if not (a.measured and b.measured) or b.value == 0:
        return missing(f"{stem} not measured on both cups")
    return single(a.value / b.value, min(a.n, b.n), f"{what}: {a.value:.3g} / {b.value:.3g}")


# ---------------------------------------------------------------------- Exp. 2 liftoff under the reflex
def liftoff_window(timeline: Sequence[tuple[float, float, str]]) -> tuple[float, float] | None:
    """(start, end) of the env's first liftoff event (support removed at the start)."""
    for t0, t1, event in timeline:
        if event == LIFTOFF_EVENT:
            return float(t0), float(t1)
    return None


def liftoff_response(series: Mapping[str, np.ndarray], timeline: Sequence[tuple[float, float, str]]) -> dict[str, Any]:
    """The anti-slip response to one liftoff (paper Exp. 2 and fig:liftoff_soft).

    ``latency_s``: time from the support's removal to the first cycle in the liftoff window in which
    anti-slip fired (its raised effort is sent in that cycle; resolution one control period);
    ``effort_rise``: peak sent effort in the window minus the effort sent just before liftoff;
    ``rise_time_s``: from the last cycle before the first response to the first cycle at that peak;
    ``n_responses``: anti-slip firings in the window."""
    nan = math.nan
    out: dict[str, Any] = {"liftoff_t": nan, "responded": False, "latency_s": nan, "effort_before": nan,
                           "effort_peak": nan, "effort_rise": nan, "rise_time_s": nan, "n_responses": 0,
                           "liftoff_sy_peak": nan}
    win = liftoff_window(timeline)
    t = np.asarray(series.get("t", []), float)
    if win is None or not t.size:
        return out
    t0, t1 = win
    out["liftoff_t"] = t0
    in_win = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    if not in_win.any():
        return out
    effort = np.asarray(series["effort"], float)
    fired = np.nan_to_num(np.asarray(series["fired_slip"], float), nan=0.0) > 0.5
    before = np.flatnonzero(t < t0 - 1e-9)
    e0 = float(effort[before[-1]]) if before.size else nan
    idx = np.flatnonzero(in_win & fired)
    e_peak = float(np.nanmax(effort[in_win]))
    sy = np.fmax(np.asarray(series["sy_raw_l"], float), np.asarray(series["sy_raw_r"], float))[in_win]
    out.update(effort_before=e0, effort_peak=e_peak, effort_rise=e_peak - e0, n_responses=int(idx.size),
               liftoff_sy_peak=float(np.nanmax(sy)) if np.isfinite(sy).any() else nan)
    if idx.size:
        first = int(idx[0])
        out["responded"] = True
        out["latency_s"] = float(t[first] - t0)
        at_peak = np.flatnonzero(in_win & (effort >= e_peak - 1e-9) & (np.arange(t.size) >= first))
        if e_peak > e0 and at_peak.size and first > 0:
            out["rise_time_s"] = float(t[at_peak[0]] - t[first - 1])
    return out


def _responses(trials: Sequence[TrialResult]) -> list[dict[str, Any]]:
    return [liftoff_response(r.series, r.timeline) for r in trials]


def measure_liftoff(liftoff: Mapping[str, Sequence[TrialResult]], why: str = "") -> dict[str, Measurement]:
    """Exp. 2: response latency and rate (both cups), effort rise, its time and the number of
    responses (soft cup, as in fig:liftoff_soft). ``why``: why soft-cup trials may be missing."""
    out: dict[str, Measurement] = {}
    pooled = [(c, resp) for c in CUP_TYPES for resp in _responses(liftoff.get(c, []))]
    if pooled:
        k = sum(r["responded"] for _, r in pooled)
        cups_txt = " and ".join(c for c in CUP_TYPES if liftoff.get(c))
        out["exp2/response_rate"] = rate(k, len(pooled), f"{cups_txt} cup liftoff trials under the reflex (D)")
        lat = [r["latency_s"] for _, r in pooled if r["responded"]]
        if lat:
            per_cup = "; ".join(
                f"{c} {min(v):.3f}-{max(v):.3f} s" for c in CUP_TYPES
                if (v := [r["latency_s"] for cc, r in pooled if cc == c and r["responded"]]))
            out["exp2/latency"] = from_values(lat, f"support removal to first anti-slip cycle ({per_cup})")
        else:
            out["exp2/latency"] = missing(NM_NO_RESPONSE.format(n=len(pooled)))
    else:
        out["exp2/response_rate"] = missing(NM_NO_TRIALS.format(what="liftoff", why=""))
        out["exp2/latency"] = missing(NM_NO_TRIALS.format(what="liftoff", why=""))
    soft = _responses(liftoff.get("soft", []))
    if not soft:
        for k in ("effort_rise", "rise_time", "n_responses"):
            out[f"exp2/{k}/soft"] = missing(NM_NO_TRIALS.format(what="soft-cup liftoff", why=why))
        return out
    peaks = [r["liftoff_sy_peak"] for r in soft]
    m_sy, _ = mean_sd(peaks)
    out["exp2/effort_rise/soft"] = from_values(
        [r["effort_rise"] for r in soft],
        f"peak effort in the liftoff window minus the effort before it (reflex liftoff S_y peak {_g(m_sy)})")
    times = [r["rise_time_s"] for r in soft]
    out["exp2/rise_time/soft"] = (from_values(times, "last cycle before the first response to the effort peak")
                                  if any(math.isfinite(x) for x in times) else missing(NM_NO_RISE.format(n=len(soft))))
    out["exp2/n_responses/soft"] = from_values([float(r["n_responses"]) for r in soft],
                                               "anti-slip firings in the 1 s liftoff window")
    return out


# ---------------------------------------------------------------------- Phase 2
def _metric(trials: Sequence[TrialResult], name: str) -> list[float]:
    vals = []
    for r in trials:
        v = r.metrics.get(name, math.nan)
        try:
            vals.append(float(v))
        except (TypeError, ValueError):
            vals.append(math.nan)
    return vals


def _count(trials: Sequence[TrialResult], name: str) -> int:
    return sum(bool(r.metrics.get(name, False)) for r in trials)


def measure_ablation(trials: Sequence[TrialResult], why: str = "") -> dict[str, Measurement]:
    """tab:ablation per config and the Phase 2 text (drops, release counts, Fisher test).
    ``why``: why trials may be missing (appended to the not-measured reason)."""
    out: dict[str, Measurement] = {}
    by_cfg = {c: [r for r in trials if r.spec.condition == c] for c in CONFIGS}
    for cfg, rs in by_cfg.items():
        keys = ("n_slip", "fn_peak", "effort_range", "success")
        if not rs:
            for k in keys:
                out[f"ablation/{k}/{cfg}"] = missing(NM_NO_TRIALS.format(what=f"config {cfg}", why=why))
            continue
        out[f"ablation/n_slip/{cfg}"] = from_values(_metric(rs, "n_slip"), "anti-slip firings per trial")
        out[f"ablation/fn_peak/{cfg}"] = from_values(_metric(rs, "fn_peak"), "peak EMA max F_n over HOLDING")
        out[f"ablation/effort_range/{cfg}"] = from_values(_metric(rs, "effort_range"), "max - min sent effort")
        out[f"ablation/success/{cfg}"] = rate(_count(rs, "success"), len(rs),
                                              f"deformed {_count(rs, 'deformed')}, dropped {_count(rs, 'dropped')}")
    for cfg in ("C", "D"):
        rs = by_cfg[cfg]
        out[f"ablation/n_release/{cfg}"] = (from_values(_metric(rs, "n_release"), "release firings per trial") if rs
                                            else missing(NM_NO_TRIALS.format(what=f"config {cfg}", why=why)))
    if trials:
        out["ablation/drops"] = rate(_count(trials, "dropped"), len(trials), "all configs")
    else:
        out["ablation/drops"] = missing(NM_NO_TRIALS.format(what="Phase 2", why=why))
    pooled = [r for c in "ABC" for r in by_cfg[c]]
    if by_cfg["D"] and pooled:
        kd, kp = _count(by_cfg["D"], "success"), _count(pooled, "success")
        p = fisher_exact(kd, len(by_cfg["D"]), kp, len(pooled), "two-sided").p_value
        out["ablation/fisher"] = single(p, len(trials), f"D {kd}/{len(by_cfg['D'])} vs A/B/C {kp}/{len(pooled)}, "
                                                        "two-sided")
    else:
        out["ablation/fisher"] = missing(NM_NO_FISHER.format(what="config D and A/B/C"))
    return out


# ---------------------------------------------------------------------- Phase 3
def tightening_mm(series: Mapping[str, np.ndarray]) -> float:
    """How far the sent stroke closed during the execution phase, below its value at the start (mm)."""
    ex = execution_mask(series)
    pos = np.asarray(series["position"], float)[ex]
    pos = pos[np.isfinite(pos)]
    return float(1000.0 * (pos[0] - pos.min())) if pos.size else math.nan


def lr_peak_ratio(series: Mapping[str, np.ndarray]) -> float:
    """Largest F_n dominant / weaker over execution frames with both sensors in contact (NaN if none)."""
    ex = execution_mask(series)
    fl, fr = np.asarray(series["fn_raw_l"], float), np.asarray(series["fn_raw_r"], float)
    both = ex & (series["contact_l"] == 1) & (series["contact_r"] == 1) & (np.fmin(fl, fr) > 0)
    if not both.any():
        return math.nan
    return float(np.max(np.fmax(fl, fr)[both] / np.fmin(fl, fr)[both]))


def measure_pour(trials: Sequence[TrialResult], why: str = "") -> dict[str, Measurement]:
    """tab:pour_results per volume and condition, and the Phase 3 text.
    ``why``: why trials may be missing (appended to the not-measured reason)."""
    out: dict[str, Measurement] = {}

    def sel(vol: float | None, cond: str) -> list[TrialResult]:
        return [r for r in trials if r.spec.condition == cond and (vol is None or float(r.spec.volume_ml) == vol)]

    for vol in VOLUMES:
        for cond in ("frozen", "reflex"):
            rs = sel(vol, cond)
            tag = f"{vol:g}ml/{cond}"
            keys = ["success", "slip_pct", "effort_range", "sy_peak"] + (["fn_min"] if cond == "frozen" else [])
            if not rs:
                for k in keys:
                    out[f"pour/{k}/{tag}"] = missing(NM_NO_TRIALS.format(what=f"{vol:g} ml {cond}", why=why))
                continue
            out[f"pour/success/{tag}"] = rate(
                _count(rs, "success"), len(rs),
                f"poured {mean_sd(_metric(rs, 'water_poured_ml'))[0]:.1f} ml on average, "
                f"max drift {mean_sd(_metric(rs, 'drift_max_deg'))[0]:.1f}°")
            out[f"pour/slip_pct/{tag}"] = from_values(_metric(rs, "slip_pct"), "execution frames with S_y >= θ_s")
            out[f"pour/effort_range/{tag}"] = from_values(
                _metric(rs, "effort_range"), "0 by construction for the frozen baseline" if cond == "frozen"
                else "max - min sent effort over the execution phase")
            out[f"pour/sy_peak/{tag}"] = from_values(_metric(rs, "sy_peak"), "max raw S_y over the execution phase")
            if cond == "frozen":
                out[f"pour/fn_min/{tag}"] = from_values(_metric(rs, "fn_min_weaker"),
                                                        "min raw F_n of the sensor with the lower mean")
    frozen, reflex = sel(None, "frozen"), sel(None, "reflex")
    out["pour/frozen_effort"] = (from_values(_metric(frozen, "effort_max"), "sent effort of the frozen grip, "
                                             "both volumes") if frozen
                                 else missing(NM_NO_TRIALS.format(what="frozen", why=why)))
    out["pour/reflex_effort_max"] = (from_values(_metric(reflex, "effort_max"), "peak sent effort, both volumes")
                                     if reflex else missing(NM_NO_TRIALS.format(what="reflex", why=why)))
    out["pour/tighten_mm"] = (from_values([tightening_mm(r.series) for r in reflex],
                                          "sent stroke at the start of execution minus its minimum, both volumes")
                              if reflex else missing(NM_NO_TRIALS.format(what="reflex", why=why)))
    f90 = sel(90.0, "frozen")
    if f90:
        ratios = [lr_peak_ratio(r.series) for r in f90]
        out["pour/lr_peak/90ml/frozen"] = (
            from_values(ratios, "per trial: max over dual-contact execution frames of F_n dominant / weaker")
            if any(math.isfinite(x) for x in ratios) else missing(NM_NO_BOTH_CONTACT))
    else:
        out["pour/lr_peak/90ml/frozen"] = missing(NM_NO_TRIALS.format(what="90 ml frozen", why=why))
    for vol in VOLUMES:
        rs = sel(vol, "reflex")
        out[f"pour/protect_trials/{vol:g}ml"] = (
            rate(sum(int(r.metrics.get("n_protect", 0) or 0) > 0 for r in rs), len(rs),
                 f"protect firings per trial {mean_sd(_metric(rs, 'n_protect'))[0]:.1f}")
            if rs else missing(NM_NO_TRIALS.format(what=f"{vol:g} ml reflex", why=why)))
    out["pour/drops/frozen"] = (rate(_count(frozen, "dropped"), len(frozen), "both volumes") if frozen
                                else missing(NM_NO_TRIALS.format(what="frozen", why=why)))
    if frozen and reflex:
        kr, kf = _count(reflex, "success"), _count(frozen, "success")
        p = fisher_exact(kr, len(reflex), kf, len(frozen), "two-sided").p_value
        out["pour/fisher"] = single(p, len(frozen) + len(reflex),
                                    f"reflex {kr}/{len(reflex)} vs frozen {kf}/{len(frozen)}, two-sided")
    else:
        out["pour/fisher"] = missing(NM_NO_FISHER.format(what="both conditions"))
    return out


# ---------------------------------------------------------------------- everything
def measure_all(runs: FidelityRuns) -> dict[str, Measurement]:
    """Every statistic of the scorecard, keyed like :data:`~.fidelity_reference.REFERENCES`."""
    out: dict[str, Measurement] = {}
    cups_txt = " ".join(runs.cups) or "none"
    per = {cup: measure_calibration(runs.calibrations[cup]) for cup in CUP_TYPES if cup in runs.calibrations}
    for m in per.values():
        out.update(m)
    out.update(measure_cross(runs.calibrations, per, runs.cups))
    if "soft" not in runs.cups:
        why = NM_NEEDS_SOFT.format(cups=cups_txt)
    else:
        why = NM_SOFT_FAILED if "soft" in runs.failed else ""
    out.update(measure_liftoff(runs.liftoff, why))
    out.update(measure_ablation(runs.ablation, why))
    out.update(measure_pour(runs.pour, why))
    # keys of an uncalibrated cup: say so instead of leaving them out
    for cup in CUP_TYPES:
        if cup not in runs.calibrations:
            reason = (NM_CALIBRATION_FAILED.format(cup=cup, error=runs.failed[cup]) if cup in runs.failed
                      else NM_CUP.format(cup=cup, cups=cups_txt))
            out.update({k: missing(reason) for k in _cup_keys(cup)})
    return out


def _cup_keys(cup: str) -> list[str]:
    keys = [f"thresholds/{n}/{cup}" for n in ("theta_s", "theta_q", "theta_c", "f_lim", "f_stop", "gamma", "alpha")]
    keys += [f"separation/{n}/{cup}" for n in ("noise_p95", "liftoff_min", "liftoff_snr", "liftoff_n", "push_min",
                                              "push_n")]
    keys += [f"cross/{n}/{cup}" for n in ("sy_p95", "fn_static", "liftoff_peak", "release_dcy", "fn_lr", "area_lr",
                                         "sy_lr")]
    keys += [f"exp2/{n}/{cup}" for n in ("sy_p999", "tpr", "fpr")]
    if cup == "hard":
        keys.append("exp3/push_max/hard")
    return keys
