"""TactileReflexWrapper on the synthetic contract env: arm untouched, state machine, clamps, modes."""

from __future__ import annotations

import re

import gymnasium
import numpy as np
import pytest

from tactilereflex_gym.contract import ERR_NO_CONTRACT
from tactilereflex_gym.reflex import ReflexParams
from tactilereflex_gym.reflex.supervisor import ERR_MARGIN, ERR_STALE_LIMIT, SupervisorState
from tactilereflex_gym.wrappers import TactileReflexWrapper
from tactilereflex_gym.wrappers.reflex_wrapper import ERR_ACTION_SPACE
from tactilereflex_gym.wrappers.synthetic_env import SyntheticGraspEnv


def pattern(template: str) -> str:
    """Regex matching a formatted error template (placeholders match anything)."""
    parts = re.split(r"\{[^}]*\}", template)
    return ".*".join(re.escape(p) for p in parts)


def action(stroke: float, effort: float, arm=None) -> np.ndarray:
    a = np.zeros(8, np.float32)
    if arm is not None:
        a[:6] = arm
    a[6], a[7] = stroke, effort
    return a


def run(env, policy, seed=0, steps=96):
    """Step ``policy(k, obs)`` and return the list of info['reflex'] records."""
    obs, _ = env.reset(seed=seed)
    out = []
    for k in range(steps):
        obs, _, term, trunc, info = env.step(policy(k, obs))
        out.append(info["reflex"])
        if term or trunc:
            break
    return out


def grasp(k, obs, effort=1200.0, open_steps=6):
    return action(0.07 if k < open_steps else 0.0, effort)


def test_env_without_contract_is_refused():
    env = gymnasium.make("CartPole-v1")
    with pytest.raises(TypeError, match=pattern(ERR_NO_CONTRACT)) as err:
        TactileReflexWrapper(env)
    assert "gripper_tactile_contract" in str(err.value) and "tactile_frames()" in str(err.value)


def test_action_space_must_hold_the_contract_indices():
    base = SyntheticGraspEnv()
    base.action_space = gymnasium.spaces.Box(-1, 1, (7,), np.float32)
    with pytest.raises(TypeError, match=pattern(ERR_ACTION_SPACE)):
        TactileReflexWrapper(base)


@pytest.mark.parametrize(
    "kwargs, template",
    [({"intent_margin": -0.001}, ERR_MARGIN), ({"stale_limit": 0}, ERR_STALE_LIMIT)],
)
def test_bad_wrapper_arguments(kwargs, template):
    with pytest.raises(ValueError, match=pattern(template)):
        TactileReflexWrapper(SyntheticGraspEnv(), **kwargs)


def test_unknown_channel_set_is_refused():
    with pytest.raises(ValueError, match="unknown channel set"):
        TactileReflexWrapper(SyntheticGraspEnv(), channels="E")


def test_arm_commands_are_never_changed():
    env = TactileReflexWrapper(SyntheticGraspEnv(), params="soft")
    rng = np.random.default_rng(3)
    arms = rng.uniform(-3.0, 3.0, (96, 6)).astype(np.float32)
    sent_arm = []

    def policy(k, obs):
        return action(0.07 if k < 6 else 0.0, 1200.0, arm=arms[k])

    recs = run(env, policy)
    sent_arm = np.array([a[:6] for a in env.unwrapped.received_actions])
    assert {r["state"] for r in recs} >= {"IDLE", "CLOSING", "HOLDING"}
    np.testing.assert_array_equal(sent_arm, arms[: len(sent_arm)])


def test_state_machine_and_clamps():
    params = ReflexParams.preset("soft")
    env = TactileReflexWrapper(SyntheticGraspEnv(), params=params, channels="D")
    recs = run(env, grasp)
    states = [r["state"] for r in recs]
    # IDLE passes the open command through unchanged
    for r in recs[:6]:
        assert r["state"] == "IDLE" and not r["intervened"]
        assert r["sent_cmd"] == pytest.approx(r["policy_cmd"], abs=1e-7)
    # CLOSING at the nominal effort, stroke decreasing by close_step per cycle
    closing = [r for r in recs if r["state"] == "CLOSING"]
    assert len(closing) >= 3
    assert all(r["sent_cmd"][1] == pytest.approx(1200.0) for r in closing)
    strokes = np.array([r["sent_cmd"][0] for r in closing])
    np.testing.assert_allclose(np.diff(strokes), -params.close_step, atol=1e-9)
    # HOLDING follows CLOSING exactly when min F_n_raw >= F_stop, at the measured opening
    first = states.index("HOLDING")
    assert states[first - 1] == "CLOSING" and "HOLDING" not in states[:first]
    p = recs[first]["proxies"]
    assert min(p["fn_raw_l"], p["fn_raw_r"]) >= params.f_stop
    prev = recs[first - 1]["proxies"]
    assert min(prev["fn_raw_l"], prev["fn_raw_r"]) < params.f_stop
    p_hold = recs[first]["p_hold"]
    assert p_hold == pytest.approx(recs[first]["measured"][0])
    holding = [r for r in recs[first:]]
    assert all(r["state"] == "HOLDING" for r in holding)
    e = np.array([r["sent_cmd"][1] for r in holding])
    pos = np.array([r["sent_cmd"][0] for r in holding])
    assert np.all(e >= 1200.0 - 1e-9) and np.all(e <= params.e_max + 1e-9)
    assert np.all(pos <= p_hold + 1e-12) and np.all(pos >= max(params.p_min, p_hold - params.dp_max) - 1e-12)
    assert recs[-1]["n_slip"] > 0, "the synthetic perturbations must exercise anti-slip"
    assert recs[-1]["effort_max"] > recs[-1]["effort_min"]


