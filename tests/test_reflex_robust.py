"""The improved controller R: calibrated grip ceiling, R1/R2 arbitration, and that A-D are untouched."""

from __future__ import annotations

import numpy as np
import pytest

from tactilereflex_gym.reflex import (
    ProxyReading,
    ReflexController,
    ReflexParams,
    ReflexState,
    SensorReading,
    robust,
)
from tactilereflex_gym.reflex.robust import RobustReflexController, make_controller

P = ReflexParams.preset("soft").replace(e_lim=2500.0, squeeze_lim=0.002)
P_HOLD = 0.03


def sensor(fn=5.0, sy=0.0, support=5000, cy=200.0, valid=True) -> SensorReading:
    contact = support >= P.n_min
    return SensorReading(fn_raw=fn, cop=(320.0, cy) if contact else None, sy_raw=sy, support=support,
                         in_contact=contact, fn_ema=fn, sy_ema=sy, valid=valid)


def reading(left: SensorReading | None = None, right: SensorReading | None = None) -> ProxyReading:
    left, right = left or sensor(), right or sensor()
    dual = left.in_contact and right.in_contact
    return ProxyReading(left=left, right=right, fn_ema_max=max(left.fn_ema, right.fn_ema),
                        sy_ema_max=max(left.sy_ema, right.sy_ema),
                        cop_y_mean=0.5 * (left.cop[1] + right.cop[1]) if dual else None, dual_contact=dual)


def holding(name="R", params=P, measured_effort=None):
    c = make_controller(params, name)
    c.step(reading(sensor(fn=0.0, support=0), sensor(fn=0.0, support=0)), 0.06)
    cmd = c.step(reading(), P_HOLD, measured_effort=measured_effort)
    assert cmd.state is ReflexState.HOLDING
    return c


def test_names_select_the_controllers_and_a_to_d_stay_algorithm_1():
    for name in "ABCD":
        c = make_controller(P, name)
        assert type(c) is ReflexController and c.channels == ReflexController(P, name).channels
    for name, parts in robust.ROBUST_VARIANTS.items():
        c = make_controller(P, name)
        assert isinstance(c, RobustReflexController) and c.components == parts
    with pytest.raises(ValueError):
        make_controller(P, "E")


def test_ceiling_needs_a_calibrated_ceiling():
    plain = ReflexParams.preset("soft")
    with pytest.raises(ValueError) as info:
        make_controller(plain, "R")
    assert str(info.value) == robust.ERR_NOT_CALIBRATED.format(name="R", missing="squeeze_lim")
    with pytest.raises(ValueError) as info:
        make_controller(plain.replace(squeeze_lim=0.002), "Re")
    assert str(info.value) == robust.ERR_NOT_CALIBRATED.format(name="Re", missing="e_lim")
    assert isinstance(make_controller(plain, "Ra"), RobustReflexController)  # arbitration needs no ceiling
    with pytest.raises(ValueError):
        ReflexParams.preset("soft").replace(e_lim=-1.0)


def test_persistent_shear_walks_d_to_e_max_but_the_ceilings_bound_the_grip():
    # the jitter failure: raw S_y above theta_s on every frame, F_n under F_lim (an off-centre contact)
    shear = reading(sensor(sy=2 * P.theta_s, fn=0.5 * P.f_lim))
    d, r, e = holding("D"), holding("R"), holding("Re")
    for _ in range(40):
        cd = d.step(shear, P_HOLD)
        cr = r.step(shear, P_HOLD, measured_effort=r.effort)
        ce = e.step(shear, P_HOLD, measured_effort=e.effort)
    assert cd.effort == P.e_max and cd.position == pytest.approx(P_HOLD - P.dp_max)  # the whole tightening budget
    # R (and Rs): the stroke is never commanded deeper than the calibrated squeeze (the wall's stiffness bounds the force)
    assert "slip" in cr.fired and cr.position == pytest.approx(P_HOLD - P.squeeze_lim)
    assert ce.effort == P.e_lim  # Re: the effort itself is capped


def _raised(name="Re", steps=3):
    c = holding(name)
    for _ in range(steps):  # anti-slip takes the effort to e_init + 3 de_slip (still under e_lim)
        c.step(reading(sensor(sy=2 * P.theta_s)), P_HOLD, measured_effort=c.effort)
    assert c.effort == P.e_init + steps * P.de_slip
    return c


