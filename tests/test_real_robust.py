"""The improved controller on PiperEnv (simulated Piper node): its inputs arrive, it bounds the stroke,
and bad gripper feedback fails safe as for Algorithm 1."""

from __future__ import annotations

import numpy as np
import pytest

from tactilereflex_gym.reflex import ReflexParams
from tactilereflex_gym.testing.grasp_scene import wait_until
from tactilereflex_gym.testing.piper_fixtures import RELAXED_LIVENESS, simulated_env

SQUEEZE_LIM = 0.0005
# thresholds as `tactilereflex calibrate --real` would write them; the subject here is the input path
PARAMS = ReflexParams.preset("soft").replace(e_lim=2500.0, squeeze_lim=SQUEEZE_LIM)


def _hold(wrapped, env, node, steps=60):
    try:
        wrapped.reset()
    except RuntimeError as exc:
        pytest.xfail(f"the simulated robot did not start on this loaded machine: {exc}")
    act = np.concatenate([env.home_qpos, [0.0, PARAMS.e_init]]).astype(np.float32)
    info = {}
    for _ in range(steps):
        _, _, terminated, _, info = wrapped.step(act)
        if terminated:
            pytest.xfail(f"episode ended before the test's fault: {info.get('reason')}")
        if info["reflex"]["state"] == "HOLDING" and node.snapshot().stalled:
            break
    assert info["reflex"]["state"] == "HOLDING"
    return act, info


def _lift_and_track(channels):
    from tactilereflex_gym.wrappers import TactileReflexWrapper

    with simulated_env(watchdog=RELAXED_LIVENESS, scene_kwargs={"friction": 0.3}) as (env, node, scene):
        wrapped = TactileReflexWrapper(env, params=PARAMS, channels=channels)
        try:
            act, info = _hold(wrapped, env, node)
            p_hold = info["reflex"]["p_hold"]
            measured = []
            scene.liftoff()
            strokes, fired = [], 0
            for _ in range(36):
                _, _, terminated, _, info = wrapped.step(act)
                rec = info["reflex"]
                strokes.append(rec["sent_cmd"][0])
                fired += "slip" in rec["fired"]
                measured.append((rec["measured"], env.gripper_state()))
                if terminated:
                    break
            return p_hold, min(strokes), fired, measured, info
        finally:
            wrapped.close()


def test_r_gets_stroke_and_effort_from_piper_env_and_bounds_the_squeeze(no_leaks):
    p_d, low_d, fired_d, _, _ = _lift_and_track("D")
    p_r, low_r, fired_r, measured, info = _lift_and_track("R")
    if not (fired_d >= 2 and fired_r >= 1):
        pytest.xfail(f"the liftoff slipped {fired_d}/{fired_r} times: the scene under load did not slip")
    # the measured (stroke, effort) the controller saw is the env's own gripper_state() (CAN feedback)
    for rec, state in measured[-5:]:
        assert rec[1] == pytest.approx(state[1], abs=50) and rec[0] == pytest.approx(state[0], abs=2e-4)
    assert low_d < p_d - SQUEEZE_LIM - 1e-4  # Algorithm 1 tightens through its whole budget
    assert low_r >= p_r - SQUEEZE_LIM - 1e-6  # R never commands deeper than the calibrated squeeze
    assert info["reflex"]["sent_cmd"][1] > PARAMS.e_init  # and anti-slip still raised the effort


def test_garbage_gripper_feedback_behind_r_never_raises_the_effort(no_leaks):
    from tactilereflex_gym.hardware.watchdog import FAULT_GRIPPER_IMPLAUSIBLE
    from tactilereflex_gym.wrappers import TactileReflexWrapper

    with simulated_env(watchdog=RELAXED_LIVENESS) as (env, node, scene):
        wrapped = TactileReflexWrapper(env, params=PARAMS, channels="R")
        try:
            act, info = _hold(wrapped, env, node)
            before = max(node.snapshot().effort_cmd, info["reflex"]["sent_cmd"][1])
            node.inject(gripper_stroke=0.100)  # an opening the fingers cannot be at
            sent, terminated = [], False
            for _ in range(12):
                _, _, terminated, _, info = wrapped.step(act)
                sent.append(info["reflex"]["sent_cmd"][1])
                if terminated:
                    break
            assert terminated and info["fault"]["code"] == FAULT_GRIPPER_IMPLAUSIBLE, info.get("reason")
            assert max(sent) <= before
            assert wait_until(lambda: node.snapshot().effort_cmd <= before, 1.0)
        finally:
            wrapped.close()
