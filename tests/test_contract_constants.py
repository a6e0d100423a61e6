"""Constants defined once: gripper limits, joint limits, the paper's Table V, the cups, the control rate."""

import types

import numpy as np
import pytest

from tactilereflex_gym.contract import (
    DEFAULT_CONTROL_HZ,
    EFFORT_MAX,
    ERR_CONTROL_HZ,
    PIPER_JOINT_LIMITS_RAD,
    STROKE_MAX_M,
    control_hz_of,
)
from tactilereflex_gym.policies.contract_stub import ContractStubEnv
from tactilereflex_gym.reflex.params import PAPER_TABLE_V, PRESETS, ReflexParams
from tactilereflex_gym.sim.cup import CUP_TYPES


def test_stub_env_has_the_piper_joint_limits():
    env = ContractStubEnv()
    limits = np.asarray(PIPER_JOINT_LIMITS_RAD, np.float32)
    np.testing.assert_array_equal(env.action_space.low[:6], limits[:, 0])
    np.testing.assert_array_equal(env.action_space.high[:6], limits[:, 1])
    np.testing.assert_array_equal(env.observation_space["arm_qpos"].high, limits[:, 1])
    assert (env.action_space.high[6], env.action_space.high[7]) == (np.float32(STROKE_MAX_M), EFFORT_MAX)


def test_reflex_limits_are_the_gripper_contract():
    p = ReflexParams()
    assert (p.e_max, p.p_open) == (EFFORT_MAX, STROKE_MAX_M)
    with pytest.raises(ValueError, match=f"<= {EFFORT_MAX:g} effort counts"):
        ReflexParams(e_max=EFFORT_MAX + 1)
    with pytest.raises(ValueError, match=f"<= {STROKE_MAX_M:g} m"):
        ReflexParams(p_open=STROKE_MAX_M + 0.01)


def test_presets_are_table_v_for_every_cup():
    assert set(PRESETS) == set(PAPER_TABLE_V) == set(CUP_TYPES)
    for cup in CUP_TYPES:
        p = ReflexParams.preset(cup)
        assert {k: getattr(p, k) for k in PAPER_TABLE_V[cup]} == PAPER_TABLE_V[cup]
        assert ReflexParams.resolve(cup) == p


def test_cli_cup_choices_are_the_simulated_cups():
    from tactilereflex_gym.cli import build_parser

    parser = build_parser()
    for cmd in ("calibrate", "ablation", "pour"):
        sub = parser._subparsers._group_actions[0].choices[cmd]
        (cup,) = [a for a in sub._actions if a.dest == "cup"]
        assert tuple(cup.choices) == CUP_TYPES


def test_control_rate_lookup():
    assert control_hz_of(types.SimpleNamespace(control_hz=50)) == 50.0
    assert control_hz_of(types.SimpleNamespace(control_dt=0.02)) == 50.0
    assert control_hz_of(types.SimpleNamespace()) == DEFAULT_CONTROL_HZ
    assert control_hz_of(types.SimpleNamespace(), default=None) is None
    wrapped = types.SimpleNamespace(unwrapped=types.SimpleNamespace(control_hz=24.0))
    assert control_hz_of(wrapped) == 24.0
    with pytest.raises(ValueError, match="finite number > 0"):
        control_hz_of(types.SimpleNamespace(control_hz=float("nan")))
    assert "nan" in ERR_CONTROL_HZ.format(value=float("nan"))
