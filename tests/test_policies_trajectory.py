"""JointTrajectory save/load, replay timing and determinism, recording, bad input."""

from __future__ import annotations

import re

import numpy as np
import pytest

from tactilereflex_gym.policies.contract_stub import ContractStubEnv
from tactilereflex_gym.policies.trajectory import (
    ERR_RECORD_EMPTY,
    ERR_SPEED,
    JointTrajectory,
    TrajectoryPolicy,
    TrajectoryRecorder,
)


def _traj() -> JointTrajectory:
    t = np.array([0.0, 1.0, 2.0])
    q = np.zeros((3, 6))
    q[:, 5] = [0.0, 1.0, 0.0]
    return JointTrajectory(t, q, stroke=[0.07, 0.0, 0.0], effort=[0.0, 1200.0, 1500.0], meta={"source": "test"})


def test_save_load_round_trip(tmp_path):
    tr = _traj()
    path = tr.save(tmp_path / "demo")
    assert path.suffix == ".npz"
    back = JointTrajectory.load(path)
    for name in ("t", "q", "stroke", "effort"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))
    assert back.meta["source"] == "test"


def test_sample_interpolates_joints_and_holds_gripper():
    q, stroke, effort = _traj().sample(0.5)
    assert q[5] == pytest.approx(0.5)
    # the intent switches at t=1, it is not blended half-way
    assert (stroke, effort) == (0.07, 0.0)
    q, stroke, effort = _traj().sample(1.0)
    assert (q[5], stroke, effort) == (pytest.approx(1.0), 0.0, 1200.0)
    q, _, effort = _traj().sample(99.0)  # held at the end
    assert q[5] == pytest.approx(0.0) and effort == 1500.0


def test_speed_scales_the_number_of_steps():
    slow = TrajectoryPolicy(_traj(), control_hz=10.0, speed=1.0)
    fast = TrajectoryPolicy(_traj(), control_hz=10.0, speed=2.0)
    assert slow.n_steps == 21 and fast.n_steps == 11
    actions = [fast.act() for _ in range(fast.n_steps - 1)]
    assert not fast.finished
    actions.append(fast.act())
    assert fast.finished
    assert actions[-1][7] == 1500.0  # the last sample was played
    assert actions[5][5] == pytest.approx(1.0)  # t = 5 steps * 2 / 10 Hz = 1 s: the tilt peak


def test_replay_on_env_is_deterministic():
    def run(seed):
        env = ContractStubEnv()
        pol = TrajectoryPolicy(env.demo_trajectory(), control_hz=env.control_hz)
        obs, _ = env.reset(seed=seed)
        pol.reset()
        trace = []
        for _ in range(pol.n_steps):
            obs, *_ = env.step(pol.act(obs))
            trace.append(np.concatenate([obs["arm_qpos"], obs["gripper"], obs["tactile"].ravel()[:50]]))
        return np.array(trace)

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)  # the tactile noise follows the seed, so the check can fail


def test_recorder_round_trip_replays_what_was_measured(tmp_path):
    env = ContractStubEnv()
    src = TrajectoryPolicy(env.demo_trajectory())
    rec = TrajectoryRecorder(control_hz=12.0, meta={"source": "unit"})
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        a = src.act(obs)
        rec.record(obs, a)
        obs, *_ = env.step(a)
    tr = JointTrajectory.load(rec.to_trajectory().save(tmp_path / "rec.npz"))
    assert len(tr) == 20 and tr.meta["control_hz"] == 12.0
    replay = TrajectoryPolicy(tr, control_hz=12.0)
    first = replay.act()
    np.testing.assert_allclose(first[:6], env.reset(seed=0)[0]["arm_qpos"], atol=1e-6)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(t=[0.0, 0.0], q=np.zeros((2, 6)), stroke=[0, 0], effort=[0, 0]), "strictly increase"),
        (dict(t=[0.0, 1.0], q=np.full((2, 6), np.nan), stroke=[0, 0], effort=[0, 0]), "NaN"),
        (dict(t=[0.0, 1.0], q=np.zeros((2, 6)), stroke=[0, 0.2], effort=[0, 0]), "out of range"),
        (dict(t=[0.0, 1.0], q=np.zeros((2, 6)), stroke=[0, 0], effort=[0, 9000]), "out of range"),
        (dict(t=[0.0, 1.0], q=np.zeros((3, 6)), stroke=[0, 0], effort=[0, 0]), "disagree"),
    ],
)
def test_bad_trajectories_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        JointTrajectory(**kwargs)


def test_bad_speed_file_and_empty_recording(tmp_path):
    with pytest.raises(ValueError, match=re.escape(ERR_SPEED.split("{")[0])):
        TrajectoryPolicy(_traj(), speed=0.0)
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="cannot read trajectory file"):
        JointTrajectory.load(bad)
    with pytest.raises(ValueError, match=re.escape(ERR_RECORD_EMPTY)):
        TrajectoryRecorder().to_trajectory()


def test_policy_accepts_the_env_demo_dict():
    # PourEnv.demo_trajectory() returns a plain dict (t, q, stroke, effort, ...): the README/docs
    # example passes it straight to TrajectoryPolicy.
    ref = _traj()
    demo = {"t": ref.t, "q": ref.q, "stroke": ref.stroke, "effort": ref.effort, "phase": np.array(["a"] * 3)}
    a, b = TrajectoryPolicy(demo, control_hz=2.0), TrajectoryPolicy(ref, control_hz=2.0)
    obs = {}
    for _ in range(a.n_steps):
        np.testing.assert_allclose(a.act(obs), b.act(obs))
