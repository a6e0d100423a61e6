"""Calibration math: percentiles on distributions with known quantiles, the gap rules, errors, report."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from tactilereflex_gym.reflex import (
    CalibrationRecording,
    ReflexParams,
    TactileProxies,
    calibrate_thresholds,
    estimate_noise_floor,
    write_calibration,
)
from tactilereflex_gym.reflex import calibration as cal
from tactilereflex_gym.reflex.synthetic import synthetic_protocol


def _recording(rng, n_static=20000, slip_peaks=(0.5, 0.8, 0.6, 0.9), dips=(-12.0, -20.0, -15.0),
               onsets=(2.0, 3.0), sy_noise=None, backend="farneback_roi") -> CalibrationRecording:
    """A hand-built recording whose static-hold statistics have known quantiles."""
    rows = []

    def add(fn, sy, cy, event, slip, support=(5000, 5000)):
        rows.append((fn, sy, support, cy, event, slip))

    for _ in range(1000):  # open gripper: no-contact noise of F_n (tiny specks that survived opening)
        add((float(rng.uniform(0, 0.01)), float(rng.uniform(0, 0.01))), (0.0, 0.0), math.nan, "none", False, (0, 0))
    for k, on in enumerate(onsets):  # closings: no contact, then dual contact at F_n = on
        for _ in range(5):
            add((0.0, 0.0), (0.0, 0.0), math.nan, "closing", False, (0, 0))
        add((on, on * 3), (0.0, 0.0), 200.0, "closing", False)
        add((on * 2, on * 4), (0.0, 0.0), 200.0, "closing", False)
        if k == 0:
            # static hold: S_y ~ U(0, 0.1) (P95 = 0.095, P99.9 = 0.0999), F_n max ~ U(10, 20)
            sy = rng.uniform(0, 0.1, (n_static, 2)) if sy_noise is None else sy_noise
            fn = np.stack([rng.uniform(10, 20, n_static), rng.uniform(1, 5, n_static)], axis=1)
            cy = 200.0 + rng.normal(0, 0.05, n_static)
            for i in range(n_static):
                add(tuple(fn[i]), tuple(sy[i]), cy[i], "static", False)
    for peak in slip_peaks:
        add((15.0, 3.0), (peak * 0.5, 0.02), 200.0, "liftoff", True)
        add((15.0, 3.0), (0.03, peak), 200.0, "liftoff", True)  # peak on the right sensor
        for _ in range(20):
            add((15.0, 3.0), (0.02, 0.02), 200.0, "none", False)
    for dip in dips:  # CoP steps up by |dip| for 3 frames, then settles back
        for _ in range(3):
            add((15.0, 3.0), (0.02, 0.02), 200.0 + dip / (1 - 0.02), "release", False)
        for _ in range(200):
            add((15.0, 3.0), (0.02, 0.02), 200.0, "none", False)
    fn, sy, sup, cy, ev, slip = zip(*rows, strict=True)
    return CalibrationRecording(fn_raw=fn, sy_raw=sy, support=sup, cop_y_mean=cy, event=ev, slip_true=slip,
                                tau=6.0, n_min=200, flow_backend=backend)


@pytest.fixture(scope="module")
def result():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # enough samples: no few-sample warning expected
        return calibrate_thresholds(_recording(np.random.default_rng(0)))


def test_static_percentiles_match_known_quantiles(result):
    d = result.derivations
    assert d["theta_q"].value == pytest.approx(0.095, abs=0.002)  # P95 of U(0, 0.1)
    assert d["theta_q"].n_samples == 2 * 20000
    assert d["f_lim"].value == pytest.approx(19.99, abs=0.01)  # P99.9 of the max sensor, U(10, 20)
    assert d["theta_s"].details["noise_p99_9"] == pytest.approx(0.0999, abs=0.0005)


def test_theta_s_gap_rule(result):
    d = result.derivations["theta_s"]
    assert d.details["weakest_slip"] == pytest.approx(0.5)
    assert d.value == pytest.approx(0.5 * (d.details["noise_p99_9"] + 0.5))
    assert d.n_events == 4
    assert result.insample.tpr == 1.0 and result.insample.fpr == 0.0
    assert result.heldout.n_events == 2 and result.heldout.tpr == 1.0 and result.heldout.fpr == 0.0


def test_the_static_hold_fpr_counts_only_static_hold_frames():
    # alarms in the quiet gaps after the releases count in the all-quiet-frame FPR only; alarms inside
    # the static hold count in both (the paper's FPR is over its static holds)
    rec = _recording(np.random.default_rng(3))
    held_out = (np.arange(len(rec)) // 50) % 2 == 1
    static = rec.event == "static"
    gaps = np.flatnonzero((rec.event == "none") & rec.in_contact.all(axis=1) & held_out)[-100:]
    rec.sy_raw[gaps, 0] = 0.45
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        quiet_only = calibrate_thresholds(rec, base=ReflexParams())
    assert quiet_only.heldout.false_alarms == 100
    assert quiet_only.heldout_static.false_alarms == 0
    assert quiet_only.heldout_static.n_frames == int(np.sum(static & held_out))
    rec.sy_raw[np.flatnonzero(static & held_out)[:3], 1] = 0.45
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        both = calibrate_thresholds(rec, base=ReflexParams())
    assert both.heldout_static.false_alarms == 3
    assert both.heldout.false_alarms == 103


def test_theta_c_and_f_stop_rules(result):
    d = result.derivations["theta_c"]
    assert d.details["weakest_dip"] == pytest.approx(-12.0, abs=0.01)
    noise = d.details["noise_p0_1"]
    assert -0.3 < noise < 0  # static CoP noise N(0, 0.05) px
    assert d.value == pytest.approx(-12.0 + 0.1 * (noise + 12.0), abs=0.01)
    assert result.params.theta_c == d.value
    assert result.params.f_stop == 2.0  # weakest onset min(F_n L, R)


def test_params_are_valid_and_round_trip(result, tmp_path):
    paths = write_calibration(result, tmp_path)
    assert set(paths) == {"params", "text", "markdown", "png"}
    loaded = ReflexParams.load(paths["params"])
    assert loaded == result.params
    text = paths["text"].read_text()
    assert "theta_s" in text and "TPR 100.0%" in text
    assert paths["png"].stat().st_size > 10_000
    table = [ln for ln in paths["markdown"].read_text().splitlines() if ln.startswith("| ")]
    assert len(table) == 8  # header + 7 thresholds; the rules' |I - I_ref| must not split cells
    assert all(ln.replace("\\|", "").count("|") == 7 for ln in table)
    json.loads(paths["params"].read_text())


def test_overlap_raises():
    rng = np.random.default_rng(1)
    rec = _recording(rng, n_static=2000, slip_peaks=(0.5, 0.05))
    with pytest.raises(ValueError) as info:
        calibrate_thresholds(rec)
    noise = float(np.percentile(rec.sy_raw[rec.event == "static"].ravel(), 99.9))
    assert str(info.value) == cal.ERR_SLIP_OVERLAP.format(noise=noise, weakest=0.05)


@pytest.mark.filterwarnings("ignore:.*from only")
def test_missing_static_and_slip():
    rng = np.random.default_rng(2)
    with pytest.raises(ValueError) as info:
        calibrate_thresholds(_recording(rng, n_static=50))
    assert str(info.value) == cal.ERR_NO_STATIC.format(n=50, need=cal.MIN_STATIC)
    with pytest.raises(ValueError) as info:
        calibrate_thresholds(_recording(rng, n_static=500, slip_peaks=()))
    assert str(info.value) == cal.ERR_NO_SLIP


def test_missing_release_keeps_base_with_warning():
    base = ReflexParams()
    with pytest.warns(UserWarning, match="theta_c"):
        res = calibrate_thresholds(_recording(np.random.default_rng(3), n_static=2000, dips=()), base=base)
    assert res.params.theta_c == base.theta_c and not res.derivations["theta_c"].derived


def test_backend_mismatch():
    rec = _recording(np.random.default_rng(4), n_static=500, backend="dis")
    with pytest.raises(ValueError) as info:
        calibrate_thresholds(rec, base=ReflexParams())
    assert str(info.value) == cal.ERR_BACKEND_MISMATCH.format(rec="dis", base="farneback_roi")


def test_recording_shape_errors():
    with pytest.raises(ValueError) as info:
        CalibrationRecording(fn_raw=np.zeros((5, 3)), sy_raw=np.zeros((5, 2)), support=np.zeros((5, 2)),
                             cop_y_mean=np.zeros(5), event=["static"] * 5, slip_true=[False] * 5,
                             tau=6, n_min=200, flow_backend="dis")
    assert str(info.value) == cal.ERR_RECORDING_WIDTH.format(name="fn_raw", shape=(5, 3))
    with pytest.raises(ValueError) as info:
        CalibrationRecording(fn_raw=np.zeros((5, 2)), sy_raw=np.zeros((5, 2)), support=np.zeros((5, 2)),
                             cop_y_mean=np.zeros(4), event=["static"] * 5, slip_true=[False] * 5,
                             tau=6, n_min=200, flow_backend="dis")
    assert str(info.value) == cal.ERR_RECORDING_LENGTH.format(name="cop_y_mean", got=4, n=5)


def test_noise_floor_is_the_p98_of_di():
    rng = np.random.default_rng(5)
    ref = rng.integers(60, 140, (120, 160)).astype(np.uint8)
    frames = [np.clip(ref + rng.normal(0, 2.0, ref.shape).round(), 0, 255).astype(np.uint8) for _ in range(20)]
    nf = estimate_noise_floor(frames, ref, ReflexParams(brightness_compensation=False))
    d_i = np.concatenate([np.abs(f.astype(int) - ref).ravel() for f in frames])
    assert nf.tau == np.percentile(d_i, 98, method="inverted_cdf")
    assert 4 <= nf.tau <= 6  # |N(0, 2)| has P98 = 2.33 * 2 = 4.65 before rounding
    assert np.mean(d_i > nf.tau) <= 0.02
    assert nf.n_min == max(25, nf.max_noise_support + 1) and nf.n_frames == 20
    with pytest.raises(ValueError) as info:
        estimate_noise_floor([], ref)
    assert str(info.value) == cal.ERR_NO_NOISE_FRAMES
    with pytest.raises(ValueError) as info:
        estimate_noise_floor([ref[:60]], ref)
    assert str(info.value) == cal.ERR_NOISE_SHAPE.format(index=0, shape=(60, 160), ref=(120, 160))


def test_end_to_end_on_synthetic_protocol(tmp_path):
    frames = list(synthetic_protocol((120, 160), seed=3, static_frames=1100))
    free = [f for f in frames if not f.grasp]
    nl = estimate_noise_floor([f.left for f in free[1:]], free[0].left)
    nr = estimate_noise_floor([f.right for f in free[1:]], free[0].right)
    p = ReflexParams(tau=max(nl.tau, nr.tau), n_min=max(nl.n_min, nr.n_min), parallel_sensors=False)
    px = TactileProxies(p)
    px.set_reference(free[0].left, free[0].right)
    readings = [px.update(f.left, f.right, refresh_reference=not f.grasp) for f in frames]
    rec = CalibrationRecording.from_readings(readings, [f.event for f in frames], [f.slip_true for f in frames], p,
                                             noise=[nl, nr])
    rec = CalibrationRecording.load(rec.save(tmp_path / "rec.npz"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # short synthetic run: few-sample warnings expected
        res = calibrate_thresholds(rec)
    assert res.insample.tpr == 1.0 and res.heldout.tpr == 1.0
    assert res.heldout.fpr == 0.0
    assert res.params.theta_q < res.params.theta_s < min(res.samples["slip_peaks"])
    assert res.params.theta_c < 0 and res.params.f_stop < res.params.f_lim
    assert write_calibration(res, tmp_path / "out")["png"].exists()