def test_effort_bound_binds_in_config_a():
    params = ReflexParams.preset("soft").replace(e_max=2000.0)
    env = TactileReflexWrapper(SyntheticGraspEnv(), params=params, channels="A")
    recs = run(env, grasp)
    e = np.array([r["sent_cmd"][1] for r in recs if r["state"] == "HOLDING"])
    assert e.max() == pytest.approx(2000.0)
    assert np.all(np.diff(e) >= 0), "config A has no channel that lowers effort"
    assert recs[-1]["n_protect"] == 0 and recs[-1]["n_release"] == 0


def test_nominal_effort_of_the_policy_becomes_e_init():
    env = TactileReflexWrapper(SyntheticGraspEnv(), params="soft")
    recs = run(env, lambda k, obs: grasp(k, obs, effort=1700.0))
    grasp_recs = [r for r in recs if r["state"] in ("CLOSING", "HOLDING")]
    assert grasp_recs[0]["sent_cmd"][1] == pytest.approx(1700.0)
    assert min(r["sent_cmd"][1] for r in grasp_recs) == pytest.approx(1700.0)
    assert recs[-1]["e_nominal"] == pytest.approx(1700.0)


def test_closing_never_goes_below_the_policy_stroke():
    env = TactileReflexWrapper(SyntheticGraspEnv(width_m=0.04), params="soft")
    recs = run(env, lambda k, obs: action(0.07 if k < 3 else 0.05, 1200.0), steps=40)
    assert "HOLDING" not in {r["state"] for r in recs}
    assert min(r["sent_cmd"][0] for r in recs) >= 0.05 - 1e-7
    # reached without contact: back to pass-through at the policy's stroke
    assert recs[-1]["state"] == "IDLE" and not recs[-1]["intervened"]


def test_closing_towards_a_lower_stroke_is_rate_limited_again():
    """After a stop at the policy's stroke, a lower stroke closes by close_step per cycle again."""
    params = ReflexParams.preset("soft")
    env = TactileReflexWrapper(SyntheticGraspEnv(width_m=0.02, liftoff_s=100.0), params=params)
    recs = run(env, lambda k, obs: action(0.07 if k < 3 else (0.05 if k < 30 else 0.0), 1200.0), steps=45)
    strokes = np.array([r["sent_cmd"][0] for r in recs[30:] if r["state"] == "CLOSING"])
    assert len(strokes) >= 3
    assert strokes[0] >= 0.05 - params.close_step - 1e-6
    np.testing.assert_allclose(np.diff(strokes), -params.close_step, atol=1e-9)


def test_open_intent_leaves_holding_and_passes_through():
    env = TactileReflexWrapper(SyntheticGraspEnv(liftoff_s=100.0), params="soft")

    def policy(k, obs):
        return action(0.07 if k < 6 or k >= 40 else 0.0, 1200.0)

    recs = run(env, policy, steps=50)
    assert recs[39]["state"] == "HOLDING"
    assert recs[40]["state"] == "IDLE"
    for r in recs[40:]:
        assert r["sent_cmd"] == pytest.approx(r["policy_cmd"], abs=1e-7)
        assert not r["intervened"]


def test_zero_effort_is_an_open_intent():
    env = TactileReflexWrapper(SyntheticGraspEnv(liftoff_s=100.0), params="soft")
    recs = run(env, lambda k, obs: action(0.07 if k < 6 else 0.0, 1200.0 if k < 40 else 0.0), steps=45)
    assert recs[39]["state"] == "HOLDING" and recs[40]["state"] == "IDLE"
    assert recs[40]["sent_cmd"][1] == 0.0


