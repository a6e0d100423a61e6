"""Bad data never leads to more squeeze: NaN / out-of-range commands, broken cameras, dead links."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tactilereflex_gym.reflex.faults import (
    FAULT_COMMAND,
    FAULT_FROZEN,
    FAULT_GARBAGE,
    FAULT_GRIPPER_STATE,
    FAULT_MISMATCH,
    FAULT_MISSING,
)
from tactilereflex_gym.wrappers import TactileReflexWrapper
from tactilereflex_gym.wrappers.reflex_wrapper import ERR_ACTION_SHAPE, ERR_ARM_NOT_FINITE, ERR_RESET_FRAMES
from tactilereflex_gym.wrappers.synthetic_env import SyntheticGraspEnv

FAULT_OF = {
    "missing": FAULT_MISSING,
    "raise": FAULT_MISSING,
    "mismatched": FAULT_MISMATCH,
    "nan": FAULT_GARBAGE,
    "constant": FAULT_GARBAGE,
}


def pattern(template: str) -> str:
    parts = re.split(r"\{[^}]*\}", template)
    return ".*".join(re.escape(p) for p in parts)


def action(stroke: float, effort: float) -> np.ndarray:
    a = np.zeros(8, np.float32)
    a[6], a[7] = stroke, effort
    return a


def holding_env(**env_kwargs) -> tuple[TactileReflexWrapper, dict]:
    """A wrapped env stepped into HOLDING (liftoff late so that the grip is quiet)."""
    env = TactileReflexWrapper(SyntheticGraspEnv(**env_kwargs), params="soft")
    env.reset(seed=0)
    rec = None
    for k in range(40):
        rec = env.step(action(0.07 if k < 3 else 0.0, 1200.0))[4]["reflex"]
        if rec["state"] == "HOLDING" and k > 25:
            break
    assert rec["state"] == "HOLDING"
    return env, rec


def no_more_squeeze(prev: tuple[float, float], sent: tuple[float, float]) -> bool:
    return sent[0] >= prev[0] - 1e-12 and sent[1] <= prev[1] + 1e-9


def test_nan_arm_command_is_a_clear_error():
    env = TactileReflexWrapper(SyntheticGraspEnv(), params="soft")
    env.reset(seed=0)
    a = action(0.07, 1200.0)
    a[2] = np.nan
    with pytest.raises(ValueError, match=pattern(ERR_ARM_NOT_FINITE)):
        env.step(a)


def test_wrong_action_shape_is_a_clear_error():
    env = TactileReflexWrapper(SyntheticGraspEnv(), params="soft")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=pattern(ERR_ACTION_SHAPE)):
        env.step(np.zeros(7, np.float32))


@pytest.mark.parametrize(
    "stroke, effort",
    [(np.nan, 1200.0), (0.0, np.nan), (0.0, np.inf), (-0.01, 1200.0), (0.0, 6000.0), (0.5, 1200.0)],
)
def test_invalid_gripper_command_holds_the_last_command(stroke, effort):
    env, rec = holding_env(liftoff_s=100.0)
    last = rec["sent_cmd"]
    for _ in range(3):
        r = env.step(action(stroke, effort))[4]["reflex"]
        assert r["fault"] == FAULT_COMMAND and r["intervened"]
        assert r["sent_cmd"] == last
        assert r["state"] == "HOLDING"
    sent = env.unwrapped.received_actions[-1]
    assert np.all(np.isfinite(sent))


@pytest.mark.parametrize("fault", sorted(FAULT_OF))
def test_broken_camera_in_holding_never_squeezes_more(fault):
    # liftoff and a hard pull during the fault: the reflex would tighten if it saw the frames
    env, rec = holding_env(liftoff_s=3.0, perturbations=((3.0, 6.0, 1.0),))
    env.unwrapped.frame_fault = fault
    prev = rec["sent_cmd"]
    faults = []
    for _ in range(15):
        r = env.step(action(0.0, 1200.0))[4]["reflex"]
        faults.append(r["fault"])
        assert no_more_squeeze(prev, r["sent_cmd"])
        assert r["fired"] == ()
        prev = r["sent_cmd"]
    assert faults[1:] == [FAULT_OF[fault]] * (len(faults) - 1)
    assert r["n_faults"] >= 14
    # the camera recovers: the reflex acts again
    env.unwrapped.frame_fault = None
    recs = [env.step(action(0.0, 1200.0))[4]["reflex"] for _ in range(10)]
    assert recs[-1]["fault"] == ""
    assert any("slip" in r["fired"] for r in recs) or env.unwrapped.dropped


def test_frozen_camera_fails_safe_after_the_stale_limit():
    env, rec = holding_env(liftoff_s=3.0, perturbations=((3.0, 6.0, 1.0),))
    env.unwrapped.frame_fault = "frozen"
    prev = rec["sent_cmd"]
    faults = []
    for _ in range(8):
        r = env.step(action(0.0, 1200.0))[4]["reflex"]
        faults.append(r["fault"])
        assert no_more_squeeze(prev, r["sent_cmd"])
        prev = r["sent_cmd"]
    # frame k of the fault is the k-th repeat of the first frozen frame
    assert faults[: env.stale_limit + 1] == [""] * (env.stale_limit + 1)
    assert set(faults[env.stale_limit + 1 :]) == {FAULT_FROZEN}


def test_dead_gripper_link_never_squeezes_more():
    env, rec = holding_env(liftoff_s=3.0, perturbations=((3.0, 6.0, 1.0),))
    env.unwrapped.gripper_fault = "nan"
    # the wrapper reads the sensors after each step: the fault shows from the next cycle on
    prev = env.step(action(0.0, 1200.0))[4]["reflex"]["sent_cmd"]
    for _ in range(10):
        r = env.step(action(0.0, 1200.0))[4]["reflex"]
        assert FAULT_GRIPPER_STATE in r["fault"]
        assert no_more_squeeze(prev, r["sent_cmd"])
        prev = r["sent_cmd"]


def test_broken_camera_blocks_a_new_grasp_but_allows_opening():
    env = TactileReflexWrapper(SyntheticGraspEnv(), params="soft")
    env.reset(seed=0)
    env.unwrapped.frame_fault = "missing"
    env.step(action(0.07, 1200.0))
    for _ in range(5):
        r = env.step(action(0.0, 3000.0))[4]["reflex"]
        assert r["state"] == "IDLE" and r["fault"] == FAULT_MISSING
        assert r["sent_cmd"][0] == pytest.approx(0.07) and r["sent_cmd"][1] <= 1200.0


def test_open_intent_during_a_fault_opens():
    env, rec = holding_env(liftoff_s=100.0)
    env.unwrapped.frame_fault = "raise"
    assert env.step(action(0.0, 1200.0))[4]["reflex"]["state"] == "HOLDING"
    r = env.step(action(0.07, 1000.0))[4]["reflex"]
    assert r["fault"] == FAULT_MISSING
    assert r["state"] == "IDLE"
    assert r["sent_cmd"] == pytest.approx((0.07, 1000.0))


def test_reset_with_a_broken_camera_is_a_clear_error():
    base = SyntheticGraspEnv()
    env = TactileReflexWrapper(base, params="soft")
    base.frame_fault = "missing"
    with pytest.raises(RuntimeError, match=pattern(ERR_RESET_FRAMES)):
        env.reset(seed=0)


_gripper_values = st.one_of(
    st.floats(min_value=-0.02, max_value=0.09),
    st.sampled_from([np.nan, np.inf, -np.inf, 0.0, 0.07]),
)
_efforts = st.one_of(
    st.floats(min_value=-100.0, max_value=6000.0), st.sampled_from([np.nan, np.inf, 0.0, 1200.0, 5000.0])
)
_faults = st.sampled_from([None, None, None, "missing", "raise", "mismatched", "nan", "constant", "frozen"])


@settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(_gripper_values, _efforts, _faults, st.booleans()), min_size=5, max_size=25))
def test_property_bad_data_never_squeezes_more(steps):
    env, rec = holding_env(liftoff_s=2.5, perturbations=((2.5, 9.0, 0.8),))
    prev = rec["sent_cmd"]
    for stroke, effort, fault, dead_link in steps:
        env.unwrapped.frame_fault = fault
        env.unwrapped.gripper_fault = "nan" if dead_link else None
        r = env.step(action(stroke, effort))[4]["reflex"]
        p, e = r["sent_cmd"]
        assert np.isfinite(p) and np.isfinite(e)
        assert 0.0 <= p <= 0.07 and 0.0 <= e <= 5000.0
        if r["fault"]:
            assert no_more_squeeze(prev, r["sent_cmd"])
        prev = r["sent_cmd"]
