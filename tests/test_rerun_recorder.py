"""RerunRecorder: an episode written to .rrd and read back (images, proxies, thresholds, commands,
state, firings, ground truth), the import guard, and the runners' --rerun."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from tactilereflex_gym.reflex import ReflexParams
from tactilereflex_gym.wrappers import TactileReflexWrapper
from tactilereflex_gym.wrappers import rerun_recorder as rrmod
from tactilereflex_gym.wrappers.synthetic_env import SyntheticGraspEnv

pytest.importorskip("rerun", reason="rerun-sdk (the [viz] extra) is not installed")

N_STEPS = 60


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    params = ReflexParams.preset("soft")
    env = TactileReflexWrapper(SyntheticGraspEnv(), params=params)
    path = tmp_path_factory.mktemp("rrd") / "ep.rrd"
    env.reset(seed=2)
    infos, frames, masks = [], [], []
    with rrmod.RerunRecorder(path, params=params, name="synthetic") as rec:
        for k in range(N_STEPS):
            a = np.zeros(8, np.float32)
            a[6], a[7] = (0.07 if k < 6 else 0.0), 1200.0
            info = env.step(a)[4]
            scene = np.full((36, 48, 3), k, np.uint8)
            rec.record(info, env=env, scene=scene)
            infos.append(info)
            frames.append(tuple(f.copy() for f in env.unwrapped.tactile_frames()))
            masks.append(tuple(m.copy() for m in rrmod.contact_masks(env)))
    return params, path, infos, frames, masks


def test_scalars_read_back_on_the_step_timeline(recording):
    params, path, infos, _, _ = recording
    s = rrmod.read_rrd_scalars(path)
    steps, fn_l = s["/signals/F_n/left"]
    np.testing.assert_array_equal(steps, np.arange(N_STEPS))
    np.testing.assert_allclose(fn_l, [i["reflex"]["proxies"]["fn_raw_l"] for i in infos])
    np.testing.assert_allclose(s["/signals/S_y/right"][1], [i["reflex"]["proxies"]["sy_raw_r"] for i in infos])
    np.testing.assert_allclose(s["/signals/F_n/ema_max"][1], [i["reflex"]["proxies"]["fn_ema_max"] for i in infos])
    np.testing.assert_allclose(s["/command/effort/sent"][1], [i["reflex"]["sent_cmd"][1] for i in infos])
    np.testing.assert_allclose(s["/command/effort/policy"][1], [i["reflex"]["policy_cmd"][1] for i in infos])
    assert set(s["/signals/S_y/theta_s"][1]) == {params.theta_s}
    assert set(s["/signals/F_n/F_lim"][1]) == {params.f_lim}
    fired = s["/reflex/fired/slip"][1]
    np.testing.assert_array_equal(fired, [float("slip" in i["reflex"]["fired"]) for i in infos])
    assert fired.sum() > 0  # the synthetic pulls make the reflex fire
    assert s["/reflex/state"][1][-1] == rrmod.STATE_CODES["HOLDING"]
    # CoP and dC_y exist only in contact: logged where defined, never as a made-up 0
    dcy = np.array([i["reflex"]["dcy"] for i in infos], float)
    assert len(s["/signals/dC_y/dC_y"][0]) == np.isfinite(dcy).sum() > 0
    # privileged ground truth of the env's info
    np.testing.assert_allclose(s["/ground_truth/pad_normal_force/left"][1], [i["pad_normal_force"][0] for i in infos])


def test_images_and_masks_read_back(recording):
    _, path, _, frames, masks = recording
    ents = rrmod.read_rrd_entities(path)
    for e in ("/tactile/left", "/tactile/right", "/tactile/left/mask", "/tactile/right/mask", "/scene"):
        assert ents[e] == N_STEPS
    for k in (10, -1):
        left = rrmod.read_rrd_image(path, "tactile/left", k)
        assert left.shape == frames[k][0].shape
        assert np.abs(left.astype(int) - frames[k][0]).mean() < 3.0  # JPEG at quality 90
        mask = rrmod.read_rrd_image(path, "tactile/right/mask", k)
        np.testing.assert_array_equal(mask, (masks[k][1] > 0).astype(np.uint8))
    assert masks[-1][0].any()  # in contact at the end: the mask is not trivially empty
    assert rrmod.read_rrd_image(path, "scene", 7).mean() == pytest.approx(7, abs=1.5)


def test_state_log_and_metadata(recording):
    _, path, _, _, _ = recording
    ents = rrmod.read_rrd_entities(path)
    assert ents["/reflex/log"] >= 2 and ents["/meta"] == 1


def test_record_needs_reflex_info_and_closed_recorder_refuses(tmp_path):
    rec = rrmod.RerunRecorder(tmp_path / "x.rrd")
    with pytest.raises(KeyError, match="info has no 'reflex' entry"):
        rec.record({"time": 0.0})
    rec.close()
    with pytest.raises(RuntimeError, match=rrmod.ERR_CLOSED):
        rec.record({"reflex": {}})
    with pytest.raises(FileNotFoundError, match="does not exist"):
        rrmod.read_rrd_scalars(tmp_path / "missing.rrd")


def test_missing_rerun_gives_the_install_hint(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "rerun", None)
    with pytest.raises(ImportError, match=r"tactilereflex-gym\[viz\]"):
        rrmod.RerunRecorder(tmp_path / "x.rrd")
    from tactilereflex_gym.cli import main

    assert main(["pour", "--trials", "1", "--volumes", "45", "--rerun", str(tmp_path / "p.rrd"),
                 "--out", str(tmp_path / "out"), "--no-progress"]) == 2


def test_pour_runner_writes_one_recording_per_video_episode(tmp_path):
    from test_experiments_integration import FakeExperimentEnv

    from tactilereflex_gym.experiments.phase3_pour import run_pour

    env_id = f"{FakeExperimentEnv.__module__}:FakeExperimentEnv"
    params = ReflexParams(source="test").save(tmp_path / "params.json")
    res = run_pour(volumes=[45], trials=2, out=tmp_path / "out", params_path=params, env_id=env_id,
                   progress=False, video=False, rerun=tmp_path / "rec" / "pour.rrd")
    paths = sorted(p.name for p in (tmp_path / "rec").iterdir())
    assert paths == ["pour_45ml_frozen.rrd", "pour_45ml_reflex.rrd"]  # trial 0 of each condition
    assert res.files["rerun_45ml_reflex"] == tmp_path / "rec" / "pour_45ml_reflex.rrd"
    s = rrmod.read_rrd_scalars(res.files["rerun_45ml_frozen"])
    series = res.results[0].series  # frozen, trial 0
    np.testing.assert_allclose(s["/command/effort/sent"][1], series["effort"])
    assert rrmod.read_rrd_entities(res.files["rerun_45ml_reflex"])["/scene"] > 0  # the env's render()