def test_slow_teleop_closing_is_taken_over_at_contact():
    """A policy that closes gently (never 'clearly' below the opening) still ends in HOLDING."""
    env = TactileReflexWrapper(SyntheticGraspEnv(liftoff_s=100.0), params="soft")

    def policy(k, obs):
        return action(max(float(obs["gripper"][0]) - 0.0015, 0.0), 1200.0)

    recs = run(env, policy, steps=40)
    states = [r["state"] for r in recs]
    assert "HOLDING" in states
    before = recs[: states.index("HOLDING")]
    assert all(r["sent_cmd"][1] <= 1200.0 for r in before)


def test_pass_through_sends_the_policy_command_and_logs_proxies():
    env = TactileReflexWrapper(SyntheticGraspEnv(), params="soft", enabled=False)
    recs = run(env, grasp)
    for r, a in zip(recs, env.unwrapped.received_actions, strict=True):
        assert r["state"] == SupervisorState.OFF and not r["intervened"]
        assert (a[6], a[7]) == pytest.approx(r["policy_cmd"])
        assert r["fired"] == ()
    contact = [r for r in recs if r["proxies"]["dual_contact"]]
    assert contact, "pass-through still computes the proxies"
    assert all(r["proxies"]["fn_raw_l"] is not None for r in recs)
    assert max(r["proxies"]["fn_raw_l"] for r in contact) > ReflexParams.preset("soft").f_stop
    assert recs[-1]["n_slip"] == 0
    assert recs[-1]["n_slip_frames"] > 0, "slip frames are still detected and counted"


def test_reset_clears_the_reflex_state():
    env = TactileReflexWrapper(SyntheticGraspEnv(), params="soft")
    first = run(env, grasp)
    assert first[-1]["state"] == "HOLDING" and first[-1]["n_slip"] > 0
    second = run(env, grasp, steps=1)
    r = second[0]
    assert r["state"] == "IDLE" and r["n_steps"] == 1 and r["n_slip"] == 0 and r["step"] == 0
    assert r["p_hold"] is None and r["e_nominal"] is None
    assert r["fn_peak"] < first[-1]["fn_peak"], "the peak of the previous episode is forgotten"


def test_same_seed_same_episode():
    recs = [run(TactileReflexWrapper(SyntheticGraspEnv(), params="soft"), grasp, seed=5) for _ in range(2)]
    assert [r["sent_cmd"] for r in recs[0]] == [r["sent_cmd"] for r in recs[1]]
    assert [r["proxies"]["sy_raw_l"] for r in recs[0]] == [r["proxies"]["sy_raw_l"] for r in recs[1]]


def test_double_wrapping_warns():
    from tactilereflex_gym.wrappers.reflex_wrapper import WARN_DOUBLE_WRAP

    inner = TactileReflexWrapper(SyntheticGraspEnv(), params="soft")
    with pytest.warns(UserWarning, match=pattern(WARN_DOUBLE_WRAP)):
        TactileReflexWrapper(inner, params="soft")


def test_missing_control_hz_warns_and_defaults():
    from tactilereflex_gym.wrappers.reflex_wrapper import DEFAULT_CONTROL_HZ, WARN_NO_CONTROL_HZ

    base = SyntheticGraspEnv()
    del base.control_hz
    with pytest.warns(UserWarning, match=pattern(WARN_NO_CONTROL_HZ)):
        env = TactileReflexWrapper(base, params="soft")
    assert env.control_hz == DEFAULT_CONTROL_HZ
    assert TactileReflexWrapper(base, params="soft", control_hz=20.0).control_hz == 20.0


def test_default_params_are_the_envs_shipped_calibration_and_the_real_robot_needs_one():
    from tactilereflex_gym.envs.pour_env import PourEnv
    from tactilereflex_gym.envs.sim_base import shipped_calibration
    from tactilereflex_gym.reflex import ReflexParams
    from tactilereflex_gym.sim.tactile import TactileConfig
    from tactilereflex_gym.testing.piper_fixtures import RELAXED_LIVENESS, simulated_env
    from tactilereflex_gym.wrappers.reflex_wrapper import ERR_NO_PARAMS

    wrapped = TactileReflexWrapper(PourEnv(tactile=TactileConfig(width=160, height=120)))
    assert wrapped.params == ReflexParams.load(shipped_calibration("soft", (120, 160)))
    # no calibration is shipped at 64x48: refused, never a silent fall-back to typed-in thresholds
    with pytest.raises(ValueError) as err:
        TactileReflexWrapper(PourEnv(tactile=TactileConfig(width=64, height=48)))
    assert str(err.value) == ERR_NO_PARAMS.format(env="PourEnv")
    with simulated_env(watchdog=RELAXED_LIVENESS) as (real, _node, _scene):
        with pytest.raises(ValueError, match="tactilereflex calibrate --real"):
            TactileReflexWrapper(real)
        assert TactileReflexWrapper(real, params="soft").params == ReflexParams.preset("soft")  # explicit opt-in