def test_ceiling_backs_off_when_the_gripper_reports_more_than_the_static_hold():
    quiet = reading()
    r = _raised()
    cmd = r.step(quiet, P_HOLD, measured_effort=P.e_max)  # EMA 0.7 * 1443 + 0.3 * 5000 > e_lim
    # right after a raise, arbitration takes that raise back (de_slip)
    assert cmd.fired == (robust.FIRED_CEILING,) and cmd.effort == P.e_init + 2 * P.de_slip
    for name in ("D", "R", "Rs", "Rsa", "Ra"):  # no effort ceiling in these
        assert _raised(name).step(quiet, P_HOLD, measured_effort=P.e_max).fired == ()


def test_a_nominal_effort_above_the_ceiling_is_refused_from_closing_on():
    r = make_controller(P, "Re")
    cmd = r.step(reading(sensor(fn=0.0, support=0), sensor(fn=0.0, support=0)), 0.06, nominal_effort=4500.0)
    assert cmd.state is ReflexState.CLOSING and cmd.effort == P.e_lim
    d = make_controller(P, "D")
    assert d.step(reading(sensor(fn=0.0, support=0), sensor(fn=0.0, support=0)), 0.06,
                  nominal_effort=4500.0).effort == 4500.0


def _alternate(c, n=30):
    slip = reading(sensor(sy=2 * P.theta_s, fn=0.5 * P.f_lim))
    over = reading(sensor(fn=1.2 * P.f_lim))
    efforts = []
    for k in range(n):
        efforts.append(c.step(slip if k % 2 == 0 else over, P_HOLD).effort)
    return np.array(efforts)


def test_arbitration_ends_the_saw_tooth_without_giving_up_either_guarantee():
    d, a = _raised("D", steps=5), _raised("Ra", steps=5)  # both at 2700 counts, over e_init
    ed, ea = _alternate(d), _alternate(a)
    assert ed[-1] < ed[1] - 5 * (P.de_prot - P.de_slip)  # D walks down by de_prot - de_slip per pair
    assert ea[-1] == ea[1] and ea[-2] == ea[0]           # Ra: a plateau, slip +de_slip, protect -de_slip
    assert np.all(np.diff(ea)[0::2] < 0)                  # protect still lowers the effort every time
    # protect without a preceding raise is Algorithm 1's de_prot; slip with protect in one cycle too
    a2 = _raised("Ra", steps=5)
    a2.step(reading(), P_HOLD)
    cmd = a2.step(reading(sensor(fn=1.2 * P.f_lim)), P_HOLD)
    assert cmd.effort == P.e_init + 5 * P.de_slip - P.de_prot
    both = a2.step(reading(sensor(fn=1.2 * P.f_lim, sy=2 * P.theta_s)), P_HOLD)
    assert both.effort == max(cmd.effort + P.de_slip - P.de_prot, P.e_init)


def test_faults_hold_the_last_command_as_in_algorithm_1():
    r = holding("R")
    before = r.step(reading(sensor(sy=2 * P.theta_s)), P_HOLD, measured_effort=1200.0)
    cmd = r.step(None, P_HOLD, measured_effort=1200.0)
    assert cmd.fault and (cmd.effort, cmd.position) == (before.effort, before.position)
    bad = reading(sensor(valid=False))
    assert r.step(bad, P_HOLD, measured_effort=float("nan")).effort == before.effort


def test_cofire_holds_the_effort_and_each_channel_alone_still_acts():
    both = reading(sensor(fn=1.2 * P.f_lim, sy=2 * P.theta_s))
    d, c = _raised("D", steps=5), _raised("R", steps=5)
    e0 = c.effort
    assert d.step(both, P_HOLD).effort == e0 + P.de_slip - P.de_prot  # Algorithm 1: protect wins, net down
    cmd = c.step(both, P_HOLD, measured_effort=e0)
    assert cmd.fired == ("slip", "protect") and cmd.effort == e0 and cmd.position == c.position
    assert c.step(reading(sensor(fn=1.2 * P.f_lim)), P_HOLD).effort == e0 - P.de_prot  # R1 alone lowers
    assert c.step(reading(sensor(sy=2 * P.theta_s)), P_HOLD).effort == e0 - P.de_prot + P.de_slip  # R2 alone raises
