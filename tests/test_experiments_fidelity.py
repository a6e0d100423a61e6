"""Fidelity scorecard (issue 17, item 1): the paper's reference values, the in/out rule, the
statistics computed from (synthetic) runs, the table / CSV / figure, the runner's wiring, and one
tiny real run (slow)."""

from __future__ import annotations

import ast
import csv
import dataclasses
import inspect
import json
import math
from pathlib import Path

import numpy as np
import pytest

from tactilereflex_gym.cli import build_parser, main
from tactilereflex_gym.experiments import fidelity, fidelity_misses, fidelity_stats, scorecard
from tactilereflex_gym.experiments.common import ExperimentResult, TrialResult, TrialSpec, shipped_params_path
from tactilereflex_gym.experiments.episode import STATE_CODES
from tactilereflex_gym.experiments.fidelity_reference import REFERENCES, Reference
from tactilereflex_gym.experiments.fidelity_reference import by_key as _refs
from tactilereflex_gym.experiments.fidelity_stats import (
    CupCalibration,
    FidelityRuns,
    Measurement,
    liftoff_response,
    measure_all,
    release_dcy_dips,
)
from tactilereflex_gym.reflex.calibration import CalibrationRecording, calibrate_thresholds
from tactilereflex_gym.reflex.params import ReflexParams
from tactilereflex_gym.sim.versions import engine_versions

HZ = 12.0


# ---------------------------------------------------------------------- synthetic runs
def synthetic_recording(cup: str = "soft", episodes: int = 2, seed: int = 0) -> CalibrationRecording:
    """Closing, static hold, liftoff slip, push slip, press-release: enough for every calibration rule."""
    rng = np.random.default_rng(seed)
    scale = 1.0 if cup == "soft" else 2.0
    fn, sy, sup, cop, ev, slip, epi = [], [], [], [], [], [], []

    def add(n, event, f=(10.0, 5.0), s=(0.02, 0.1), a=(2000, 1000), c=100.0, c_noise=0.05, is_slip=False, ep=0):
        for _ in range(n):
            fn.append(tuple(scale * v + (rng.normal(0, 0.1) if v else 0.0) for v in f))
            sy.append(tuple(rng.uniform(*s, size=2)))
            sup.append(a)
            cop.append(c + rng.normal(0, c_noise) if c is not None else math.nan)
            ev.append(event)
            slip.append(is_slip)
            epi.append(ep)

    for ep in range(episodes):
        add(3, "closing", f=(0.0, 0.0), a=(0, 0), c=None, ep=ep)
        add(2, "closing", f=(2.0, 1.5), ep=ep)
        add(150, "static", ep=ep)
        add(3, "liftoff", s=(0.5, 0.6), is_slip=True, ep=ep)
        add(9, "liftoff", ep=ep)
        add(4, "push", s=(0.8, 1.0), is_slip=True, ep=ep)
        add(10, "none", ep=ep)
        add(40, "press", c=106.0, ep=ep)
        add(6, "release", c=95.0, ep=ep)
        add(10, "none", ep=ep)
    return CalibrationRecording(fn_raw=fn, sy_raw=sy, support=sup, cop_y_mean=cop, event=ev, slip_true=slip,
                                tau=7.0, n_min=25, flow_backend="farneback_roi", episode=epi, frame_shape=(480, 640))


def synthetic_calibration(cup: str, tmp_path: Path | None = None) -> CupCalibration:
    rec = synthetic_recording(cup)
    with pytest.warns(UserWarning):  # few samples for P99.9 / P0.1
        result = calibrate_thresholds(rec, base=ReflexParams())
    path = ""
    if tmp_path is not None:
        path = str(tmp_path / f"calibration_{cup}" / "params.json")
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        result.params.save(path)
    return CupCalibration(cup, result.params, rec, result.heldout, path)


