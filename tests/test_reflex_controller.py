"""Algorithm 1: transitions, each channel's effect and clamps, fail-closed behaviour, properties."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tactilereflex_gym.reflex import (
    CHANNEL_SETS,
    ProxyReading,
    ReflexController,
    ReflexParams,
    ReflexState,
    SensorReading,
)
from tactilereflex_gym.reflex import controller as ctl

P = ReflexParams.preset("soft")


def sensor(fn=5.0, sy=0.0, support=5000, cy=200.0, fn_ema=None, sy_ema=None, valid=True) -> SensorReading:
    contact = support >= P.n_min
    return SensorReading(
        fn_raw=fn, cop=(320.0, cy) if contact else None, sy_raw=sy, support=support, in_contact=contact,
        fn_ema=fn if fn_ema is None else fn_ema, sy_ema=sy if sy_ema is None else sy_ema, valid=valid,
    )


def reading(left: SensorReading | None = None, right: SensorReading | None = None) -> ProxyReading:
    left, right = left or sensor(), right or sensor()
    dual = left.in_contact and right.in_contact
    return ProxyReading(
        left=left, right=right, fn_ema_max=max(left.fn_ema, right.fn_ema), sy_ema_max=max(left.sy_ema, right.sy_ema),
        cop_y_mean=0.5 * (left.cop[1] + right.cop[1]) if dual else None, dual_contact=dual,
    )


def holding(channels="D", p_hold=0.03, params=P) -> ReflexController:
    c = ReflexController(params, channels)
    c.step(reading(sensor(fn=0.0, support=0), sensor(fn=0.0, support=0)), 0.06)
    cmd = c.step(reading(), p_hold)
    assert cmd.state is ReflexState.HOLDING and cmd.p_hold == p_hold
    return c


def test_idle_closing_holding():
    c = ReflexController(P)
    assert c.state is ReflexState.IDLE
    free = reading(sensor(fn=0.0, support=0), sensor(fn=0.0, support=0))
    cmd = c.step(free, 0.06)
    assert cmd.state is ReflexState.CLOSING and cmd.effort == P.e_init
    assert cmd.position == pytest.approx(0.06 - P.close_step)
    cmd = c.step(free, 0.058)
    assert cmd.position == pytest.approx(0.06 - 2 * P.close_step)
    one_side = reading(sensor(fn=P.f_stop * 2), sensor(fn=P.f_stop * 0.5))
    assert c.step(one_side, 0.05).state is ReflexState.CLOSING  # min over sensors decides
    cmd = c.step(reading(sensor(fn=P.f_stop), sensor(fn=P.f_stop)), 0.041)
    assert cmd.state is ReflexState.HOLDING and cmd.p_hold == 0.041 and cmd.position == 0.041
    assert c.step(reading(), 0.041, grasp=False).state is ReflexState.IDLE


def test_nominal_effort_overrides_e_init():
    c = ReflexController(P)
    cmd = c.step(reading(), 0.05, nominal_effort=2000)
    assert cmd.state is ReflexState.HOLDING and cmd.effort == 2000 and cmd.e_floor == 2000
    with pytest.raises(ValueError) as info:
        ReflexController(P).step(reading(), 0.05, nominal_effort=9000)
    assert str(info.value) == ctl.ERR_NOMINAL_EFFORT.format(value=9000, e_max=P.e_max)


def test_anti_slip_raises_effort_and_tightens_within_budget():
    c = holding()
    n_budget = math.ceil(P.dp_max / P.dp_slip)
    for k in range(1, max(n_budget, 15) + 1):
        cmd = c.step(reading(sensor(sy=P.theta_s)), 0.03)  # >= theta_s fires
        assert cmd.fired == ("slip",) and cmd.slip == (True, False)
        assert cmd.effort == min(P.e_init + k * P.de_slip, P.e_max)
        assert cmd.position == pytest.approx(max(0.03 - k * P.dp_slip, 0.03 - P.dp_max))
        assert cmd.slip_tightening <= P.dp_max + 1e-12
    assert cmd.effort == P.e_max


def test_slip_needs_contact_gate():
    c = holding()
    cmd = c.step(reading(sensor(sy=5.0, support=P.n_min - 1)), 0.03)
    assert "slip" not in cmd.fired and cmd.slip == (False, False)


def test_protect_cotriggering_with_slip_lowers_effort():
    c = holding()
    for _ in range(5):
        c.step(reading(sensor(sy=1.0)), 0.03)
    e_before, p_before = c.effort, c.position
    cmd = c.step(reading(sensor(sy=1.0, fn=P.f_lim * 2)), 0.03)
    assert cmd.fired == ("slip", "protect")
    assert cmd.effort == e_before + P.de_slip - P.de_prot < e_before
    assert cmd.position == pytest.approx(min(p_before - P.dp_slip + P.dp_prot, 0.03))


def test_protect_at_e_max_still_lowers():
    c = holding()
    while c.effort < P.e_max:
        c.step(reading(sensor(sy=1.0)), 0.03)
    cmd = c.step(reading(sensor(sy=1.0, fn=P.f_lim * 2)), 0.03)
    assert cmd.effort == P.e_max - P.de_prot


def test_release_needs_quiet_dual_contact_and_cop_drop():
    c = holding()
    for _ in range(3):
        c.step(reading(sensor(sy=1.0)), 0.03)  # raise effort first
    e0 = c.effort
    drop = P.theta_c * 2  # CoP moves up by twice the threshold
    cmd = c.step(reading(sensor(cy=200 + drop), sensor(cy=200 + drop)), 0.03)
    assert cmd.fired == ("release",)
    assert cmd.effort == e0 - P.de_rel
    # fast tracking: the reference moves alpha_rel of the way after the background step
    bg = (1 - P.alpha_bg) * 200 + P.alpha_bg * (200 + drop)
    assert cmd.cop_ref == pytest.approx((1 - P.alpha_rel) * bg + P.alpha_rel * (200 + drop))
    # closed loop: release stops by itself once the reference has caught up
    fired = [c.step(reading(sensor(cy=200 + drop), sensor(cy=200 + drop)), 0.03).fired for _ in range(10)]
    assert fired[-1] == ()


@pytest.mark.parametrize(
    "bad",
    [
        dict(left=sensor(sy_ema=P.theta_q * 2, cy=150), right=sensor(cy=150)),  # shear not quiet
        dict(left=sensor(cy=150), right=sensor(support=0, fn=0.0)),  # no dual contact
    ],
)
def test_release_blocked(bad):
    c = holding()
    for _ in range(3):
        c.step(reading(sensor(sy=1.0)), 0.03)
    assert "release" not in c.step(reading(**bad), 0.03).fired


def test_release_needs_initialised_reference():
    c = ReflexController(P)
    c.step(reading(sensor(), sensor(support=0, fn=0.0)), 0.05)  # closing, no dual contact
    cmd = c.step(reading(sensor(fn=P.f_stop * 2), sensor(fn=P.f_stop * 2, support=100, cy=0)), 0.04)
    assert cmd.state is ReflexState.HOLDING and cmd.cop_ref is None  # right support < n_min
    cmd = c.step(reading(sensor(cy=100), sensor(cy=100)), 0.04)
    assert cmd.cop_ref == 100 and cmd.dcy is None and cmd.fired == ()


@pytest.mark.parametrize("name", list(CHANNEL_SETS))
def test_channel_sets(name):
    c = holding(name)
    for _ in range(3):
        c.step(reading(sensor(sy=1.0)), 0.03)
    rel = c.step(reading(sensor(cy=170), sensor(cy=170)), 0.03)
    assert ("release" in rel.fired) == ("release" in CHANNEL_SETS[name])
    prot = c.step(reading(sensor(fn=P.f_lim * 2)), 0.03)
    assert ("protect" in prot.fired) == ("protect" in CHANNEL_SETS[name])


def test_unknown_channel_set():
    with pytest.raises(ValueError) as info:
        ReflexController(P, "E")
    assert str(info.value) == ctl.ERR_CHANNELS.format(value="E", choices=sorted(CHANNEL_SETS))


@pytest.mark.parametrize(
    ("rd", "fault"),
    [
        (None, ctl.FAULT_NO_READING),
        (reading(sensor(sy=5.0, valid=False)), ctl.FAULT_INVALID_READING),
        (reading(sensor(sy=math.nan)), ctl.FAULT_NONFINITE),
        # a NaN EMA of the right sensor that max() dropped from the aggregate (issue 16)
        (reading(sensor(), sensor(sy_ema=math.nan)), ctl.FAULT_NONFINITE),
    ],
)
def test_fails_closed_while_holding(rd, fault):
    c = holding()
    e, p = c.effort, c.position
    cmd = c.step(rd, 0.03)
    assert cmd.fault == fault and cmd.effort == e and cmd.position == p and cmd.fired == ()


def test_fails_closed_while_closing():
    c = ReflexController(P)
    free = reading(sensor(fn=0.0, support=0), sensor(fn=0.0, support=0))
    p1 = c.step(free, 0.06).position
    cmd = c.step(None, 0.058)
    assert cmd.state is ReflexState.CLOSING and cmd.position == p1  # no further closing
    assert ReflexController(P).step(free, math.nan).fault == ctl.FAULT_POSITION


def test_to_dict_is_flat_and_json_able():
    import json

    c = holding()
    d = c.step(reading(sensor(sy=1.0)), 0.03).to_dict()
    json.dumps(d)
    assert d["state"] == "HOLDING" and d["fired"] == ["slip"] and "left_sy_raw" in d


_sensor_st = st.builds(
    sensor,
    fn=st.floats(0, 200),
    sy=st.floats(0, 3),
    support=st.sampled_from([0, P.n_min - 1, P.n_min, 20000]),
    cy=st.floats(0, 480),
    fn_ema=st.floats(0, 200),
    sy_ema=st.floats(0, 3),
    valid=st.booleans(),
)


@settings(max_examples=60, deadline=None)
@given(
    steps=st.lists(
        st.tuples(st.one_of(st.none(), st.builds(reading, _sensor_st, _sensor_st)), st.floats(0, 0.07), st.booleans() | st.just(True)),
        min_size=1,
        max_size=60,
    ),
    channels=st.sampled_from(sorted(CHANNEL_SETS)),
)
def test_property_clamps_hold_for_any_sequence(steps, channels):
    c = ReflexController(P, channels)
    for rd, pos, grasp in steps:
        before = (c.state, c.effort, c.position)
        cmd = c.step(rd, pos, grasp=grasp)
        if before[0] is ReflexState.HOLDING and cmd.state is ReflexState.HOLDING:
            if "slip" in cmd.fired and "protect" in cmd.fired:
                assert cmd.effort < before[1] or cmd.effort == P.e_init  # R1 + R2 never raises effort
            if rd is None or not rd.valid:
                assert (cmd.effort, cmd.position) == before[1:]  # fails closed: nothing moves
            if "slip" not in cmd.fired:
                assert cmd.effort <= before[1] and cmd.position >= before[2]  # only R2 tightens
        if cmd.state is ReflexState.HOLDING:
            assert P.e_init <= cmd.effort <= P.e_max
            assert P.p_min - 1e-12 <= cmd.position <= cmd.p_hold + 1e-12
            assert cmd.slip_tightening <= P.dp_max + 1e-12
        if cmd.state is ReflexState.CLOSING:
            assert cmd.effort == P.e_init and P.p_min <= cmd.position <= P.p_open


def test_calibrated_controller_on_a_synthetic_protocol():
    """Thresholds from one synthetic run, controller on another: each channel acts where it should."""
    import warnings

    from tactilereflex_gym.reflex import CalibrationRecording, TactileProxies, calibrate_thresholds
    from tactilereflex_gym.reflex.synthetic import synthetic_protocol

    shape = (120, 160)
    cal_frames = list(synthetic_protocol(shape, seed=21, static_frames=600))
    p0 = ReflexParams(tau=7.0, n_min=25, parallel_sensors=False)
    px = TactileProxies(p0)
    px.set_reference(cal_frames[0].left, cal_frames[0].right)
    rs = [px.update(f.left, f.right, refresh_reference=not f.grasp) for f in cal_frames]
    rec = CalibrationRecording.from_readings(rs, [f.event for f in cal_frames], [f.slip_true for f in cal_frames], p0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        params = calibrate_thresholds(rec).params
    frames = list(synthetic_protocol(shape, seed=21, static_frames=100, noise_seed=22))  # same sensors
    px, ctl = TactileProxies(params), ReflexController(params)
    px.set_reference(frames[0].left, frames[0].right)
    fired = {"slip": set(), "release": set(), "protect": set()}
    for f in frames:
        cmd = ctl.step(px.update(f.left, f.right, refresh_reference=ctl.state is ReflexState.IDLE), 0.04,
                       grasp=f.grasp)
        for ch in cmd.fired:
            fired[ch].add(f.event)
    assert {"liftoff", "push"} <= fired["slip"] and "static" not in fired["slip"]
    assert "press" in fired["protect"] and "static" not in fired["protect"]
    assert fired["release"] and "static" not in fired["release"]


def test_protect_overrides_a_nominal_effort_above_e_init():
    # A policy asking for a crushing grip: R1 goes below its nominal effort (down to e_init) while
    # F_n is over the limit, and nothing but R2 raises the effort again afterwards.
    c = ReflexController(P)
    nominal = P.e_init + 5 * P.de_prot
    assert c.step(reading(), 0.05, nominal_effort=nominal).effort == nominal
    over = reading(sensor(fn=P.f_lim * 2))
    efforts = [c.step(over, 0.05).effort for _ in range(8)]
    assert efforts[0] == nominal - P.de_prot and efforts[-1] == P.e_init
    assert c.step(reading(), 0.05).effort == P.e_init  # quiet: stays low (no squeeze without slip)
    assert c.step(reading(sensor(sy=1.0)), 0.05).effort == P.e_init + P.de_slip
    dcy = P.theta_c * 2  # a load decrease: release never lowers below the effort R1 left either
    for _ in range(3):
        cmd = c.step(reading(sensor(cy=200 + dcy), sensor(cy=200 + dcy)), 0.05)
    assert cmd.effort == P.e_init + P.de_slip
