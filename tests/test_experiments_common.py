"""Trial pool, seeds and calibrated-parameter resolution of the experiment runners."""

from __future__ import annotations

import numpy as np
import pytest

from tactilereflex_gym.experiments import common
from tactilereflex_gym.experiments.common import TrialResult, TrialSpec
from tactilereflex_gym.reflex.params import ReflexParams


def _square_trial(spec: TrialSpec) -> TrialResult:
    # a top-level function so that spawned workers can import it
    if spec.options.get("fail"):
        raise RuntimeError("boom")
    rng = np.random.default_rng(spec.seed)
    return TrialResult(spec=spec, metrics={"success": True, "x": float(rng.random())}, series={}, wall_s=0.0)


def _specs(n, **options):
    seeds = common.trial_seeds(7, n)
    return [TrialSpec("t", "c", "soft", i, s, "p.json", options=dict(options)) for i, s in enumerate(seeds)]


def test_trial_seeds_are_deterministic_distinct_and_prefix_stable():
    a = common.trial_seeds(0, 5)
    assert a == common.trial_seeds(0, 5)
    assert len(set(a)) == 5
    assert common.trial_seeds(0, 50)[:5] == a  # N=5 trials are the first five of N=50
    assert common.trial_seeds(1, 5) != a


def test_run_trials_parallel_matches_serial_and_keeps_order():
    specs = _specs(4)
    serial = common.run_trials(specs, _square_trial, workers=1, progress=False)
    parallel = common.run_trials(specs, _square_trial, workers=2, progress=False)
    assert [r.spec.trial for r in parallel] == [0, 1, 2, 3]
    assert [r.metrics["x"] for r in parallel] == [r.metrics["x"] for r in serial]
    assert all(r.wall_s >= 0 for r in parallel)


@pytest.mark.parametrize("workers", [1, 2])
def test_failing_trial_aborts_with_its_label(workers):
    specs = _specs(2, fail=True)
    with pytest.raises(RuntimeError, match=r"trial t/soft/c/trial\d failed"):
        common.run_trials(specs, _square_trial, workers=workers, progress=False)


@pytest.mark.parametrize("workers", [0, -1, 1.5, "2"])
def test_bad_workers_raise(workers):
    with pytest.raises(ValueError, match="--workers must be a positive integer"):
        common.run_trials(_specs(1), _square_trial, workers=workers, progress=False)


def test_missing_calibration_fails_with_instructions(tmp_path):
    with pytest.raises(FileNotFoundError) as exc:
        common.resolve_calibrated_params("soft", tmp_path / "nope.json")
    assert "tactilereflex calibrate --cup soft" in str(exc.value)
    assert "never typed in" in str(exc.value)


def test_calibration_file_is_loaded(tmp_path):
    path = ReflexParams(theta_s=0.42, source="test").save(tmp_path / "params.json")
    params, used = common.resolve_calibrated_params("soft", path)
    assert params.theta_s == 0.42 and used == path


def test_unknown_cup_raises():
    with pytest.raises(ValueError, match="unknown cup"):
        common.resolve_calibrated_params("glass")


def test_row_has_condition_and_success_columns():
    r = _square_trial(_specs(1)[0])
    row = r.row()
    assert list(row)[:2] == ["experiment", "condition"] and row["success"] is True


def test_calibrated_resolution_reaches_the_sim_env():
    from tactilereflex_gym.experiments.trial import sim_env_kwargs, tactile_resolution

    p = ReflexParams(source="test", notes={"tactile_resolution": [320, 240]})
    assert tactile_resolution(p) == (320, 240)
    kw = sim_env_kwargs(p, {"randomize": True})
    assert (kw["tactile"].width, kw["tactile"].height) == (320, 240) and kw["randomize"]
    assert "tactile" not in sim_env_kwargs(ReflexParams(source="test"), {})


def test_report_paths_are_reproducible_on_another_machine(tmp_path, monkeypatch):
    assert common.display_path(common.shipped_params_path("soft")) == "tactilereflex_gym/data/calibrated_soft.json"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cal").mkdir()
    assert common.display_path(tmp_path / "cal" / "params.json") == "cal/params.json"
    outside = tmp_path.parent / "elsewhere.json"
    assert common.display_path(outside) == str(outside.resolve())