def series(n: int, state: str = "HOLDING", effort: float = 1200.0, **over) -> dict[str, np.ndarray]:
    s = {
        "t": np.arange(n) / HZ, "state": np.full(n, float(STATE_CODES[state])), "effort": np.full(n, effort),
        "position": np.full(n, 0.05), "fired_slip": np.zeros(n), "sy_raw_l": np.full(n, 0.05),
        "sy_raw_r": np.full(n, 0.05), "fn_raw_l": np.full(n, 10.0), "fn_raw_r": np.full(n, 5.0),
        "contact_l": np.ones(n), "contact_r": np.ones(n), "dropped": np.zeros(n), "physics_unstable": np.zeros(n),
    }
    s.update({k: np.asarray(v, float) for k, v in over.items()})
    return s


def trial(experiment, condition, metrics, s=None, timeline=(), volume=None, cup="soft", i=0) -> TrialResult:
    spec = TrialSpec(experiment, condition, cup, i, i, "p.json", volume_ml=volume)
    return TrialResult(spec, dict(metrics), s if s is not None else series(10), 0.0, timeline=list(timeline))


def liftoff_trial(cup: str, latency_frames: int | None = 2) -> TrialResult:
    n = 60
    effort = np.full(n, 1200.0)
    fired = np.zeros(n)
    start = 24  # liftoff at t = 2 s
    if latency_frames is not None:
        k = start + latency_frames
        fired[k:k + 3] = 1.0
        effort[k:] = 1500.0
        effort[k + 1:] = 1800.0
        effort[k + 2:] = 2100.0
    s = series(n, effort=0.0, fired_slip=fired)
    s["effort"] = effort
    return trial("liftoff", "D", {}, s, timeline=[(start / HZ, start / HZ + 1.0, "liftoff")], cup=cup)


def synthetic_runs(tmp_path: Path | None = None) -> FidelityRuns:
    runs = FidelityRuns(cups=("soft", "hard"))
    runs.calibrations = {c: synthetic_calibration(c, tmp_path) for c in ("soft", "hard")}
    runs.liftoff = {"soft": [liftoff_trial("soft")], "hard": [liftoff_trial("hard", None)]}
    for i, cfg in enumerate("ABCD"):
        runs.ablation.append(trial("ablation", cfg, {"n_slip": 40 + i, "fn_peak": 60.0 + i, "effort_range": 3800.0,
                                                     "success": cfg == "D", "dropped": False, "deformed": cfg != "D",
                                                     "n_release": 5.0}))
    for vol in (45.0, 90.0):
        for cond in ("frozen", "reflex"):
            n = 60
            state = np.full(n, float(STATE_CODES["HOLDING"]))
            if cond == "frozen":
                state[24:] = STATE_CODES["FROZEN"]
            pos = np.full(n, 0.05)
            pos[40:] = 0.047
            s = series(n, position=pos)
            s["state"] = state
            m = {"success": cond == "reflex", "slip_pct": 40.0, "effort_range": 0.0 if cond == "frozen" else 3700.0,
                 "sy_peak": 2.0, "fn_min_weaker": 0.2, "water_poured_ml": 0.0, "drift_max_deg": 50.0,
                 "effort_max": 1200.0 if cond == "frozen" else 4500.0, "n_protect": 1 if vol == 90 else 0,
                 "dropped": False}
            runs.pour.append(trial("pour", cond, m, s, volume=vol))
    return runs


def by_key_ref(key: str) -> Reference:
    return _refs()[key]


