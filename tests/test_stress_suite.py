"""Stress suite: calibrated grip ceiling, safety cost, paired statistics and the table; one real trial (slow)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactilereflex_gym.experiments import stress_report
from tactilereflex_gym.experiments.stress_conditions import CONDITION_NAMES, condition
from tactilereflex_gym.reflex import CalibrationRecording, calibrate_thresholds
from tactilereflex_gym.reflex.calibration import closing_stop_strokes
from tactilereflex_gym.wrappers import safety_cost


def _recording(gripper: bool, n_static=2000, effort=2500.0, squeeze=0.002, seed=0) -> CalibrationRecording:
    rng = np.random.default_rng(seed)
    rows = []
    stroke0 = 0.05

    def add(fn, sy, cy, event, slip, grip, support=(5000, 5000)):
        rows.append((fn, sy, support, cy, event, slip, grip))

    for _ in range(300):
        add((0.0, 0.0), (0.0, 0.0), math.nan, "none", False, (0.07, 0.0), (0, 0))
    for k in range(5):  # closing: no contact, then the stop at F_n 2 (stroke0), squeezing on
        add((0.0, 0.0), (0.0, 0.0), math.nan, "closing", False, (0.06 - 0.002 * k, 100.0), (0, 0))
    add((2.0, 3.0), (0.0, 0.0), 200.0, "closing", False, (stroke0, 1200.0))
    add((4.0, 5.0), (0.0, 0.0), 200.0, "closing", False, (stroke0 - 0.001, 2000.0))
    eff = effort + rng.uniform(-50, 50, n_static)
    sq = squeeze * rng.uniform(0.5, 1.0, n_static)
    for i in range(n_static):
        add((float(rng.uniform(10, 20)), 3.0), tuple(rng.uniform(0, 0.1, 2)), 200.0 + rng.normal(0, 0.05), "static",
            False, (stroke0 - sq[i], eff[i]))
    for peak in (0.5, 0.8):
        add((15.0, 3.0), (peak, 0.02), 200.0, "liftoff", True, (stroke0 - squeeze, effort))
    fn, sy, sup, cy, ev, slip, grip = zip(*rows, strict=True)
    return CalibrationRecording(fn_raw=fn, sy_raw=sy, support=sup, cop_y_mean=cy, event=ev, slip_true=slip,
                                tau=6.0, n_min=200, flow_backend="farneback_roi",
                                gripper=grip if gripper else None), eff, sq


def test_grip_ceiling_is_the_static_hold_p99_9(tmp_path):
    rec, eff, sq = _recording(gripper=True)
    res = calibrate_thresholds(rec)
    assert res.params.e_lim == pytest.approx(np.percentile(eff, 99.9))
    assert res.params.squeeze_lim == pytest.approx(np.percentile(sq, 99.9))
    assert res.derivations["e_lim"].derived and res.derivations["squeeze_lim"].n_samples == len(sq)
    stops = closing_stop_strokes(rec, res.params.f_stop)
    assert np.isnan(stops[:305]).all() and stops[306] == 0.05  # the stop is where min F_n reaches f_stop
    rec.save(tmp_path / "r.npz")
    assert np.array_equal(CalibrationRecording.load(tmp_path / "r.npz").gripper, rec.gripper)


def test_without_a_gripper_recording_the_ceiling_stays_uncalibrated():
    rec, _, _ = _recording(gripper=False)
    res = calibrate_thresholds(rec)
    assert res.params.e_lim is None and res.params.squeeze_lim is None
    assert "e_lim" not in res.derivations and "squeeze_lim" not in res.params.notes["calibration"]


def test_privileged_and_tactile_cost_terms():
    info = {"pad_normal_force": np.array([3.3, 2.0]), "slip": True, "pad_contact": np.array([True, False]),
            "dropped": False}
    record = {"state": "HOLDING", "policy_cmd": (0.0, 2500.0), "sent_cmd": (0.03, 1800.0),
              "proxies": {"fn_ema_max": 50.0, "dual_contact": True}, "slip": (False, False),
              "measured": (0.03, 1700.0)}
    out = safety_cost.add_safety_info(dict(info), record, yield_force=3.2, f_lim=44.0, e_lim=2500.0)
    assert out["cost_source"] == safety_cost.SOURCE_PRIVILEGED
    assert out["cost_terms"] == {"force": 1.0, "slip": 1.0, "contact": 1.0} and out["cost"] == 3.0
    assert out["correction"]["delta"] == pytest.approx((0.03, -700.0))
    rigid = safety_cost.add_safety_info(dict(info), record, yield_force=0.0, f_lim=44.0, e_lim=None)
    assert rigid["cost_terms"]["force"] == 0.0  # a rigid cup has no yield
    real = safety_cost.add_safety_info({}, record, yield_force=None, f_lim=44.0, e_lim=None)
    assert real["cost_source"] == safety_cost.SOURCE_TACTILE
    assert real["cost_terms"] == {"force": 1.0, "slip": 0.0, "contact": 0.0}
    quiet = dict(record, proxies={"fn_ema_max": 10.0, "dual_contact": False}, measured=(0.03, 2600.0))
    assert safety_cost.tactile_cost_terms(quiet, 44.0, 2500.0) == {"force": 1.0, "slip": 0.0, "contact": 1.0}


def test_mcnemar_exact_one_sided():
    pairs = [(True, False)] * 6 + [(False, False)] * 4
    assert stress_report.mcnemar_exact(pairs) == (6, 0, pytest.approx(1 / 64))
    assert stress_report.mcnemar_exact([(True, True), (False, True)])[2] == 1.0


def _rows():
    rows = []
    for cond in ("pour45", "jitter0.025"):
        for ctl, damaged in (("D", [1, 1, 0, 1]), ("R", [0, 0, 0, 0])):
            for i, dmg in enumerate(damaged):
                rows.append({"condition": cond, "controller": ctl, "trial": i, "seed": i, "success": not dmg, "deformed": dmg,
                             "dropped": 0, "damaged": dmg, "drift_max_deg": 2.0, "effort_max": 3000.0,
                             "n_slip": 3, "n_protect": 1, "n_release": 1, "n_ceiling": 0, "cost_sum": 4.0})
    return rows


def test_stress_table_counts_and_pools(tmp_path):
    table = stress_report.stress_table(_rows(), ["D", "R"], ["pour45", "jitter0.025"])
    assert "| pour45 | D | 1/4 [" in table and "| 3/4 [" in table
    pooled = next(line for line in table.splitlines() if line.startswith("| **pooled**"))
    assert "| 6/8 | 0/8 |" in pooled
    assert "D damaged 6, R 0 of 8 paired trials" in table
    assert stress_report.summary_figure(_rows(), ["D", "R"], ["pour45", "jitter0.025"], tmp_path / "f.png").is_file()
    with pytest.raises(ValueError):
        stress_report.stress_table(_rows()[:-1], ["D", "R"], ["pour45", "jitter0.025"])


def test_condition_catalogue():
    assert {"phase2", "pour45", "pour90", "jitter0.05", "speed2", "vol120", "hard45", "offcentre", "tilted",
            "noise2x", "lightdrift", "ppo", "bc"} <= set(CONDITION_NAMES)
    assert condition("jitter0.025").jitter_rad == 0.025 and condition("bc").needs_bundle
    with pytest.raises(ValueError):
        condition("nope")


@pytest.mark.slow
def test_one_paired_stress_trial_per_controller(tmp_path):
    from importlib import resources

    from tactilereflex_gym.experiments.common import TrialSpec
    from tactilereflex_gym.experiments.stress import run_stress_trial
    from tactilereflex_gym.reflex import ReflexParams

    # a calibration with the ceiling (the values calibrate_thresholds gives this simulator at 160x120)
    shipped = ReflexParams.load(resources.files("tactilereflex_gym") / "data" / "calibrated_soft_160x120.json")
    path = shipped.replace(e_lim=2500.0, squeeze_lim=0.0023).save(tmp_path / "params.json")
    rows, deepest = {}, {}
    for ctl in ("D", "R"):
        spec = TrialSpec("stress", "tilted", "soft", 0, 7, str(path), volume_ml=45.0, options={"controller": ctl})
        r = run_stress_trial(spec)
        rows[ctl] = r.metrics
        assert r.series["cost"].shape == r.series["t"].shape and np.isfinite(r.series["cost"]).all()
        hold = r.series["state"] == 2  # HOLDING
        deepest[ctl] = float(np.nanmax(r.series["p_hold"][hold] - r.series["position"][hold]))
    # the tilted grasp under-reads F_n: anti-slip tightens; R stops at the calibrated squeeze, D goes on
    assert deepest["R"] <= 0.0023 + 1e-9 < deepest["D"]
    assert rows["R"]["permanent_set_mm"] < rows["D"]["permanent_set_mm"]


def test_merge_joins_runs_and_refuses_a_condition_twice(tmp_path):
    from tactilereflex_gym.experiments import report
    from tactilereflex_gym.experiments.stress import ERR_MERGE_TWICE, merge_stress_runs

    rows = _rows()
    for cond in ("pour45", "jitter0.025"):
        (tmp_path / cond).mkdir()
        report.write_csv([r for r in rows if r["condition"] == cond], tmp_path / cond / "trials.csv")
    res = merge_stress_runs([tmp_path / "pour45", tmp_path / "jitter0.025"], tmp_path / "all")
    assert "D damaged 6, R 0 of 8 paired trials" in res.table
    assert res.files["figure"].is_file() and len(report.read_csv(res.files["csv"])) == len(rows)
    with pytest.raises(ValueError) as exc:
        merge_stress_runs([tmp_path / "pour45", tmp_path / "pour45"], tmp_path / "bad")
    assert str(exc.value) == ERR_MERGE_TWICE.format(condition="pour45", seed=0, a=tmp_path / "pour45",
                                                    b=tmp_path / "pour45")
    # the same condition from a run with other seeds extends it; pairs stay within each run
    again = [dict(r, seed=100 + int(r["trial"])) for r in rows if r["condition"] == "pour45"]
    (tmp_path / "again").mkdir()
    report.write_csv(again, tmp_path / "again" / "trials.csv")
    res = merge_stress_runs([tmp_path / "pour45", tmp_path / "again"], tmp_path / "more")
    assert "| pour45 | D | 2/8 [" in res.table and "D damaged 6, R 0 of 8 paired trials" in res.table


def test_carry_jitter_starts_once_the_cup_is_in_the_air():
    from tactilereflex_gym.experiments.stress import _perturbed

    cond = condition("carry0.05")
    assert cond.jitter_from_phase == "carry" and cond.jitter_rad == 0.05
    base = np.zeros(8, np.float32)
    act = _perturbed(lambda obs, info: base, cond, 12.0, 0, np.full(8, -10.0), np.full(8, 10.0), jitter_from_s=5.0)
    held = {"reflex": {"state": "HOLDING"}}
    before = [act(None, {**held, "time": t}) for t in (1.0, 3.0, 4.9)]
    after = [act(None, {**held, "time": t}) for t in (5.0, 5.1, 5.2)]
    assert all(np.array_equal(a, base) for a in before)
    assert all(np.abs(a[:6]).max() > 0 for a in after) and all(a[6:].tolist() == [0.0, 0.0] for a in after)
