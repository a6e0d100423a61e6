"""The trial executors: the process pool and the Ray backend give the same per-trial results.

The Ray tests start one local 2-CPU Ray instance for the module (skipped where Ray is not
installed: it is the optional ``[scale]`` extra).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from test_experiments_integration import FAKE_ID

from tactilereflex_gym.experiments import common, executor
from tactilereflex_gym.experiments.common import TrialResult, TrialSpec
from tactilereflex_gym.experiments.phase2_ablation import run_ablation
from tactilereflex_gym.experiments.phase3_pour import run_pour
from tactilereflex_gym.reflex.params import ReflexParams


def _trial(spec: TrialSpec) -> TrialResult:
    if spec.options.get("fail_trial") == spec.trial:
        raise RuntimeError("boom")
    rng = np.random.default_rng(spec.seed)
    return TrialResult(spec=spec, metrics={"x": float(rng.random())}, series={}, wall_s=0.0)


def _specs(n, **options):
    return [TrialSpec("t", "c", "soft", i, s, "p.json", options=dict(options))
            for i, s in enumerate(common.trial_seeds(3, n))]


def test_unknown_backend_and_address_without_ray_are_refused():
    with pytest.raises(ValueError, match="--backend must be one of"):
        executor.make_executor("dask")
    with pytest.raises(ValueError, match="names a Ray cluster: use it with --backend ray"):
        executor.make_executor("process", 2, address="auto")


def test_missing_ray_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(RuntimeError) as exc:
        common.run_trials(_specs(2), _trial, workers=None, backend="ray", progress=False)
    assert str(exc.value).startswith(executor.ERR_RAY_MISSING.split("(")[0])
    assert 'pip install "tactilereflex-gym[scale]"' in str(exc.value)


@pytest.mark.parametrize("runner", ["stress", "fidelity"])
def test_missing_ray_stops_a_runner_before_it_works(runner, monkeypatch, tmp_path, capsys):
    """No calibration is started (and none recorded as failed): exit 2 with the install hint."""
    from tactilereflex_gym.cli import main
    from tactilereflex_gym.experiments import fidelity, stress

    monkeypatch.setitem(sys.modules, "ray", None)

    def never(*args, **kwargs):
        raise AssertionError("work started without its backend")

    monkeypatch.setattr(stress, "calibrated_params", never)
    monkeypatch.setattr(fidelity, "calibrate_cup", never)
    out = tmp_path / "out"
    assert main([runner, "--trials", "1", "--backend", "ray", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"tactilereflex {runner}: error:" in err and 'pip install "tactilereflex-gym[scale]"' in err
    assert not out.exists()


def test_process_failure_names_label_and_seed():
    specs = _specs(3, fail_trial=1)
    with pytest.raises(RuntimeError, match=rf"trial t/soft/c/trial1 failed: .*boom.*seed {specs[1].seed}"):
        common.run_trials(specs, _trial, workers=2, progress=False)


@pytest.fixture(scope="module")
def ray_executor():
    pytest.importorskip("ray")
    ex = executor.RayExecutor(num_cpus=2)
    yield ex
    ex.close()


@pytest.fixture
def params_file(tmp_path):
    return ReflexParams(source="test").save(tmp_path / "params.json")


def test_ray_keeps_order_and_reports_a_failing_trial_with_its_seed(ray_executor):
    specs = _specs(5)
    ray = common.run_trials(specs, _trial, executor=ray_executor, progress=False)
    local = common.run_trials(specs, _trial, workers=1, progress=False)
    assert [r.spec.trial for r in ray] == list(range(5))
    assert [r.metrics for r in ray] == [r.metrics for r in local]
    bad = _specs(4, fail_trial=2)
    with pytest.raises(RuntimeError, match=rf"trial t/soft/c/trial2 failed: .*boom.*seed {bad[2].seed}"):
        common.run_trials(bad, _trial, executor=ray_executor, progress=False)


def _rows(res):
    # repr: NaN metrics (unknown spill in the fake env) compare equal to themselves
    return [{k: repr(v) for k, v in r.row().items() if k not in ("wall_s", "video")} for r in res.results]


def test_ray_runners_equal_process_runners(ray_executor, params_file, tmp_path):
    # the runners with --backend ray (on the module's instance: ray.init is not repeated) against
    # the process pool, same seeds: every metric of every trial identical, series too
    kw = dict(trials=2, params_path=params_file, env_id=FAKE_ID, progress=False, video=False)
    pour_p = run_pour(out=tmp_path / "pp", volumes=[45], workers=2, **kw)
    pour_r = run_pour(out=tmp_path / "pr", volumes=[45], backend="ray", **kw)
    abl_p = run_ablation(out=tmp_path / "ap", configs=("A", "D"), workers=1, **kw)
    abl_r = run_ablation(out=tmp_path / "ar", configs=("A", "D"), backend="ray", workers=2, **kw)
    for a, b in ((pour_p, pour_r), (abl_p, abl_r)):
        assert _rows(a) == _rows(b) and len(_rows(a)) == 4
        for x, y in zip(a.results, b.results, strict=True):
            assert x.series.keys() == y.series.keys()
            assert all(np.array_equal(x.series[k], y.series[k], equal_nan=True) for k in x.series)
    assert "Ray (local instance" in (tmp_path / "pr" / "table.md").read_text()


@pytest.mark.slow  # MuJoCo protocol episodes
def test_ray_calibration_equals_one_process(ray_executor, tmp_path):
    from tactilereflex_gym.experiments.phase1_calibration import run_sim_calibration
    from tactilereflex_gym.sim.tactile import TactileConfig

    kw = dict(cup="soft", episodes=2, static_hold_s=6.0, progress=False, tactile=TactileConfig(width=160, height=120))
    one, p1 = run_sim_calibration(out_dir=tmp_path / "one", workers=1, **kw)
    ray, p2 = run_sim_calibration(out_dir=tmp_path / "ray", backend="ray", **kw)
    assert p1["params"].read_text() == p2["params"].read_text()
    a, b = np.load(p1["recording"]), np.load(p2["recording"])
    assert sorted(a.files) == sorted(b.files)
    assert all(np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f") for k in a.files)
    assert one.params.theta_s == ray.params.theta_s


@pytest.mark.slow  # MuJoCo pours
def test_ray_stress_equals_process(ray_executor, tmp_path):
    from importlib import resources

    from tactilereflex_gym.experiments.stress import run_stress

    shipped = resources.files("tactilereflex_gym") / "data" / "calibrated_soft_160x120.json"
    kw = dict(trials=1, conditions=["vol30"], params={"soft": str(shipped)}, progress=False)
    local = run_stress(out=tmp_path / "p", workers=1, **kw)
    ray = run_stress(out=tmp_path / "r", backend="ray", **kw)
    assert _rows(local) == _rows(ray) and len(_rows(ray)) == 2  # D and R
    assert "Ray (local instance" in (tmp_path / "r" / "table.md").read_text()