# ---------------------------------------------------------------------- the paper's values
def test_reference_covers_every_cell_of_the_five_tables():
    per = {}
    for r in REFERENCES:
        per[r.source] = per.get(r.source, 0) + 1
    assert per["tab:thresholds"] == 14  # 7 parameters x 2 cups
    assert per["tab:sy_separation"] == 12  # every printed number (--- cells are not numbers)
    assert per["tab:cross_material"] == 17
    assert per["tab:ablation"] == 16  # 4 configs x (N_slip, F_n^peak, delta e, success)
    assert per["tab:pour_results"] == 18  # 4 rows x 5 columns, min F_n^L omitted for reflex ON
    keys = {r.key for r in REFERENCES}
    for stat in ("exp2/latency", "exp2/effort_rise/soft", "exp2/rise_time/soft", "cross/liftoff_peak/soft",
                 "cross/liftoff_peak/hard", "separation/push_min/hard", "cross/release_dcy/soft",
                 "cross/release_dcy/hard", "cross/sy_p95/soft", "cross/fn_static/hard"):
        assert stat in keys


def test_reference_validates_its_bounds():
    with pytest.raises(ValueError, match="unknown kind"):
        Reference("k", "s", "src", "c", "about", "1")
    with pytest.raises(ValueError, match="needs lo and hi"):
        Reference("k", "s", "src", "c", "range", "1-2", lo=1.0)


# ---------------------------------------------------------------------- the rule
def _ref(kind, **kw) -> Reference:
    return Reference("k", "s", "src", "c", kind, "text", **kw)


@pytest.mark.parametrize("value, verdict", [(0.20, "in"), (0.26, "in"), (0.14, "in"), (0.261, "out"),
                                            (0.139, "out"), (-0.2, "out")])
def test_point_within_30_percent(value, verdict):
    assert scorecard.judge(_ref("point", value=0.20), Measurement(value=value)) == verdict


def test_point_rule_on_a_negative_and_a_zero_paper_value():
    assert scorecard.judge(_ref("point", value=-10.0), Measurement(value=-7.0)) == "in"
    assert scorecard.judge(_ref("point", value=-10.0), Measurement(value=-6.9)) == "out"
    zero = _ref("point", value=0.0)
    assert scorecard.judge(zero, Measurement(value=0.0, k=0, n=5)) == "in"
    assert scorecard.judge(zero, Measurement(value=0.2, k=1, n=5)) == "out"


def test_range_and_one_sided_rules():
    rg = _ref("range", lo=0.43, hi=0.77)
    assert [scorecard.judge(rg, Measurement(value=v)) for v in (0.43, 0.6, 0.77, 0.42, 0.78)] == \
        ["in", "in", "in", "out", "out"]
    at_least = _ref("at_least", lo=90.0)
    assert scorecard.judge(at_least, Measurement(value=90.0)) == "in"
    assert scorecard.judge(at_least, Measurement(value=89.0)) == "out"
    below = _ref("below", hi=0.001)
    assert scorecard.judge(below, Measurement(value=0.0009)) == "in"
    assert scorecard.judge(below, Measurement(value=0.001)) == "out"  # "p < 0.001" is strict


def test_not_measured_counts_neither_way():
    rows = scorecard.build({"a": Measurement(value=1.0), "b": Measurement(reason="no such data")},
                           [_ref("point", value=1.0), *(dataclasses.replace(_ref("point", value=1.0), key=k)
                                                        for k in ("a", "b"))])
    assert [r.verdict for r in rows] == ["not measured", "in", "not measured"]
    assert rows[0].meas.reason == scorecard.NM_NO_MEASUREMENT
    t = scorecard.tally(rows)
    assert (t.n_in, t.n_measured, t.n_not) == (1, 1, 2)
    assert scorecard.summary_line(rows) == "Fidelity scorecard: 1 in / 1 measured statistics (2 not measured)"


# ---------------------------------------------------------------------- the statistics
def test_every_reference_key_is_measured_or_explained_even_without_runs():
    out = measure_all(FidelityRuns(cups=("hard",)))
    assert set(out) == {r.key for r in REFERENCES}
    assert not any(m.measured for m in out.values())  # nothing ran: no number may appear
    assert all(m.reason for m in out.values())
    assert "not calibrated" in out["thresholds/theta_s/soft"].reason
    assert "needs the soft cup" in out["ablation/success/D"].reason


