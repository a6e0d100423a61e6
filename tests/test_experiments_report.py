"""CSV and paper-layout markdown tables."""

from __future__ import annotations

import pytest

from tactilereflex_gym.experiments import report


def _abl_rows():
    rows = []
    for cfg, succ in (("A", [0] * 5), ("B", [0] * 5), ("C", [1, 0, 0, 0, 0]), ("D", [1] * 5)):
        for i, s in enumerate(succ):
            rows.append({"condition": cfg, "trial": i, "success": bool(s), "dropped": False, "deformed": not s,
                         "n_slip": 40 + i, "fn_peak": 60.0 + i, "effort_range": 3800.0})
    return rows


def test_csv_roundtrip(tmp_path):
    rows = [{"condition": "frozen", "success": True, "x": 0.5}, {"condition": "reflex", "success": False, "y": 2}]
    path = report.write_csv(rows, tmp_path / "t.csv")
    back = report.read_csv(path)
    assert [r["condition"] for r in back] == ["frozen", "reflex"]
    assert back[0]["success"] == "1" and back[1]["success"] == "0" and back[1]["x"] == "" and back[1]["y"] == "2"


def test_csv_refuses_empty(tmp_path):
    with pytest.raises(ValueError, match="no trial rows"):
        report.write_csv([], tmp_path / "t.csv")


def test_ablation_table_counts_and_fisher():
    text = report.ablation_table(_abl_rows())
    assert "| D: Full | ✓ | ✓ | ✓ |" in text
    assert "5/5 [57–100 %]" in text and "0/5" in text
    assert "3800 ± 0" in text
    assert "D 5/5 vs pooled A/B/C 1/15: p = 3.9e-04 (two-sided)" in text


def test_ablation_table_from_csv_strings(tmp_path):
    path = report.write_csv(_abl_rows(), tmp_path / "t.csv")
    assert "D 5/5 vs pooled A/B/C 1/15" in report.ablation_table(report.read_csv(path))


def test_pour_table_layout_and_tests():
    rows = []
    for vol in (45.0, 90.0):
        for cond, succ in (("frozen", 0), ("reflex", 1)):
            for _ in range(5):
                rows.append({"condition": cond, "volume_ml": vol, "success": bool(succ), "slip_pct": 40.0,
                             "effort_range": 0.0 if cond == "frozen" else 3700.0, "sy_peak": 2.5,
                             "fn_min_weaker": 0.2, "drift_max_deg": 30.0, "water_poured_ml": 10.0 * succ,
                             "dropped": False, "deformed": False})
    text = report.pour_table(rows)
    assert "| 45 ml | OFF | 0/5" in text and "| 90 ml | ON | 5/5" in text
    assert "Fisher exact test (45 ml), reflex 5/5 vs frozen 0/5" in text
    assert "Fisher exact test (all volumes), reflex 10/10 vs frozen 0/10" in text


def test_table_names_missing_column():
    with pytest.raises(KeyError, match="lacks the column 'fn_peak'"):
        report.ablation_table([{"condition": "A", "n_slip": 1}])


def test_params_summary_flags_thresholds_kept_at_base_value():
    from tactilereflex_gym.reflex.params import ReflexParams

    p = ReflexParams(source="calib", notes={"calibration": {"theta_c": {"derived": False}, "f_lim": {"derived": True}}})
    text = report.params_summary(p)
    assert "theta_c = -10.00 (not derived: base value)" in text
    assert "f_lim = 45" in text and "f_lim = 45 (not" not in text
