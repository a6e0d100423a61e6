"""The paper's measured statistics, as printed, with the table or section each one comes from.

These numbers were measured on the real MC-Tac sensors and the Piper. They are the *reference*
side of the fidelity scorecard (:mod:`tactilereflex_gym.experiments.scorecard`) and nothing else:
no simulated value, threshold or parameter is ever taken from here (the statistics module
:mod:`tactilereflex_gym.experiments.fidelity_stats` does not import this module, and a test checks
that the simulated column does not change when these values do).

Each :class:`Reference` is one number of the paper, of one of four kinds:

* ``point``: a single value (``value``); the simulation is *in* within +-30 % of it (exactly 0 when
  the paper's value is 0);
* ``range``: ``lo``-``hi`` as printed; *in* when the simulated value lies inside (inclusive);
* ``at_least`` / ``below``: one-sided ranges ("exceeded 90x", ">= 55", "< 0.20").

``rate`` marks proportions (successes over trials, TPR, FPR): their simulated side carries a
Wilson interval. Keys are ``<group>/<statistic>[/<cup, config, volume, condition>]`` and must match
the keys :func:`~tactilereflex_gym.experiments.fidelity_stats.measure_all` returns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tactilereflex_gym.reflex.params import PAPER_TABLE_V

ERR_KIND = "reference {key!r}: unknown kind {kind!r} (choose from {choices})"
ERR_BOUNDS = "reference {key!r}: kind {kind!r} needs {needs}"
ERR_DUPLICATE = "duplicate reference key {key!r}"

KINDS = ("point", "range", "at_least", "below")
POINT_TOLERANCE = 0.30
"""Relative tolerance of a point value (the issue's rule: within +-30 %)."""

SOURCES = (
    "tab:thresholds",
    "tab:sy_separation",
    "tab:cross_material",
    "Exp. 2",
    "Exp. 3",
    "tab:ablation",
    "Phase 2 text",
    "tab:pour_results",
    "Phase 3 text",
)
"""Primary sources in scorecard order (the summary is given per source)."""


@dataclass(frozen=True)
class Reference:
    """One statistic the paper reports."""

    key: str
    statistic: str
    """What is measured, in words."""
    source: str
    """Primary source (one of :data:`SOURCES`): the table, or the section whose text gives it."""
    cite: str
    """Every place of the paper that states the number (table labels, Exp. / Sec. text)."""
    kind: str
    paper_text: str
    """The value as the paper prints it."""
    value: float | None = None
    lo: float | None = None
    hi: float | None = None
    unit: str = ""
    rate: bool = False
    cup: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(ERR_KIND.format(key=self.key, kind=self.kind, choices=KINDS))
        needs = {"point": ("value",), "range": ("lo", "hi"), "at_least": ("lo",), "below": ("hi",)}[self.kind]
        if any(getattr(self, n) is None or not math.isfinite(getattr(self, n)) for n in needs):
            raise ValueError(ERR_BOUNDS.format(key=self.key, kind=self.kind, needs=" and ".join(needs)))

    @property
    def accepted(self) -> tuple[float, float]:
        """The interval of simulated values that count as *in* (for the figure and the CSV)."""
        if self.kind == "point":
            half = POINT_TOLERANCE * abs(self.value)
            return self.value - half, self.value + half
        if self.kind == "range":
            return self.lo, self.hi
        if self.kind == "at_least":
            return self.lo, math.inf
        return -math.inf, self.hi


def _pt(key, statistic, source, cite, value, text, **kw) -> Reference:
    return Reference(key, statistic, source, cite, "point", text, value=value, **kw)


def _rg(key, statistic, source, cite, lo, hi, text, **kw) -> Reference:
    return Reference(key, statistic, source, cite, "range", text, lo=lo, hi=hi, **kw)


def _rate(key, statistic, source, cite, k, n, **kw) -> Reference:
    return _pt(key, statistic, source, cite, k / n, f"{k}/{n}", rate=True, **kw)


def _build() -> list[Reference]:
    refs: list[Reference] = []
    add = refs.append
    thr = "tab:thresholds"
    # --- tab:thresholds (Sec. III-C; repeated at the start of Sec. IV)
    for cup, th in PAPER_TABLE_V.items():
        ts, tq, tc, fl, fs = (th[k] for k in ("theta_s", "theta_q", "theta_c", "f_lim", "f_stop"))
        add(_pt(f"thresholds/theta_s/{cup}", "slip threshold θ_s", thr, "tab:thresholds; Exp. 2", ts, f"{ts:.2f}",
                cup=cup, unit="px/frame"))
        add(_pt(f"thresholds/theta_q/{cup}", "quiet-shear threshold θ_q", thr, "tab:thresholds; Exp. 1", tq,
                f"{tq:.2f}", cup=cup, unit="px/frame"))
        add(_pt(f"thresholds/theta_c/{cup}", "CoP-decrease threshold θ_c", thr, "tab:thresholds; Exp. 3", tc,
                f"{tc:.1f} px", cup=cup, unit="px"))
        add(_pt(f"thresholds/f_lim/{cup}", "protection limit F_lim", thr, "tab:thresholds; Exp. 1", fl, f"{fl:g}",
                cup=cup))
        add(_pt(f"thresholds/f_stop/{cup}", "grasp-stop threshold F_stop", thr, "tab:thresholds", fs, f"{fs:g}",
                cup=cup))
        add(_pt(f"thresholds/gamma/{cup}", "weight exponent γ", thr, "tab:thresholds", 1.5, "1.5", cup=cup))
        add(_pt(f"thresholds/alpha/{cup}", "EMA coefficient α", thr, "tab:thresholds", 0.3, "0.3", cup=cup))

    # --- tab:sy_separation (Exp. 1 noise, Exp. 2 liftoff, Exp. 3 push)
    sep = "tab:sy_separation"
    for cup, p95, (lmin, lsnr, ln), (pmin, pn_kind, pn) in (
        ("soft", 0.112, (0.429, 3.8, 11), (0.207, "at_least", 55)),
        ("hard", 0.083, (0.204, 2.4, 7), (0.201, "point", 45)),
    ):
        add(_pt(f"separation/noise_p95/{cup}", "static-hold S_y noise P95 (pooled)", sep, "tab:sy_separation; Exp. 1",
                p95, f"{p95:.3f}", cup=cup, unit="px/frame"))
        add(_pt(f"separation/liftoff_min/{cup}", "weakest liftoff slip peak", sep, "tab:sy_separation; Exp. 2",
                lmin, f"{lmin:.3f}", cup=cup, unit="px/frame"))
        add(_pt(f"separation/liftoff_snr/{cup}", "liftoff SNR (weakest slip / noise P95)", sep,
                "tab:sy_separation; Exp. 2", lsnr, f"{lsnr:.1f}x", cup=cup, unit="x"))
        add(_pt(f"separation/liftoff_n/{cup}", "liftoff slip events (N)", sep, "tab:sy_separation", ln, str(ln),
                cup=cup))
        add(_pt(f"separation/push_min/{cup}", "weakest push slip peak", sep, "tab:sy_separation; Exp. 2; Exp. 3",
                pmin, f"{pmin:.3f}", cup=cup, unit="px/frame"))
        if pn_kind == "at_least":
            add(Reference(f"separation/push_n/{cup}", "push slip events (N)", sep, "tab:sy_separation", "at_least",
                          f">={pn}", lo=float(pn), cup=cup))
        else:
            add(_pt(f"separation/push_n/{cup}", "push slip events (N)", sep, "tab:sy_separation; Exp. 3", pn,
                    str(pn), cup=cup))

    # --- tab:cross_material (Exp. 1 noise, Exp. 2/3 events, L/R asymmetry)
    cm = "tab:cross_material"
    add(_rg("cross/sy_p95/soft", "static S_y noise P95 per trial", cm, "tab:cross_material; Exp. 1", 0.08, 0.11,
            ".08-.11", cup="soft", unit="px/frame"))
    # printed ".08-.08", "~0.08" in the Exp. 1 text: a point value, not a zero-width range
    add(_pt("cross/sy_p95/hard", "static S_y noise P95 per trial", cm, "tab:cross_material; Exp. 1", 0.08,
            ".08-.08 (~0.08)", cup="hard", unit="px/frame"))
    add(_pt("cross/sy_p95_ratio", "S_y noise P95 soft / hard", cm, "tab:cross_material; Exp. 1", 1.0, "~1x",
            unit="x"))
    add(_rg("cross/fn_static/soft", "static F_n per trial and sensor", cm, "tab:cross_material; Exp. 1", 2.0, 27.0,
            "2-27", cup="soft"))
    add(_rg("cross/fn_static/hard", "static F_n per trial and sensor", cm, "tab:cross_material; Exp. 1", 18.0, 89.0,
            "18-89", cup="hard"))
    add(_rg("cross/fn_ratio", "static F_n hard / soft", cm, "tab:cross_material; Exp. 1", 3.0, 4.0, "3-4x",
            unit="x"))
    add(_rg("cross/liftoff_peak/soft", "liftoff S_y peak", cm, "tab:cross_material; Exp. 2", 0.43, 0.77,
            "0.43-0.77", cup="soft", unit="px/frame"))
    add(_rg("cross/liftoff_peak/hard", "liftoff S_y peak", cm, "tab:cross_material; Exp. 2", 0.20, 0.63,
            "0.20-0.63", cup="hard", unit="px/frame"))
    add(_rg("cross/release_dcy/soft", "press-release |ΔC_y|", cm, "tab:cross_material; Exp. 3", 10.0, 29.0,
            "10-29 px", cup="soft", unit="px"))
    add(_rg("cross/release_dcy/hard", "press-release |ΔC_y|", cm, "tab:cross_material; Exp. 3", 3.0, 3.6,
            "3.0-3.6 px", cup="hard", unit="px"))
    add(_rg("cross/release_ratio", "press-release |ΔC_y| soft / hard", cm, "tab:cross_material; Exp. 3", 3.0, 8.0,
            "3-8x", unit="x"))
    add(_rg("cross/fn_lr/soft", "static F_n L/R (dominant / non-dominant)", cm, "tab:cross_material; Exp. 1", 7.0,
            10.0, "7-10x", cup="soft", unit="x"))
    add(_rg("cross/fn_lr/hard", "static F_n L/R (dominant / non-dominant)", cm, "tab:cross_material", 3.0, 4.0,
            "3-4x", cup="hard", unit="x"))
    add(_rg("cross/area_lr/soft", "contact area L/R (dominant / non-dominant)", cm, "tab:cross_material", 6.0, 8.0,
            "6-8x", cup="soft", unit="x"))
    add(_rg("cross/area_lr/hard", "contact area L/R (dominant / non-dominant)", cm, "tab:cross_material", 2.0, 3.0,
            "2-3x", cup="hard", unit="x"))
    add(_pt("cross/sy_lr/soft", "S_y noise P95 L/R", cm, "tab:cross_material", 1.0, "~1x", cup="soft", unit="x"))
    add(_pt("cross/sy_lr/hard", "S_y noise P95 L/R", cm, "tab:cross_material", 1.0, "~1x", cup="hard", unit="x"))

    # --- Exp. 2 text (Sec. IV-A.2) and the liftoff figure
    e2 = "Exp. 2"
    for cup in ("soft", "hard"):
        add(Reference(f"exp2/sy_p999/{cup}", "P99.9 of static S_y (noise ceiling)", e2, "Exp. 2", "below", "< 0.20",
                      hi=0.20, cup=cup, unit="px/frame"))
        add(_pt(f"exp2/tpr/{cup}", "θ_s true-positive rate (held-out slip events)", e2,
                "Exp. 2; tab:sy_separation caption", 1.0, "100 %", rate=True, cup=cup))
        add(_pt(f"exp2/fpr/{cup}", "θ_s false-positive rate (held-out static frames)", e2,
                "Exp. 2; tab:sy_separation caption", 0.0, "0 %", rate=True, cup=cup))
    add(_pt("exp2/max_snr", "strongest liftoff peak / noise P95 (both cups)", e2, "Exp. 2", 6.9, "6.9x", unit="x"))
    add(_rg("exp2/latency", "anti-slip response after liftoff (both cups)", e2, "Exp. 2", 0.170, 0.340,
            "~170-340 ms", unit="s"))
    add(_pt("exp2/response_rate", "liftoff trials with an anti-slip response (both cups)", e2, "Exp. 2", 1.0,
            "every trial", rate=True))
    add(_pt("exp2/effort_rise/soft", "effort rise at liftoff (1200 -> 2100)", e2, "fig:liftoff_soft", 900.0,
            "+900 (1200 -> 2100)", cup="soft", unit="counts"))
    add(_pt("exp2/rise_time/soft", "time of that effort rise", e2, "fig:liftoff_soft", 0.34, "~0.34 s", cup="soft",
            unit="s"))
    add(_pt("exp2/n_responses/soft", "successive anti-slip responses at liftoff", e2, "fig:liftoff_soft", 3.0, "3",
            cup="soft"))

    # --- Exp. 3 text
    add(_pt("exp3/push_max/hard", "strongest push slip peak", "Exp. 3", "Exp. 3", 1.45, "1.45", cup="hard",
            unit="px/frame"))

    # --- tab:ablation (soft cup, N = 5 per config) and the Phase 2 text
    ab = "tab:ablation"
    for cfg, (ns, fp, de, k) in {"A": (43.7, 63.0, 3800.0, 0), "B": (48.3, 70.4, 1367.0, 0),
                                  "C": (49.7, 70.5, 3600.0, 1), "D": (40.3, 67.3, 667.0, 5)}.items():
        add(_pt(f"ablation/n_slip/{cfg}", f"N_slip, config {cfg}", ab, "tab:ablation", ns, f"{ns:.1f}"))
        add(_pt(f"ablation/fn_peak/{cfg}", f"F_n^peak, config {cfg}", ab, "tab:ablation", fp, f"{fp:.1f}"))
        add(_pt(f"ablation/effort_range/{cfg}", f"Δe, config {cfg}", ab, "tab:ablation", de, f"{de:.0f}",
                unit="counts"))
        add(_rate(f"ablation/success/{cfg}", f"success, config {cfg}", ab, "tab:ablation", k, 5))
    p2 = "Phase 2 text"
    add(_rate("ablation/drops", "drops, all configs", p2, "Sec. IV-B", 0, 20))
    add(_pt("ablation/n_release/C", "release firings per trial, config C", p2, "Sec. IV-B (config C)", 4.7, "4.7"))
    add(_pt("ablation/n_release/D", "release firings per trial, config D", p2, "Sec. IV-B (config C)", 9.3, "9.3"))
    add(Reference("ablation/fisher", "Fisher exact p, D vs pooled A/B/C", p2, "Sec. IV-B summary", "below",
                  "p < 0.001", hi=0.001))

    # --- tab:pour_results (soft cup, N = 5 per volume and condition) and the Phase 3 text
    pr = "tab:pour_results"
    for vol, cond, k, slip, de, sy, fn in (
        (45, "frozen", 0, 42.0, 0.0, 2.5, 0.18),
        (45, "reflex", 5, 35.0, 3700.0, 1.8, None),
        (90, "frozen", 0, 63.0, 0.0, 3.4, 0.33),
        (90, "reflex", 4, 42.0, 3725.0, 3.3, None),
    ):
        tag = f"{vol}ml/{cond}"
        lab = f"{vol} ml {'OFF' if cond == 'frozen' else 'ON'}"
        add(_rate(f"pour/success/{tag}", f"success, {lab}", pr, "tab:pour_results", k, 5))
        add(_pt(f"pour/slip_pct/{tag}", f"slip frames, {lab}", pr, "tab:pour_results", slip, f"{slip:.0f} %",
                unit="%"))
        add(_pt(f"pour/effort_range/{tag}", f"Δe, {lab}", pr, "tab:pour_results", de, f"{de:.0f}", unit="counts"))
        add(_pt(f"pour/sy_peak/{tag}", f"S_y^peak, {lab}", pr, "tab:pour_results", sy, f"{sy:.1f}", unit="px/frame"))
        if fn is not None:  # the paper omits min F_n^L under the reflex
            add(_pt(f"pour/fn_min/{tag}", f"min F_n (weaker side), {lab}", pr, "tab:pour_results", fn, f"{fn:.2f}"))
    p3 = "Phase 3 text"
    add(_pt("pour/frozen_effort", "frozen baseline effort e_grasp", p3, "Sec. IV-C (reflex paragraph)", 1200.0,
            "~1200", unit="counts"))
    add(_rg("pour/reflex_effort_max", "reflex peak effort during the pour", p3, "Sec. IV-C (reflex paragraph)",
            4200.0, 5000.0, "4200-5000", unit="counts"))
    add(_pt("pour/tighten_mm", "reflex grip tightening during the pour", p3, "Sec. IV-C (reflex paragraph)", 3.0,
            "~3 mm", unit="mm"))
    add(Reference("pour/lr_peak/90ml/frozen", "peak L/R F_n asymmetry, 90 ml OFF", p3, "Sec. IV-C (slip fraction)",
                  "at_least", "> 90x", lo=90.0, unit="x"))
    add(_rate("pour/protect_trials/45ml", "reflex trials where protect fired, 45 ml", p3, "Sec. IV-C (synergy)", 0, 5))
    add(_rate("pour/protect_trials/90ml", "reflex trials where protect fired, 90 ml", p3, "Sec. IV-C (synergy)", 1, 5))
    add(_rate("pour/drops/frozen", "drops, frozen baseline", p3, "Sec. IV-C (failure mode)", 0, 10))
    add(Reference("pour/fisher", "Fisher exact p, reflex vs frozen (both volumes)", p3, "Sec. IV-C (last paragraph)",
                  "below", "p < 0.001", hi=0.001))

    seen: set[str] = set()
    for r in refs:
        if r.key in seen:
            raise ValueError(ERR_DUPLICATE.format(key=r.key))
        seen.add(r.key)
    return refs


REFERENCES: tuple[Reference, ...] = tuple(_build())
"""Every paper statistic of the scorecard, in scorecard order."""


def by_key() -> dict[str, Reference]:
    """The references indexed by key."""
    return {r.key: r for r in REFERENCES}