def test_failed_calibration_is_named_in_the_rows():
    out = measure_all(FidelityRuns(cups=("soft", "hard"), failed={"soft": "noise and slip overlap"}))
    assert "calibration failed: noise and slip overlap" in out["thresholds/theta_s/soft"].reason
    assert "calibration failed" in out["pour/success/45ml/reflex"].reason


def test_statistics_from_synthetic_runs():
    runs = synthetic_runs()
    out = measure_all(runs)
    soft = runs.calibrations["soft"]
    assert set(out) == {r.key for r in REFERENCES}
    assert out["thresholds/theta_s/soft"].value == soft.params.theta_s
    assert out["thresholds/f_lim/hard"].value == runs.calibrations["hard"].params.f_lim
    assert not out["thresholds/gamma/soft"].measured and "design constant" in out["thresholds/gamma/soft"].reason
    # pooled noise P95 is the statistic theta_q is derived from
    assert out["separation/noise_p95/soft"].value == pytest.approx(soft.params.theta_q)
    assert out["separation/liftoff_n/soft"].value == 2 and out["separation/push_n/soft"].value == 2
    assert out["cross/fn_lr/soft"].value == pytest.approx(2.0, rel=0.1)
    assert out["cross/area_lr/soft"].value == pytest.approx(2.0)
    assert out["cross/fn_ratio"].value == pytest.approx(2.0, rel=0.05)
    assert out["cross/release_dcy/soft"].value > 3.0
    # Exp. 2 from the liftoff trials: soft responded 2 frames after liftoff, hard never
    assert out["exp2/response_rate"].k == 1 and out["exp2/response_rate"].n == 2
    assert out["exp2/latency"].value == pytest.approx(2 / HZ)
    assert out["exp2/effort_rise/soft"].value == pytest.approx(900.0)
    assert out["exp2/rise_time/soft"].value == pytest.approx(3 / HZ)
    assert out["exp2/n_responses/soft"].value == 3
    # Phase 2 / 3 from the trial metrics and series
    assert out["ablation/success/D"].k == 1 and out["ablation/success/A"].k == 0
    assert out["ablation/n_slip/B"].value == 41
    assert out["pour/success/90ml/reflex"].value == 1.0
    assert out["pour/tighten_mm"].value == pytest.approx(3.0)
    assert out["pour/lr_peak/90ml/frozen"].value == pytest.approx(2.0)
    assert out["pour/protect_trials/90ml"].k == 1 and out["pour/protect_trials/45ml"].k == 0
    assert out["pour/fisher"].value == pytest.approx(1 / 3)


def test_release_dips_are_the_calibration_rules_own():
    rec = synthetic_recording("soft")
    with pytest.warns(UserWarning):
        result = calibrate_thresholds(rec, base=ReflexParams())
    dips, loud = release_dcy_dips(rec, result.params)
    assert loud == 0
    np.testing.assert_allclose(dips, result.samples["release_dips"])


def test_liftoff_response_definitions():
    r = liftoff_response(liftoff_trial("soft", 3).series, [(2.0, 3.0, "liftoff")])
    assert r["responded"] and r["latency_s"] == pytest.approx(3 / HZ)
    assert (r["effort_before"], r["effort_peak"], r["effort_rise"]) == (1200.0, 2100.0, 900.0)
    assert r["rise_time_s"] == pytest.approx(3 / HZ) and r["n_responses"] == 3
    none = liftoff_response(liftoff_trial("soft", None).series, [(2.0, 3.0, "liftoff")])
    assert not none["responded"] and none["effort_rise"] == 0 and math.isnan(none["rise_time_s"])
    assert math.isnan(liftoff_response(liftoff_trial("soft").series, [])["latency_s"])


