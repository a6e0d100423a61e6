"""Keyboard / 6-DoF teleoperation: key mapping, grip intents, arm-mode check, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from tactilereflex_gym.policies.contract_stub import ContractStubEnv
from tactilereflex_gym.policies.teleop import (
    KeyboardTeleop,
    QueueKeySource,
    SixDofTeleop,
    TeleopCommand,
    keys_to_command,
)


def test_keys_map_to_twist_axes_and_grip_toggle():
    cmd = keys_to_command("wwdr ")
    np.testing.assert_array_equal(cmd.twist, [1, -1, 1, 0, 0, 0])  # saturates at full deflection
    assert cmd.toggle_grip and not cmd.quit
    assert keys_to_command("q").quit


def test_keyboard_teleop_scales_by_env_bounds_and_sends_intents_only():
    high = np.array([0.01, 0.01, 0.01, 0.05, 0.05, 0.05, 0.07, 5000.0])
    keys = QueueKeySource()
    tele = KeyboardTeleop(key_source=keys, action_high=high, nominal_effort=1200.0)
    keys.push("w")
    a = tele.act()
    np.testing.assert_allclose(a[:6], [0.01, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(a[6:], [0.07, 0.0])  # open
    keys.push(" ")
    a = tele.act()
    np.testing.assert_allclose(a[6:], [0.0, 1200.0])  # close intent at the nominal effort
    a = tele.act()  # no keys: stays closed, arm still
    np.testing.assert_allclose(a, [0, 0, 0, 0, 0, 0, 0.0, 1200.0])
    keys.push(" q")
    a = tele.act()
    assert a[7] == 0.0 and tele.finished


def test_teleop_needs_ee_delta_env_and_finite_twist():
    with pytest.raises(ValueError, match="arm_mode='ee_delta'"):
        KeyboardTeleop.for_env(ContractStubEnv(), key_source=QueueKeySource())
    tele = SixDofTeleop(lambda: TeleopCommand(twist=np.array([np.nan, 0, 0, 0, 0, 0])))
    with pytest.raises(ValueError, match="6 finite values"):
        tele.act()
    with pytest.raises(ValueError, match="nominal grasp effort"):
        SixDofTeleop(lambda: TeleopCommand(), nominal_effort=0.0)
