"""The Phase 2 / Phase 3 runners end to end on a fast fake env (no MuJoCo), with the real wrappers.

The fake is the wrappers' synthetic grasp env plus the privileged keys the runners read (drift,
water poured) and a demonstration trajectory; it is a plumbing check, not a physics result.
"""

from __future__ import annotations

import numpy as np
import pytest

from tactilereflex_gym.experiments import report
from tactilereflex_gym.experiments.phase2_ablation import run_ablation
from tactilereflex_gym.experiments.phase3_pour import run_pour
from tactilereflex_gym.policies.trajectory import JointTrajectory
from tactilereflex_gym.reflex.params import ReflexParams
from tactilereflex_gym.wrappers.synthetic_env import SyntheticGraspEnv

pytestmark = pytest.mark.slow  # Phase 2/3 trials in MuJoCo

FAKE_ID = f"{__name__}:FakeExperimentEnv"


class FakeExperimentEnv(SyntheticGraspEnv):
    """Synthetic grasp with the Pour-v0 / GraspPerturb-v0 constructor and privileged info keys."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 12}

    def __init__(self, cup: str = "soft", volume_ml: float | None = None, render_mode: str | None = None):
        super().__init__(frame_shape=(48, 64), duration_s=5.0, friction=0.3 if volume_ml is None else 0.25,
                         mass_kg=0.05 + (volume_ml or 0.0) / 1000.0)
        self.render_mode = render_mode
        self.poured = 0.0

    @staticmethod
    def demo_trajectory() -> JointTrajectory:
        t = np.array([0.0, 4.0])
        return JointTrajectory(t, np.zeros((2, 6)), np.zeros(2), np.full(2, 1200.0))

    def reset(self, *, seed=None, options=None):
        self.poured = 0.0
        obs, info = super().reset(seed=seed, options=options)
        return obs, self._extra(info)

    def step(self, action):
        obs, r, term, trunc, info = super().step(action)
        if self.t > 3.0 and not self.dropped and self.slide_m < 0.004:
            self.poured += 1.0
        return obs, r, term, trunc, self._extra(info)

    def _extra(self, info):
        info = dict(info)
        info.update(drift_angle_deg=2000.0 * self.slide_m, water_poured_ml=self.poured, permanent_set_mm=0.0,
                    physics_unstable=False)
        return info

    def render(self):
        return np.full((60, 80, 3), 128, np.uint8)


@pytest.fixture
def params_file(tmp_path):
    # stands in for a calibration output; the values are the dataclass defaults, not tuned
    return ReflexParams(source="test").save(tmp_path / "params.json")


def test_ablation_end_to_end(tmp_path, params_file):
    res = run_ablation(trials=2, out=tmp_path / "abl", params_path=params_file, env_id=FAKE_ID,
                       progress=False, video=True)
    rows = report.read_csv(res.files["csv"])
    assert len(rows) == 8 and {r["condition"] for r in rows} == {"A", "B", "C", "D"}
    assert all(r["success"] in ("0", "1") for r in rows)
    assert all(int(r["steps"]) > 0 for r in rows)
    # paired design: trial i has one seed across configs
    assert len({(r["trial"], r["seed"]) for r in rows}) == 2
    assert res.files["figure"].stat().st_size > 0 and res.files["table"].read_text().count("| D: Full") == 1
    assert sorted(k for k in res.files if k.startswith("video_")) == ["video_A", "video_B", "video_C", "video_D"]
    assert all(res.files[f"video_{c}"].exists() for c in "ABCD")
    # the reflex held in every trial (the fake object is grasped)
    assert all(r["reached_holding"] == "1" for r in rows)


def test_pour_end_to_end_and_parallel_equals_serial(tmp_path, params_file):
    kw = dict(volumes=[45, 90], trials=1, params_path=params_file, env_id=FAKE_ID, progress=False)
    serial = run_pour(out=tmp_path / "s", workers=1, video=True, **kw)
    parallel = run_pour(out=tmp_path / "p", workers=2, video=False, **kw)
    rows = report.read_csv(serial.files["csv"])
    assert len(rows) == 4 and {r["condition"] for r in rows} == {"frozen", "reflex"}
    frozen = [r for r in rows if r["condition"] == "frozen"]
    assert all(float(r["effort_range"]) == 0.0 for r in frozen)  # frozen effort by construction
    # our slip fraction over the execution phase counts exactly the wrapper's FROZEN_SLIP frames
    assert all(int(r["slip_frames"]) == int(r["n_frozen_slip"]) for r in frozen)
    for a, b in zip(serial.results, parallel.results, strict=True):
        assert a.spec.label == b.spec.label
        assert a.metrics["slip_pct"] == b.metrics["slip_pct"]
        assert a.metrics["water_poured_ml"] == b.metrics["water_poured_ml"]
    assert "Fisher exact test (all volumes)" in serial.table
    assert (tmp_path / "s" / "pour_timeseries.png").exists()
    assert len([k for k in serial.files if k.startswith("video_")]) == 4


def test_runner_refuses_missing_calibration(tmp_path):
    with pytest.raises(FileNotFoundError, match="never typed in"):
        run_pour(trials=1, out=tmp_path, params_path=tmp_path / "missing.json", env_id=FAKE_ID, progress=False)