def test_statistics_module_never_reads_the_paper_values():
    tree = ast.parse(inspect.getsource(fidelity_stats))
    modules = {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    modules |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not any("fidelity_reference" in m for m in modules)
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    names |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    names |= {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
    assert not {n for n in names if n.startswith("PAPER_") or n in ("REFERENCES", "by_key")}


def test_simulated_column_does_not_change_with_the_paper_values(tmp_path):
    meas = measure_all(synthetic_runs())
    scaled = [dataclasses.replace(r, **{k: 7.0 * getattr(r, k) for k in ("value", "lo", "hi")
                                        if getattr(r, k) is not None}) for r in REFERENCES]
    a = scorecard.write_csv(scorecard.build(meas, REFERENCES), tmp_path / "a.csv")
    b = scorecard.write_csv(scorecard.build(meas, scaled), tmp_path / "b.csv")
    cols = ("key", "sim_value", "sim_sd", "sim_n", "sim_k", "wilson_lo", "wilson_hi", "detail")
    read = lambda p: [{c: row[c] for c in cols} for row in csv.DictReader(p.open())]  # noqa: E731
    assert read(a) == read(b)
    verdicts = lambda refs: [r.verdict for r in scorecard.build(meas, refs)]  # noqa: E731
    assert verdicts(REFERENCES) != verdicts(scaled)  # while the verdicts do follow the paper's values


# ---------------------------------------------------------------------- table, CSV, figure
def test_markdown_csv_and_figure_format(tmp_path):
    rows = scorecard.build(measure_all(synthetic_runs()))
    md = scorecard.markdown(rows, header="Command: `x`")
    t = scorecard.tally(rows)
    assert f"**{t.n_in} of {t.n_measured}**" in md and "Rule: A point value" in md and "Command: `x`" in md
    for source in ("tab:thresholds", "tab:sy_separation", "tab:cross_material", "tab:ablation", "tab:pour_results"):
        assert f"## {source}" in md and f"| {source} |" in md
    assert "## Not measured" in md and "`thresholds/gamma/soft`" in md
    table_lines = [ln for ln in md.splitlines() if ln.startswith("| ") and " | tab:" in ln]
    assert all(ln.count(" | ") == 7 for ln in table_lines)  # 8 columns, no stray pipes from the data
    assert "/1 = 100 % [" in md  # rates with a Wilson interval
    rare = scorecard.ScoreRow(by_key_ref("exp2/fpr/soft"), Measurement(value=1 / 1181, n=1181, k=1), "out")
    assert scorecard.format_sim(rare).startswith("1/1181 = 0.08 % [0.0")  # a rare alarm does not read as 0 %
    path = scorecard.write_csv(rows, tmp_path / "s.csv")
    got = list(csv.DictReader(path.open()))
    assert tuple(got[0]) == scorecard.CSV_COLUMNS and len(got) == len(REFERENCES)
    by = {r["key"]: r for r in got}
    assert by["thresholds/gamma/soft"]["verdict"] == "not measured" and by["thresholds/gamma/soft"]["sim_value"] == ""
    assert by["ablation/success/D"]["sim_k"] == "1" and by["ablation/success/D"]["wilson_lo"]
    assert float(by["thresholds/theta_c/soft"]["accepted_lo"]) == pytest.approx(-13.0)
    png = scorecard.figure(rows, tmp_path / "s.png")
    assert png is not None and png.stat().st_size > 10_000


def test_every_diagnosis_explains_rows_of_the_scorecard_and_no_row_has_two():
    keys = [r.key for r in REFERENCES]
    for d in fidelity_misses.DIAGNOSES:
        assert any(d.explains(k) for k in keys), f"{d.name!r} matches no scorecard row"
        assert d.docs.startswith("docs/") and (Path(__file__).parents[1] / d.docs.split(",")[0]).is_file()
    assert all(sum(d.explains(k) for d in fidelity_misses.DIAGNOSES) <= 1 for k in keys)


def test_a_diagnosis_is_shown_only_where_its_row_misses(tmp_path):
    ref_a, ref_lr = by_key_ref("ablation/success/A"), by_key_ref("cross/fn_lr/soft")
    ref_free = by_key_ref("thresholds/f_lim/soft")
    assert fidelity_misses.diagnosis_for(ref_free.key) is None
    five = Measurement(value=0.8, k=4, n=5)
    missing = [scorecard.ScoreRow(ref_a, five, "out"), scorecard.ScoreRow(ref_lr, Measurement(value=1.2), "out"),
               scorecard.ScoreRow(ref_free, Measurement(value=20.0), "out")]
    md = scorecard.markdown(missing)
    assert "## Why the misses miss" in md and "2 of the 3 misses have a measured cause" in md
    assert "**Phase 2: the over-squeeze's dent is bounded by the stroke closure** (`ablation/success/A`)" in md
    assert "**Not diagnosed yet:** `thresholds/f_lim/soft`." in md
    every = scorecard.markdown(missing[:2])
    assert "2 of the 2 misses have a measured cause (`experiments/fidelity_misses.py`)." in every
    assert "not diagnosed yet" not in every.lower()
    by = {r["key"]: r for r in csv.DictReader(scorecard.write_csv(missing, tmp_path / "s.csv").open())}
    assert by["cross/fn_lr/soft"]["diagnosis"] == "Two sensors that see the same contact" and by[ref_free.key]["diagnosis"] == ""
    inside = scorecard.ScoreRow(ref_a, Measurement(value=0.0, k=0, n=5), "in")
    assert inside.diagnosis is None and "Why the misses miss" not in scorecard.markdown([inside])


# ---------------------------------------------------------------------- runner and CLI
def test_cli_registers_fidelity_with_paper_defaults():
    a = build_parser().parse_args(["fidelity"])
    assert (a.trials, a.cups, a.out, a.calib_episodes, a.static_hold_s) == (5, ["soft", "hard"], "results/fidelity",
                                                                           6, 20.0)


def test_cli_rejects_bad_arguments(tmp_path, capsys):
    assert main(["fidelity", "--trials", "0", "--out", str(tmp_path), "--no-progress"]) == 2
    assert "--trials must be a positive integer" in capsys.readouterr().err


def test_runner_uses_the_fresh_calibration_everywhere(tmp_path, monkeypatch, capsys):
    runs = synthetic_runs(tmp_path / "out")
    seen = {}

    def fake_calibrate(job):
        cal = runs.calibrations[job.cup]
        assert Path(job.out_dir) == tmp_path / "out" / f"calibration_{job.cup}"
        return cal

    def fake_liftoff(spec):
        seen.setdefault("liftoff", set()).add(spec.params_path)
        return next(r for r in runs.liftoff[spec.cup])

    def fake_phase(name, results):
        def run(**kw):
            seen[name] = kw["params_path"]
            return ExperimentResult(out=Path(kw["out"]), results=results, table="")
        return run

    monkeypatch.setattr(fidelity, "calibrate_cup", fake_calibrate)
    monkeypatch.setattr(fidelity, "run_liftoff_trial", fake_liftoff)
    monkeypatch.setattr(fidelity, "run_ablation", fake_phase("ablation", runs.ablation))
    monkeypatch.setattr(fidelity, "run_pour", fake_phase("pour", runs.pour))
    rc = main(["fidelity", "--trials", "1", "--workers", "1", "--out", str(tmp_path / "out"), "--no-progress"])
    assert rc == 0
    fresh = {c: runs.calibrations[c].params_path for c in ("soft", "hard")}
    assert seen["liftoff"] == set(fresh.values())
    assert seen["ablation"] == seen["pour"] == fresh["soft"]
    assert str(shipped_params_path("soft")) not in seen.values()
    printed = capsys.readouterr().out
    assert printed.strip().splitlines()[-1].startswith("Fidelity scorecard: ")
    for name in ("scorecard.md", "scorecard.csv", "scorecard.png", "run.json", "runs.pkl"):
        assert (tmp_path / "out" / name).is_file()
    md = (tmp_path / "out" / "scorecard.md").read_text()
    assert "tactilereflex fidelity --trials 1 --workers 1" in md and "never the shipped files" in md
    engines = json.loads((tmp_path / "out" / "run.json").read_text())["engines"]
    assert engines == engine_versions() and f"MuJoCo {engines['mujoco']}, OpenCV {engines['opencv']}" in md
    # the saved runs rebuild the same scorecard without simulating
    (tmp_path / "out" / "scorecard.csv").unlink()
    assert main(["fidelity", "--rescore", "--out", str(tmp_path / "out")]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1] == printed.strip().splitlines()[-1]
    rescored = (tmp_path / "out" / "scorecard.md").read_text()
    assert "the simulation was not rerun" in rescored
    assert rescored.split("| source | in |")[1] == md.split("| source | in |")[1]  # same rows, same verdicts


def test_the_backend_reaches_every_stage(tmp_path, monkeypatch, capsys):
    """--backend ray --address ADDR: the calibration's protocol episodes, the liftoffs, Phase 2 and
    Phase 3 all run there, and the scorecard says where."""
    runs = synthetic_runs(tmp_path / "out")
    seen = []

    def fake_calibrate(job):
        seen.append(("calibrate", job.backend, job.address, job.workers))
        return runs.calibrations[job.cup]

    def fake_trials(specs, fn, **kw):
        seen.append(("liftoff", kw["backend"], kw["address"], kw["workers"]))
        return [runs.liftoff[s.cup][0] for s in specs]

    def fake_phase(name, results):
        def run(**kw):
            seen.append((name, kw["backend"], kw["address"], kw["workers"]))
            return ExperimentResult(out=Path(kw["out"]), results=results, table="")
        return run

    monkeypatch.setattr(fidelity, "calibrate_cup", fake_calibrate)
    monkeypatch.setattr(fidelity.common, "run_trials", fake_trials)
    monkeypatch.setattr(fidelity, "run_ablation", fake_phase("ablation", runs.ablation))
    monkeypatch.setattr(fidelity, "run_pour", fake_phase("pour", runs.pour))
    out = tmp_path / "out"
    assert main(["fidelity", "--trials", "1", "--backend", "ray", "--address", "auto", "--out", str(out),
                 "--no-progress"]) == 0
    assert {stage for stage, *_ in seen} == {"calibrate", "liftoff", "ablation", "pour"}
    assert all(tuple(where) == ("ray", "auto", None) for _, *where in seen), seen
    md = (out / "scorecard.md").read_text()
    assert "tactilereflex fidelity --trials 1 --backend ray --address auto" in md and "Ray (cluster auto)" in md
    assert "Ray (cluster auto)" in capsys.readouterr().out


def test_rescore_without_a_run_exits_2(tmp_path, capsys):
    assert main(["fidelity", "--rescore", "--out", str(tmp_path)]) == 2
    assert "runs.pkl not found" in capsys.readouterr().err


@pytest.mark.slow
def test_tiny_real_fidelity_run(tmp_path):
    res = fidelity.run_fidelity(trials=1, workers=2, out=tmp_path, cups=("soft",), calib_episodes=1,
                                static_hold_s=12.0, progress=False)
    by = {r.ref.key: r for r in res.rows}
    params = ReflexParams.load(tmp_path / "calibration_soft" / "params.json")
    assert by["thresholds/theta_s/soft"].meas.value == params.theta_s
    assert "not calibrated" in by["thresholds/theta_s/hard"].meas.reason
    assert by["ablation/success/D"].meas.n == 1 and by["pour/success/45ml/reflex"].meas.n == 1
    assert by["exp2/response_rate"].meas.n == 1
    for name in ("scorecard.md", "scorecard.csv", "scorecard.png", "run.json", "liftoff/trials.csv",
                 "ablation/trials.csv", "pour/trials.csv"):
        assert (tmp_path / name).is_file()
