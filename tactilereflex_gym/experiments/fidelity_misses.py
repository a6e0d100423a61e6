"""Why the scorecard's misses miss: measured diagnoses, attached to the rows they explain.

A scorecard row that is *out* either has a diagnosis here (what in the simulated world or sensor
makes it differ from the paper's robot, with the measurement that shows it and where it is
documented) or is listed as not diagnosed yet. A diagnosis is shown only on rows that are out: a
row a later simulator brings inside the paper's range drops its diagnosis by itself, and the
undiagnosed list says where the next investigation should start.

Nothing here changes a verdict; this is the "a miss explained" half of the fidelity work. The
figures quoted are those of the scorecard shipped in docs/results (its command and tree are in its
header): a rerun on a changed simulator must check them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fnmatch import fnmatchcase


@dataclass(frozen=True)
class Diagnosis:
    """One measured cause of one or more misses."""

    name: str
    keys: tuple[str, ...]
    """Scorecard keys it explains (``fnmatch`` patterns, e.g. ``cross/fn_lr/*``)."""
    text: str
    """What differs from the real robot, and the measurement that shows it."""
    docs: str
    """Where it is documented (a docs page and section)."""

    def explains(self, key: str) -> bool:
        return any(fnmatchcase(key, pattern) for pattern in self.keys)


DIAGNOSES: tuple[Diagnosis, ...] = (
    Diagnosis(
        "Phase 2: the over-squeeze's dent is bounded by the stroke closure",
        ("ablation/success/A", "ablation/success/C", "ablation/fisher"),
        "Configs A and C do drive the effort to e_max and keep it there, as on the robot, but the stroke "
        "cannot close more than dp_max (4 mm) below p_hold. Once it is there the gripper holds position, the "
        "wall creeps until the pad force has relaxed to the wall's yield force, and the permanent set stops "
        "growing at about dp_max / 2 - (F_yield - F_hold) / k: 1.0-1.2 mm for the cup's spread of yield and "
        "stiffness (measured 0.85-1.01 mm in config A's five trials, 0.67-0.99 mm in C's). The deformation "
        "threshold (1 mm of set) lies inside that band, so A and C deform or not by a few hundredths of a "
        "millimetre. Neither dp_max nor the dent that counts as irreversible is given by the paper; changing "
        "either to reach 0/5 would be fitting the table.",
        "docs/simulator.md, Limitations (Phase 2)",
    ),
    Diagnosis(
        "Phase 2: the force ceiling is not overshot",
        ("ablation/fn_peak/B", "ablation/fn_peak/D", "ablation/success/B"),
        "With force-protect (B, D) the simulated F_n peaks only ~10 % over F_lim (37.7 vs 34.0): near F_lim one "
        "anti-slip step (+300 counts) raises F_n by about 4-5, and protect takes it back the next cycle, so "
        "the pad force stays at 3.1-3.8 N, within 20 % of the wall's yield force, for a cycle at a time "
        "(permanent set <= 0.006 mm). The paper's B overshoots F_lim by ~55 % (70.4 vs 45) and deforms the "
        "cup; what makes the real F_n jump that far within one or two cycles is not identified.",
        "docs/simulator.md, Limitations (Phase 2)",
    ),
    Diagnosis(
        "Phase 2: one off-centre cup pivots out under the rim press",
        ("ablation/drops",),
        "Both drops are the same seed, under B and D: force-protect has backed the effort off to 1500 "
        "during the rim press, anti-slip has raised it again to 3000, and the cup pivots about the closing "
        "axis from 0 to 48 deg within one 83 ms cycle and falls. The rigid flat crest gives almost no "
        "friction couple against that pivot; a prototype conforming crest (hinge at the gel's back) held "
        "this cup, one hinged at the contact face did not (neither is in the code).",
        "docs/simulator.md, Limitations (crest)",
    ),
    Diagnosis(
        "The frozen grip pivots the cup past the wall's rounded end",
        ("pour/drops/frozen",),
        "A frozen grip whose cup sits 1-2 mm off the grip centre lets it pivot past 90 deg; the gel then "
        "overhangs the rim, where the wall capsule's rounded end recedes from under it, and the cup falls. "
        "A real cup's rolled lip would jam under the gel; a prototype bead stops the pivot at 31-35 deg but "
        "its engagement angle depends on a grasp height the paper does not give (not in the code).",
        "docs/simulator.md, Limitations (frozen drops)",
    ),
    Diagnosis(
        "Two identical sensors",
        ("cross/fn_lr/*", "cross/area_lr/*", "pour/lr_peak/*"),
        "The simulated sensors differ only by the drawn grasp geometry and exposure: 1.2-1.3x in F_n and "
        "1.15x in contact area within a trial (paper 3-10x and 2-8x). No geometry within a cup's and a "
        "placement's tolerances gives more on the crowned gel; the tactile model has no per-unit difference "
        "between two hand-made sensors (gel thickness, LED, camera), the likelier cause.",
        "docs/simulator.md, Limitations (L/R asymmetry)",
    ),
    Diagnosis(
        "The centre of pressure moves only through the imaged shear",
        ("thresholds/theta_c/*", "cross/release_dcy/*", "cross/release_ratio"),
        "MuJoCo's contact points do not move under a press and the wall dents as a whole, so a load decrease "
        "moves the imaged CoP only through the tactile model's gel shear: release |dC_y| 4.0 px (soft) and "
        "2.5 px (hard), 3-7x below the paper's, which overlaps the static CoP noise, so theta_c comes from "
        "the calibration's fallback rule on both cups.",
        "docs/simulator.md, Limitations (contacts, wall)",
    ),
    Diagnosis(
        "No partial slip: a push either sticks or slides",
        ("separation/push_min/*", "thresholds/theta_s/*"),
        "MuJoCo's friction is point Coulomb friction: the whole contact sticks until the push leaves the "
        "friction cone, then slides. In the fidelity run's calibration recordings the labelled (physically "
        "slipping) pushes peak at 1.3-2.6 px/frame on the soft cup and 1.5-2.3 on the hard one, with a "
        "single weaker one each (0.58, 0.87), while pushes that stay inside the cone show the gel's elastic "
        "shear at 0.14-1.0. The real gel slips from its contact edge inwards first (partial slip), so its "
        "weakest slips sit just above the noise (0.21 / 0.20). theta_s lies half-way between the static "
        "ceiling and the weakest slip, which here is a liftoff (0.39 on both cups) instead of a weak push, so it "
        "comes out at 0.27 on both cups (paper 0.20).",
        "docs/simulator.md, Limitations (friction)",
    ),
    Diagnosis(
        "Exp. 2: the simulated liftoff is a one-cycle load step",
        ("exp2/effort_rise/*", "exp2/rise_time/*", "exp2/n_responses/*"),
        "Under the reflex the simulated cup does not slide at liftoff (slip speed <= 0.03 mm/s): the support "
        "drops away at 50 mm/s, the weight comes onto the pads within one control cycle, and S_y is the gel's "
        "elastic shear following that step with its 0.15 s lag, above theta_s for one or two cycles. "
        "Anti-slip answers 1-2 times (+300 counts each: 480 on average, within 0.13 s). On the robot S_y "
        "stayed above theta_s for three cycles (1200 -> 2100 in ~0.34 s): a load transfer spread over more "
        "time (the lift's speed, a micro-slide of the cup) that the paper does not quantify.",
        "docs/simulator.md, Limitations (friction)",
    ),
    Diagnosis(
        "F_stop is a one-frame lottery",
        ("thresholds/f_stop/*",),
        "F_stop is the weakest of the calibration's six contact onsets, each the first frame in which both "
        "sensors touch. That frame catches the later pad at whatever depth the last 0.2 mm closing step "
        "leaves it: on the soft cup one episode's onset is 0.007 (50 px of support on one sensor) and the "
        "other five are 0.15-1.27, around the paper's 1.3. The minimum of such samples is set by the luck "
        "of one frame.",
        "docs/calibration.md",
    ),
    Diagnosis(
        "Event counts are the protocol's",
        ("separation/liftoff_n/*", "separation/push_n/*"),
        "How many liftoff and push slip events a calibration has is set by how many the protocol makes "
        "(6 episodes, one liftoff and 6 pushes each; 22 of 36 soft and 18 of 36 hard pushes slip), not by the "
        "physics; the paper reports its own session's counts.",
        "docs/calibration.md",
    ),
)
"""Every diagnosis, in the order the scorecard lists them."""


def diagnosis_for(key: str, diagnoses: Sequence[Diagnosis] = DIAGNOSES) -> Diagnosis | None:
    """The diagnosis that explains scorecard row ``key`` (None if the row has none)."""
    return next((d for d in diagnoses if d.explains(key)), None)
