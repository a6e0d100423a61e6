"""FrozenEffortWrapper: reflex grasp, hold_s of reflex holding, then the gripper frozen."""

from __future__ import annotations

import re

import numpy as np
import pytest

from tactilereflex_gym.reflex.hold import ERR_HOLD_S
from tactilereflex_gym.wrappers import FrozenEffortWrapper, TactileReflexWrapper
from tactilereflex_gym.wrappers.synthetic_env import SyntheticGraspEnv


def action(stroke: float, effort: float) -> np.ndarray:
    a = np.zeros(8, np.float32)
    a[6], a[7] = stroke, effort
    return a


def run(env, policy, seed=0, steps=96):
    env.reset(seed=seed)
    return [env.step(policy(k))[4]["reflex"] for k in range(steps)]


def grasp(k):
    return action(0.07 if k < 6 else 0.0, 1200.0)


def test_hold_then_freeze_at_the_reflex_command():
    env = FrozenEffortWrapper(SyntheticGraspEnv(), params="soft", hold_s=2.0)
    recs = run(env, grasp)
    states = [r["state"] for r in recs]
    first_hold = states.index("HOLDING")
    first_frozen = states.index("FROZEN")
    hold_steps = int(round(2.0 * env.control_hz))
    assert first_frozen - first_hold == hold_steps
    freeze_rec = recs[first_frozen - 1]
    p_grasp, e_grasp = freeze_rec["sent_cmd"]
    assert freeze_rec["frozen"] and (freeze_rec["p_grasp"], freeze_rec["e_grasp"]) == (p_grasp, e_grasp)
    frozen = recs[first_frozen:]
    assert all(r["state"] == "FROZEN" for r in frozen)
    assert all(r["sent_cmd"] == (p_grasp, e_grasp) for r in frozen)
    assert all(r["fired"] == () for r in frozen)
    # tactile signals are still logged and slip frames counted as FROZEN_SLIP
    assert all(np.isfinite(r["proxies"]["sy_raw_l"]) for r in frozen)
    n_frozen_slip = sum(r["frozen_slip"] for r in frozen)
    assert n_frozen_slip > 0, "the synthetic perturbations after the hold must show slip frames"
    assert recs[-1]["n_frozen_slip"] == n_frozen_slip
    assert all(r["frozen_slip"] == any(r["slip"]) for r in frozen)
    assert recs[-1]["n_slip"] == freeze_rec["n_slip"], "no anti-slip after the freeze"


def test_the_grasp_phase_is_identical_to_the_reflex():
    frozen = run(FrozenEffortWrapper(SyntheticGraspEnv(), params="soft", hold_s=2.0), grasp)
    reflex = run(TactileReflexWrapper(SyntheticGraspEnv(), params="soft"), grasp)
    n = [r["state"] for r in frozen].index("FROZEN")
    assert [r["sent_cmd"] for r in frozen[:n]] == [r["sent_cmd"] for r in reflex[:n]]


def test_open_intent_unfreezes():
    env = FrozenEffortWrapper(SyntheticGraspEnv(liftoff_s=100.0), params="soft", hold_s=1.0)
    recs = run(env, lambda k: action(0.07 if k < 6 or k >= 60 else 0.0, 1200.0), steps=70)
    assert recs[59]["state"] == "FROZEN"
    assert recs[60]["state"] == "IDLE" and not recs[60]["frozen"]
    assert recs[60]["sent_cmd"] == pytest.approx((0.07, 1200.0))


@pytest.mark.parametrize("hold_s", [0.0, -1.0, float("nan"), True])
def test_bad_hold_time(hold_s):
    parts = re.split(r"\{[^}]*\}", ERR_HOLD_S)
    with pytest.raises(ValueError, match=".*".join(re.escape(p) for p in parts)):
        FrozenEffortWrapper(SyntheticGraspEnv(), hold_s=hold_s)


def test_constructor_arguments_are_recorded():
    env = FrozenEffortWrapper(SyntheticGraspEnv(), params="hard", hold_s=1.5, channels="B")
    assert env._saved_kwargs["hold_s"] == 1.5 and env._saved_kwargs["channels"] == "B"


def test_frozen_telemetry_columns():
    from tactilereflex_gym.wrappers import TelemetryRecorder

    env = FrozenEffortWrapper(SyntheticGraspEnv(), params="soft", hold_s=2.0)
    rec = TelemetryRecorder(params=env.params)
    env.reset(seed=0)
    for k in range(96):
        info = env.step(grasp(k))[4]
        rec.record(info)
    cols = rec.as_arrays()
    assert cols["frozen_slip"].sum() == info["reflex"]["n_frozen_slip"] > 0
    frozen = cols["state"] == "FROZEN"
    assert np.all(cols["sent_e"][frozen] == cols["e_grasp"][frozen])
