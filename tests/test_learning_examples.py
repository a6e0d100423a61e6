"""The example scripts end to end on the contract stub (record -> BC -> evaluation; train -> compare)."""

from __future__ import annotations

import json
import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(script: str, *argv: str, code: int = 0) -> None:
    old = sys.argv
    sys.argv = [script, *argv]
    try:
        with pytest.raises(SystemExit) as exc:
            runpy.run_path(str(EXAMPLES / script), run_name="__main__")
        assert exc.value.code == code
    finally:
        sys.argv = old


def test_record_then_bc(tmp_path, capsys):
    data = tmp_path / "demos"
    _run("record_demos.py", "--out", str(data), "--env-id", "stub", "--episodes", "2",
         "--dataset-id", "tactilereflex/stub-v0")  # fmt: skip
    assert "recorded 2 episodes" in capsys.readouterr().out
    _run("train_bc.py", "--data", str(data), "--dataset-id", "tactilereflex/stub-v0", "--epochs", "1",
         "--eval-episodes", "1", "--out", str(tmp_path / "bc"))  # fmt: skip
    report = json.loads((tmp_path / "bc" / "bc_report.json").read_text())
    assert len(report["losses"]) == 1 and 0.0 <= report["eval"]["success_rate"] <= 1.0
    assert report["features"] == ["arm_qpos", "phase"] and report["arm_noise"]["std_rad"] == 0.025
    capsys.readouterr()
    # evaluation only, on other env kwargs, with the reflex off
    _run("train_bc.py", "--evaluate", str(tmp_path / "bc"), "--eval-episodes", "1", "--reflex", "off",
         "--eval-env-kwargs", '{"episode_s": 2.0}')  # fmt: skip
    out = capsys.readouterr().out
    assert "reflex off, env {'episode_s': 2.0}" in out and "BC evaluation (1 episodes" in out
    _run("train_bc.py", "--evaluate", str(tmp_path / "missing"), code=2)
    from tactilereflex_gym.policies.bc import BC_MODEL_FILE, BC_SPEC_FILE, ERR_BC_BUNDLE

    missing = ERR_BC_BUNDLE.format(path=tmp_path / "missing", missing=[BC_MODEL_FILE, BC_SPEC_FILE])
    assert missing in capsys.readouterr().err


def test_train_pour_cli_and_compare(tmp_path, capsys):
    run = tmp_path / "run"
    _run("train_pour.py", "--env-id", "stub", "--total-timesteps", "128", "--n-steps", "64", "--n-envs", "1",
         "--eval-freq", "64", "--eval-episodes", "1", "--no-progress", "--out", str(run))  # fmt: skip
    _run("train_pour.py", "--compare", str(run), "--png", str(tmp_path / "c.png"))
    assert (tmp_path / "c.png").is_file()
    assert '"run": "run"' in capsys.readouterr().out

    def evaluate(*extra: str) -> list[dict]:
        _run("train_pour.py", "--evaluate", str(run / "final"), "--eval-episodes", "2", "--seed", "3", *extra)
        return [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.startswith("{")]

    lines = evaluate("--stochastic", "--eval-reflex", "off")
    assert [r["seed"] for r in lines[:2]] == [3, 4]
    assert lines[-1]["episodes"] == 2 and lines[-1]["reflex"] is False and lines[-1]["stochastic"] is True
    assert evaluate("--stochastic", "--eval-reflex", "off") == lines  # sampled actions are seeded

    sys.argv = ["train_pour.py", "--evaluate", str(tmp_path / "missing")]
    try:
        with pytest.raises(SystemExit) as exc:
            runpy.run_path(str(EXAMPLES / "train_pour.py"), run_name="__main__")
    finally:
        sys.argv = ["pytest"]
    assert exc.value.code == 2
    from tactilereflex_gym.policies.sb3_policy import ERR_BUNDLE_MISSING

    expected = ERR_BUNDLE_MISSING.format(path=tmp_path / "missing", missing=["model.zip", "policy_spec.json"])
    assert expected in capsys.readouterr().err


def test_replay_demos_grasp_where_the_cup_stands():
    # the replay demonstrator turns the base towards the target only while carrying and pouring:
    # turning it during the grasp put the pads off the cup (off-centre grasps, crushed demos)
    import types

    import numpy as np

    ns = runpy.run_path(str(EXAMPLES / "record_demos.py"))
    phase = ["grasp"] * 5 + ["lift"] * 3 + ["carry"] * 6 + ["tilt"] * 4 + ["pour"] * 2 + ["return"] * 6 + ["end"]
    env = types.SimpleNamespace(unwrapped=types.SimpleNamespace(demo_trajectory=lambda: {"phase": np.array(phase)}))
    w = ns["_towards_target"](env, len(phase))
    labels = np.array(phase)
    assert np.all(w[np.isin(labels, ["grasp", "lift", "end"])] == 0.0)
    assert np.all(w[np.isin(labels, ["tilt", "pour"])] == 1.0)
    carry = w[labels == "carry"]
    assert carry[0] == 0.0 and carry[-1] == 1.0 and np.all(np.diff(carry) >= 0)
    assert np.all(ns["_towards_target"](env, 3) == 1.0)  # no phase labels of that length: turn all
