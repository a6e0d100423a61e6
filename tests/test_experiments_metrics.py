"""Per-trial metrics of Phase 2 / Phase 3 computed from synthetic recorded series."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactilereflex_gym.experiments.episode import EpisodeRecorder, gated_slip
from tactilereflex_gym.experiments.phase2_ablation import ablation_metrics
from tactilereflex_gym.experiments.phase3_pour import execution_mask, pour_metrics
from tactilereflex_gym.reflex.params import ReflexParams

PARAMS = ReflexParams(theta_s=0.5, theta_q=0.2, f_stop=1.0, f_lim=40.0)
HZ = 12.0


def _info(k, state="HOLDING", sy=(0.1, 0.1), fn=(5.0, 6.0), effort=1200.0, fired=(), **priv):
    info = {
        "time": k / HZ,
        "reflex": {
            "state": state,
            "fired": list(fired),
            "sent_cmd": (0.03, effort),
            "policy_cmd": (0.0, 1200.0),
            "proxies": {  # the layout TactileReflexWrapper logs
                "fn_raw_l": fn[0], "fn_raw_r": fn[1], "sy_raw_l": sy[0], "sy_raw_r": sy[1],
                "contact_l": True, "contact_r": True, "fn_ema_max": max(fn), "sy_ema_max": max(sy),
            },
        },
        "drift_angle_deg": 0.0, "permanent_set_mm": 0.0, "deformed": False, "dropped": False,
        "water_poured_ml": 0.0, "water_spilled_ml": 0.0, "pad_normal_force": (1.0, 1.0),
    }
    info.update(priv)
    return info


def _record(infos):
    rec = EpisodeRecorder()
    for info in infos:
        rec.record(info)
    return rec.arrays(), infos[-1]


def test_recorder_reads_nested_reflex_telemetry():
    series, _ = _record([_info(0, state="CLOSING", fired=("slip",), sy=(0.7, 0.1))])
    assert series["state"][0] == 1
    assert series["fired_slip"][0] == 1 and series["fired_protect"][0] == 0
    assert series["sy_raw_l"][0] == pytest.approx(0.7)
    assert series["effort"][0] == 1200.0
    assert series["contact_l"][0] == 1.0


def test_recorder_reads_reflex_command_dict_layout():
    cmd = {"state": "HOLDING", "fired": [], "left_fn_raw": 3.0, "right_sy_raw": 0.4, "left_in_contact": False}
    rec = EpisodeRecorder()
    rec.record({"time": 0.0, "reflex": cmd})
    s = rec.arrays()
    assert s["fn_raw_l"][0] == 3.0 and s["sy_raw_r"][0] == 0.4 and s["contact_l"][0] == 0.0


def test_execution_phase_of_frozen_baseline_starts_at_freeze():
    infos = [_info(k, state="CLOSING") for k in range(3)] + [_info(3 + k) for k in range(10)]
    infos += [_info(13 + k, state="FROZEN") for k in range(10)]
    series, _ = _record(infos)
    ex = execution_mask(series, hold_s=5.0)  # the freeze instant wins over hold_s
    assert ex.sum() == 10 and series["t"][ex][0] == pytest.approx(13 / HZ)


def test_recorder_marks_missing_values_nan_not_zero():
    rec = EpisodeRecorder()
    rec.record({"time": 0.0})
    s = rec.arrays()
    assert math.isnan(s["sy_raw_l"][0]) and math.isnan(s["effort"][0]) and s["state"][0] == -1


def test_gated_slip_respects_contact_gate_and_fails_closed_on_nan():
    s = {
        "sy_raw_l": np.array([0.6, 0.6, 0.1, np.nan]),
        "sy_raw_r": np.array([0.1, 0.1, 0.1, 0.1]),
        "contact_l": np.array([1.0, 0.0, 1.0, 1.0]),
        "contact_r": np.array([1.0, 1.0, 1.0, 1.0]),
    }
    assert gated_slip(s, 0.5).tolist() == [True, False, False, True]


def test_ablation_metrics_effort_range_over_holding_only():
    infos = [_info(k, state="CLOSING", effort=100.0) for k in range(3)]
    infos += [_info(3 + k, effort=1200.0 + 300 * k, fired=("slip",)) for k in range(5)]
    infos += [_info(8, effort=2000.0, fired=("protect",), fn=(50.0, 30.0))]
    series, last = _record(infos)
    m = ablation_metrics(series, last)
    assert m["effort_range"] == pytest.approx(2400.0 - 1200.0)
    assert m["n_slip"] == 5 and m["n_protect"] == 1 and m["n_release"] == 0
    assert m["fn_peak"] == pytest.approx(50.0)
    assert m["success"] and not m["dropped"] and not m["deformed"]


@pytest.mark.parametrize("flag", ["dropped", "deformed", "physics_unstable"])
def test_ablation_any_failure_flag_fails_the_trial(flag):
    infos = [_info(k) for k in range(4)]
    infos[2][flag] = True  # set once, later cleared: it still counts
    series, last = _record(infos)
    m = ablation_metrics(series, last)
    assert not m["success"]


def test_ablation_never_holding_is_not_success():
    series, last = _record([_info(k, state="CLOSING") for k in range(4)])
    assert not ablation_metrics(series, last)["success"]


def test_execution_mask_starts_hold_s_after_first_holding():
    infos = [_info(k, state="CLOSING") for k in range(6)] + [_info(6 + k) for k in range(48)]
    series, _ = _record(infos)
    ex = execution_mask(series, hold_s=2.0)
    assert series["t"][ex][0] == pytest.approx(6 / HZ + 2.0)


def test_pour_metrics_slip_fraction_success_and_weaker_side():
    infos = [_info(k, state="CLOSING") for k in range(2)]
    # 24 frames of hold, then 20 execution frames, 5 of which slip on the left
    for k in range(44):
        slip = k >= 24 and k % 4 == 0
        infos.append(_info(2 + k, sy=(0.9 if slip else 0.1, 0.2), fn=(0.5 + 0.01 * k, 4.0),
                           drift_angle_deg=-0.5 * k, water_poured_ml=max(0.0, k - 30.0)))
    series, last = _record(infos)
    m = pour_metrics(series, last, PARAMS, hold_s=2.0)
    assert m["execution_frames"] == 20
    assert m["slip_pct"] == pytest.approx(25.0)
    assert m["sy_peak"] == pytest.approx(0.9)
    assert m["weaker_side"] == "L" and m["fn_min_weaker"] == pytest.approx(0.5 + 0.01 * 24)
    assert m["drift_max_deg"] == pytest.approx(0.5 * 43)
    assert m["water_poured_ml"] == pytest.approx(13.0) and m["success"]


def test_pour_without_water_or_with_drop_fails():
    infos = [_info(k) for k in range(40)]
    series, last = _record(infos)
    assert not pour_metrics(series, last, PARAMS)["success"]  # nothing poured
    infos[-1]["water_poured_ml"] = 20.0
    infos[30]["dropped"] = True
    series, last = _record(infos)
    m = pour_metrics(series, last, PARAMS)
    assert m["dropped"] and not m["success"]


def test_drift_after_a_drop_is_not_counted_as_drift_in_the_grip():
    infos = [_info(k, drift_angle_deg=1.0) for k in range(40)]
    for k in range(35, 40):
        infos[k]["dropped"] = True
        infos[k]["drift_angle_deg"] = 80.0
    series, last = _record(infos)
    m = pour_metrics(series, last, PARAMS, hold_s=0.5, min_poured=1.0)
    assert m["drift_max_deg"] == pytest.approx(1.0) and m["dropped"]
