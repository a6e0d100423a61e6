"""GraspSupervisor on synthetic frames, without any env: intent decoding, fail-safe, stale frames,
the hold strategies and the per-cycle record."""

from __future__ import annotations

import math
import pickle
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tactilereflex_gym.reflex import FrozenHold, GraspSupervisor, ReflexParams, SensingError, SupervisorState
from tactilereflex_gym.reflex.controller import ReflexState
from tactilereflex_gym.reflex.faults import (
    FAULT_COMMAND,
    FAULT_FROZEN,
    FAULT_GARBAGE,
    FAULT_GRIPPER_STATE,
    FAULT_MISMATCH,
    FAULT_MISSING,
)
from tactilereflex_gym.reflex.hold import ERR_HOLD_RATE, ERR_HOLD_S, ERR_HOLD_STEPS, ReflexHold
from tactilereflex_gym.reflex.record import PROXY_FIELDS, proxy_fields
from tactilereflex_gym.reflex.sensing import StaleFrames
from tactilereflex_gym.reflex.supervisor import ERR_MARGIN, ERR_RANGE, ERR_STALE_LIMIT, without_contact_stop
from tactilereflex_gym.reflex.synthetic import ContactPatch, SyntheticSensor

SHAPE = (120, 160)
P = ReflexParams(tau=7.0, n_min=25, parallel_sensors=False)
OPEN, SQUEEZE = 0.07, 0.0
E = 1200.0
OFF, IDLE, CLOSING, HOLDING, FROZEN = SupervisorState


def pattern(template: str) -> str:
    return ".*".join(re.escape(p) for p in re.split(r"\{[^}]*\}", template))


class Gel:
    """Two noisy synthetic sensors: every call renders a fresh (never bit-identical) pair."""

    def __init__(self, seed: int = 0) -> None:
        self.sensors = (SyntheticSensor(SHAPE, seed=seed), SyntheticSensor(SHAPE, seed=seed + 1))
        self.slide = 0.0

    def free(self) -> tuple[np.ndarray, np.ndarray]:
        return tuple(s.render(None) for s in self.sensors)

    def touch(self, slide_px: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Firm contact on both gels (F_n_raw well above F_stop); ``slide_px`` moves the object's texture."""
        self.slide += slide_px
        h, w = SHAPE
        patch = ContactPatch(w * 0.5, h * 0.5, w * 0.16, h * 0.16, depth=40.0)
        return tuple(s.render(patch, self.slide) for s in self.sensors)


def supervisor(**kw) -> tuple[GraspSupervisor, Gel]:
    gel = Gel()
    sup = GraspSupervisor(kw.pop("params", P), **kw)
    sup.reset(gel.free(), (OPEN, 0.0))
    return sup, gel


def holding(**kw) -> tuple[GraspSupervisor, Gel, float]:
    """A supervisor that closed from 0.07 m onto an object at 0.04 m and holds it (quietly)."""
    sup, gel = supervisor(**kw)
    assert sup.step((SQUEEZE, E), gel.free(), (OPEN, 0.0)).state is CLOSING
    r = sup.step((SQUEEZE, E), gel.touch(), (0.04, 900.0))
    assert r.state is HOLDING and r.p_hold == 0.04
    r = sup.step((SQUEEZE, E), gel.touch(), (0.04, 1100.0))
    assert r.state is HOLDING and r.fired == ()
    return sup, gel, 0.04


def no_more_squeeze(prev: tuple[float, float], sent: tuple[float, float]) -> bool:
    return sent[0] >= prev[0] and sent[1] <= prev[1]


# ---------------------------------------------------------------------- intent decoding
def test_idle_passes_anything_but_a_close_intent_through():
    sup, gel = supervisor()
    margin = sup.intent_margin
    for policy in [(OPEN, E), (OPEN - margin / 2, E), (SQUEEZE, 0.0), (0.03, 0.0)]:
        r = sup.step(policy, gel.free(), (OPEN, 0.0))
        assert r.state is IDLE and r.sent == policy and not r.intervened and r.fired == ()
    assert sup.state is IDLE and r.e_nominal is None


def test_close_intent_closes_at_the_nominal_effort_by_close_step():
    sup, gel = supervisor()
    r1 = sup.step((0.05, 1700.0), gel.free(), (0.06, 0.0))  # 0.05 < 0.06 - margin: a close intent
    assert r1.state is CLOSING and r1.sent == pytest.approx((0.06 - P.close_step, 1700.0)) and r1.intervened
    assert r1.e_nominal == 1700.0
    r2 = sup.step((0.05, 2500.0), gel.free(), (0.058, 0.0))  # later efforts do not change this grasp's
    assert r2.sent == pytest.approx((0.06 - 2 * P.close_step, 1700.0))
    assert sup.step((SQUEEZE, 9e9), gel.free(), (0.05, 0.0)).fault == FAULT_COMMAND
    high, _ = supervisor(params=P.replace(e_max=3000.0))
    assert high.step((SQUEEZE, 4000.0), gel.free(), (OPEN, 0.0)).sent[1] == 3000.0  # e_init <= e_max


def test_gentle_close_is_taken_over_only_once_both_gels_touch():
    sup, gel = supervisor()
    near = (0.04 - sup.intent_margin / 2, E)  # within the margin of the opening: no close intent...
    assert sup.step(near, gel.free(), (0.04, 0.0)).state is IDLE
    r = sup.step(near, gel.touch(), (0.04, 0.0))  # ...unless both sensors already touch
    assert r.state is HOLDING and r.p_hold == 0.04


def test_open_intent_leaves_the_grasp_and_is_sent_that_very_cycle():
    sup, gel, p_hold = holding()
    stay = (p_hold + sup.intent_margin / 2, E)
    assert sup.step(stay, gel.touch(), (p_hold, 1200.0)).state is HOLDING
    r = sup.step((p_hold + 2 * sup.intent_margin, 1000.0), gel.touch(), (p_hold, 1200.0))
    assert r.state is IDLE and r.sent == (p_hold + 2 * sup.intent_margin, 1000.0) and r.p_hold is None
    assert r.e_nominal == E  # the last grasp's nominal effort stays on record until the next one
    sup, gel, p_hold = holding()
    r = sup.step((SQUEEZE, 0.0), gel.touch(), (p_hold, 1200.0))  # zero effort is an open intent
    assert r.state is IDLE and r.sent == (SQUEEZE, 0.0)


def test_closing_stops_at_the_policy_stroke_and_ends_the_grasp():
    sup, gel = supervisor()
    limit = OPEN - 2.5 * P.close_step
    states, sent = [], []
    stroke = OPEN
    for _ in range(5):
        r = sup.step((limit, E), gel.free(), (stroke, 0.0))
        states.append(r.state)
        sent.append(r.sent[0])
        stroke = r.sent[0]  # the fingers follow the command: nothing between them
    assert states[:3] == [CLOSING, CLOSING, CLOSING] and min(sent) >= limit
    assert sent[2] == pytest.approx(limit)  # the cycle that reaches it still reads CLOSING ...
    assert states[3:] == [IDLE, IDLE] and sent[3:] == [limit, limit]  # ... then IDLE, pass-through
    assert sup.state is IDLE


def test_holding_runs_algorithm_1_within_its_clamps():
    sup, gel, p_hold = holding()
    efforts = []
    for _ in range(12):
        r = sup.step((SQUEEZE, E), gel.touch(slide_px=1.0), (p_hold, 1200.0))
        efforts.append(r.sent[1])
        assert r.state is HOLDING and "slip" in r.fired and r.slip == (True, True)
        assert p_hold - P.dp_max - 1e-12 <= r.sent[0] <= p_hold
    assert efforts == sorted(efforts) and efforts[-1] > E
    assert r.counters["n_slip"] == 12 and r.counters["effort_max"] == efforts[-1]


def test_reference_follows_the_image_only_without_a_grasp():
    sup, gel = supervisor()
    refresh = []
    update = sup.proxies.update

    def spy(left, right, refresh_reference=True):
        refresh.append(refresh_reference)
        return update(left, right, refresh_reference=refresh_reference)

    sup.proxies.update = spy
    sup.step((OPEN, E), gel.free(), (OPEN, 0.0))  # IDLE
    sup.step((SQUEEZE, E), gel.free(), (OPEN, 0.0))  # IDLE -> CLOSING
    sup.step((SQUEEZE, E), gel.free(), (0.068, 0.0))  # CLOSING
    sup.step((SQUEEZE, E), gel.touch(), (0.04, 0.0))  # -> HOLDING
    sup.step((SQUEEZE, E), gel.touch(), (0.04, 0.0))  # HOLDING
    sup.step((OPEN, E), gel.touch(), (0.04, 0.0))  # -> IDLE
    assert refresh == [True, True, False, False, False, False]
    off, gel = supervisor(enabled=False)
    update_off = off.proxies.update
    off.proxies.update = lambda left, right, refresh_reference=True: refresh.append(refresh_reference) or update_off(
        left, right, refresh_reference=refresh_reference)
    off.step((SQUEEZE, E), gel.touch(), (0.04, 0.0))
    assert refresh[-1] is True  # pass-through: the proxies' own no-contact gating applies


def test_pass_through_sends_the_policy_command_and_still_counts_slip():
    sup, gel = supervisor(enabled=False)
    recs = []
    for policy in [(SQUEEZE, E), (SQUEEZE, 5000.0), (SQUEEZE, 5000.0)]:
        r = sup.step(policy, gel.touch(slide_px=1.0), (0.04, 1200.0))
        assert r.state is OFF and r.sent == policy and not r.intervened and r.fired == ()
        recs.append(r)
    assert r.counters["n_slip_frames"] == sum(any(r.slip) for r in recs) > 0 and r.counters["n_slip"] == 0
    assert r.counters["effort_min"] == E and r.counters["effort_max"] == 5000.0  # dual contact: grasping


# ---------------------------------------------------------------------- fail-safe
def test_bad_frames_while_holding_never_squeeze_more():
    sup, gel, p_hold = holding()
    prev = sup.last_sent
    bad = {
        FAULT_MISSING: None,
        FAULT_GARBAGE: (gel.free()[0], np.full(SHAPE, np.nan)),
        FAULT_MISMATCH: (gel.free()[0], gel.free()[1][:-8]),
    }
    for fault, frames in bad.items():
        for policy in [(SQUEEZE, 5000.0), (p_hold - 0.01, 3000.0)]:  # the policy asks for more squeeze
            r = sup.step(policy, frames, (p_hold, 1200.0))
            assert r.faults == (fault,) and r.state is HOLDING and r.fired == ()
            assert no_more_squeeze(prev, r.sent)
            prev = r.sent
    # a uniform (dead) image reads as garbage too: the proxies flag it implausible
    r = sup.step((SQUEEZE, 5000.0), (np.full(SHAPE, 90, np.uint8), gel.touch()[1]), (p_hold, 1200.0))
    assert r.faults == (FAULT_GARBAGE,) and no_more_squeeze(prev, r.sent)
    # sensing back: the reflex acts again
    r = sup.step((SQUEEZE, E), gel.touch(slide_px=1.0), (p_hold, 1200.0))
    assert r.fault == "" and "slip" in r.fired


def test_dead_gripper_link_never_squeezes_more():
    sup, gel, p_hold = holding()
    prev = sup.last_sent
    for measured in [(math.nan, math.nan), None, ("x", 1.0), (p_hold, math.inf)]:
        r = sup.step((SQUEEZE, 5000.0), gel.touch(slide_px=1.0), measured)
        assert r.faults == (FAULT_GRIPPER_STATE,) and r.fired == () and no_more_squeeze(prev, r.sent)
        assert not all(math.isfinite(v) for v in r.measured)


def test_valid_open_intent_opens_during_a_fault():
    sup, gel, p_hold = holding()
    r = sup.step((OPEN, 1000.0), None, (p_hold, 1200.0))
    assert r.faults == (FAULT_MISSING,) and r.state is IDLE and r.sent == (OPEN, 1000.0)
    # ... but the fail-safe never raises the effort on an open command either
    sup, gel, p_hold = holding()
    e_last = sup.last_sent[1]
    assert sup.step((OPEN, 4000.0), None, (p_hold, 1200.0)).sent == (OPEN, e_last)


def test_bad_sensing_blocks_a_new_grasp():
    sup, gel = supervisor()
    sup.step((OPEN, E), gel.free(), (OPEN, 0.0))
    for _ in range(4):
        r = sup.step((SQUEEZE, 3000.0), None, (OPEN, 0.0))
        assert r.state is IDLE and r.sent == (OPEN, E)  # stroke >= last, effort <= last


@pytest.mark.parametrize("policy", [(math.nan, E), (SQUEEZE, math.inf), (-0.01, E), (0.5, E), (SQUEEZE, 6000.0)])
def test_invalid_policy_command_holds_the_last_command(policy):
    sup, gel, p_hold = holding()
    last = sup.last_sent
    r = sup.step(policy, gel.touch(slide_px=1.0), (p_hold, 1200.0))
    assert r.faults == (FAULT_COMMAND,) and r.sent == last and r.state is HOLDING and r.intervened


_frames = st.sampled_from(["touch", "slide", "missing", "nan", "small", "stale"])


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(-0.02, 0.09) | st.just(math.nan), st.floats(-100, 6000), _frames,
                          st.booleans()), min_size=1, max_size=20))
def test_property_bad_sensing_never_squeezes_more(cycles):
    sup, gel, p_hold = holding(stale_limit=1)
    last = gel.touch()
    for p_cmd, e_cmd, kind, dead in cycles:
        if kind in ("touch", "slide"):
            frames = last = gel.touch(1.0 if kind == "slide" else 0.0)
        else:
            frames = {"missing": None, "nan": (last[0], np.full(SHAPE, np.nan)),
                      "small": (last[0][:-4], last[1][:-4]), "stale": last}[kind]
        prev = sup.last_sent
        r = sup.step((p_cmd, e_cmd), frames, (math.nan, 0.0) if dead else (p_hold, 1200.0))
        assert all(math.isfinite(v) for v in r.sent)
        assert 0.0 <= r.sent[0] <= 0.07 and 0.0 <= r.sent[1] <= 5000.0
        if r.faults:
            assert no_more_squeeze(prev, r.sent)


# ---------------------------------------------------------------------- stale frames
def test_stale_frames_counts_bit_identical_repeats():
    det = StaleFrames(limit=3)
    a = (np.zeros(SHAPE, np.uint8), np.ones(SHAPE, np.uint8))
    b = (np.ones(SHAPE, np.uint8), np.ones(SHAPE, np.uint8))
    assert [det.stale(a) for _ in range(6)] == [False, False, False, True, True, True]
    assert det.stale(b) is False and det.repeats == 0
    # the detector keeps its own copy: a driver overwriting its buffer in place is a new frame
    det = StaleFrames(limit=1)
    buf = (a[0].copy(), a[1].copy())
    det.stale(buf)
    buf[0][0, 0] = 7
    assert det.stale(buf) is False
    assert det.stale(buf) is True
    never = StaleFrames(limit=None)
    assert not any(never.stale(a) for _ in range(10)) and never.repeats == 9


def test_frozen_camera_fails_safe_after_the_stale_limit():
    sup, gel, p_hold = holding(stale_limit=3)
    stuck = gel.touch()
    faults = [sup.step((SQUEEZE, 5000.0), stuck, (p_hold, 1200.0)).fault for _ in range(6)]
    # the first stuck pair is new; its 3rd repeat is the first frozen one
    assert faults == ["", "", "", FAULT_FROZEN, FAULT_FROZEN, FAULT_FROZEN]
    assert sup.step((SQUEEZE, E), gel.touch(), (p_hold, 1200.0)).fault == ""
    sup, gel, p_hold = holding(stale_limit=None)
    assert all(sup.step((SQUEEZE, E), stuck, (p_hold, 1200.0)).fault == "" for _ in range(6))


def test_the_reset_pair_counts_as_the_previous_frame():
    gel = Gel()
    sup = GraspSupervisor(P, stale_limit=1)
    ref = gel.free()
    sup.reset(ref, (OPEN, 0.0))
    assert sup.step((OPEN, E), ref, (OPEN, 0.0)).fault == FAULT_FROZEN


# ---------------------------------------------------------------------- hold strategies
def test_frozen_hold_freezes_after_hold_steps_of_reflex_holding():
    hold = FrozenHold(3)
    for k in range(2):
        hold.observe(ReflexState.HOLDING, (0.04, 1200.0 + k))
    assert hold.frozen_command() is None
    hold.observe(ReflexState.CLOSING, (0.05, 1200.0))  # not consecutive: the count starts again
    for k in range(2):
        hold.observe(ReflexState.HOLDING, (0.04, 1300.0 + k))
    assert hold.frozen_command() is None
    hold.observe(ReflexState.HOLDING, (0.04, 1302.0))
    assert hold.frozen_command() == (0.04, 1302.0)
    assert hold.record() == {"frozen": True, "p_grasp": 0.04, "e_grasp": 1302.0}
    hold.reset()
    assert hold.frozen_command() is None and hold.record()["p_grasp"] is None
    assert FrozenHold.after(2.0, 12.0).hold_steps == 24 and FrozenHold.after(0.01, 12.0).hold_steps == 1
    assert ReflexHold().frozen_command() is None and ReflexHold().record() == {}


@pytest.mark.parametrize("steps", [0, -1, 1.5, True])
def test_frozen_hold_refuses_bad_step_counts(steps):
    with pytest.raises(ValueError, match=pattern(ERR_HOLD_STEPS)):
        FrozenHold(steps)


@pytest.mark.parametrize("hold_s, template", [(0.0, ERR_HOLD_S), (-1.0, ERR_HOLD_S), (math.nan, ERR_HOLD_S),
                                              (True, ERR_HOLD_S), ("2", ERR_HOLD_S)])
def test_frozen_hold_refuses_bad_hold_times(hold_s, template):
    with pytest.raises(ValueError, match=pattern(template)):
        FrozenHold.after(hold_s, 12.0)
    with pytest.raises(ValueError, match=pattern(ERR_HOLD_RATE)):
        FrozenHold.after(2.0, hold_s)


def test_supervisor_with_frozen_hold_sends_the_grasp_command_unchanged():
    sup, gel, p_hold = holding(hold=FrozenHold(4))  # 2 HOLDING cycles so far
    recs = [sup.step((SQUEEZE, E), gel.touch(slide_px=1.0), (p_hold, 1200.0)) for _ in range(8)]
    assert [r.state for r in recs] == [HOLDING, HOLDING] + [FROZEN] * 6
    grasp = recs[1].sent  # the command of the 4th HOLDING cycle
    assert recs[1].hold == {"frozen": True, "p_grasp": grasp[0], "e_grasp": grasp[1]}
    assert "slip" in recs[1].fired and grasp[1] > E  # the reflex acted up to the freeze ...
    frozen = recs[2:]
    assert all(r.sent == grasp and r.fired == () for r in frozen)  # ... and not after it
    assert all(r.frozen_slip and r.slip == (True, True) for r in frozen)
    assert frozen[-1].counters["n_frozen_slip"] == 6 and frozen[-1].counters["n_slip"] == recs[1].counters["n_slip"]
    assert frozen[-1].p_hold == p_hold and sup.state is FROZEN
    # an open intent is measured from the frozen stroke (below p_hold after anti-slip tightened)
    m = sup.intent_margin
    assert grasp[0] < p_hold
    assert sup.step((grasp[0] + m / 2, E), gel.touch(), (p_hold, 1200.0)).state is FROZEN
    opening = grasp[0] + m + (p_hold - grasp[0]) / 2  # above p_grasp + margin, not above p_hold + margin
    r = sup.step((opening, E), gel.touch(), (p_hold, 1200.0))
    assert r.state is IDLE and r.hold["frozen"] is False and r.sent == (opening, E)


def test_frozen_hold_under_bad_sensing_keeps_the_fail_safe():
    sup, gel, p_hold = holding(hold=FrozenHold(2))  # frozen on the 2nd HOLDING cycle
    assert sup.state is FROZEN
    frozen = sup.last_sent
    r = sup.step((SQUEEZE, 5000.0), None, (p_hold, 1200.0))
    assert r.state is FROZEN and r.faults == (FAULT_MISSING,) and no_more_squeeze(frozen, r.sent)
    r = sup.step((OPEN, 0.0), None, (p_hold, 1200.0))
    assert r.state is IDLE and r.sent == (OPEN, 0.0)


# ---------------------------------------------------------------------- the real calibration's closing
def test_without_contact_stop_closes_through_contact():
    sup, gel = supervisor(params=without_contact_stop(P))
    states = [sup.step((SQUEEZE, E), gel.touch(), (0.04, 1200.0)).state for _ in range(5)]
    assert states == [CLOSING] * 5 and sup.last_sent[0] == pytest.approx(0.04 - 5 * P.close_step)
    ceiling = 255.0**P.gamma
    assert without_contact_stop(P).f_stop > ceiling  # no 8-bit frame reaches it


# ---------------------------------------------------------------------- construction, reset, record
@pytest.mark.parametrize(
    "kwargs, template",
    [({"intent_margin": -0.001}, ERR_MARGIN), ({"intent_margin": math.nan}, ERR_MARGIN),
     ({"stale_limit": 0}, ERR_STALE_LIMIT), ({"stale_limit": True}, ERR_STALE_LIMIT),
     ({"stroke_range": (0.07, 0.0)}, ERR_RANGE), ({"effort_range": (0.0,)}, ERR_RANGE)],
)
def test_bad_arguments_are_refused(kwargs, template):
    with pytest.raises(ValueError, match=pattern(template)):
        GraspSupervisor(P, **kwargs)


def test_reset_needs_a_reference_and_a_gripper_state():
    gel = Gel()
    sup = GraspSupervisor(P)
    for frames, fault in [(None, FAULT_MISSING), ((gel.free()[0], None), FAULT_MISSING),
                          ((gel.free()[0], gel.free()[1][:-8]), FAULT_MISMATCH),
                          ((gel.free()[0], np.zeros(SHAPE)), FAULT_GARBAGE)]:
        with pytest.raises(SensingError) as err:
            sup.reset(frames, (OPEN, 0.0))
        assert err.value.fault == fault
    with pytest.raises(SensingError) as err:
        sup.reset(gel.free(), (math.nan, 0.0))
    assert err.value.fault == FAULT_GRIPPER_STATE
    with pytest.raises(SensingError, match="read timed out") as err:
        sup.reset(None, (OPEN, 0.0), frames_error="read timed out")
    assert err.value.fault == FAULT_MISSING
    sup.reset(gel.free(), (0.09, -700.0))  # the first fail-safe reference: measured, clipped, |effort|
    assert sup.last_sent == (0.07, 700.0)


def test_reset_forgets_the_episode():
    sup, gel, p_hold = holding(hold=FrozenHold(2))
    sup.step((SQUEEZE, E), None, (p_hold, 1200.0))
    sup.reset(gel.free(), (OPEN, 0.0))
    assert sup.state is IDLE and sup.counters["n_steps"] == 0 and sup.counters["n_faults"] == 0
    r = sup.step((OPEN, E), gel.free(), (OPEN, 0.0))
    assert r.step == 0 and r.e_nominal is None and r.p_hold is None and r.hold["frozen"] is False


def test_record_keys_and_proxy_fields():
    sup, gel, p_hold = holding()
    r = sup.step((SQUEEZE, E), gel.touch(), (p_hold, 1200.0))
    rec = r.to_record()
    assert list(rec)[:17] == ["state", "channels", "enabled", "fired", "intervened", "fault", "policy_cmd",
                              "sent_cmd", "measured", "proxies", "slip", "frozen_slip", "dcy", "cop_ref",
                              "p_hold", "slip_tightening", "e_nominal"]
    assert rec["state"] == "HOLDING" and type(rec["state"]) is str and rec["channels"] == "D"
    assert list(rec)[17:] == list(sup.counters) and rec["n_steps"] == 4 and r.step == 3
    assert tuple(rec["proxies"]) == PROXY_FIELDS and rec["proxies"] == proxy_fields(r.reading)
    assert rec["proxies"]["fn_raw_l"] == r.reading.left.fn_raw and rec["proxies"]["dual_contact"] is True
    empty = proxy_fields(None)
    assert empty["fn_raw_l"] is None and empty["support_l"] == 0 and empty["dual_contact"] is False


def test_pickled_supervisor_continues_identically():
    sup, gel, p_hold = holding(params=P.replace(parallel_sensors=True), hold=FrozenHold(5))
    clone = pickle.loads(pickle.dumps(sup))
    for _ in range(6):
        frames = gel.touch(slide_px=1.0)
        a, b = sup.step((SQUEEZE, E), frames, (p_hold, 1200.0)), clone.step((SQUEEZE, E), frames, (p_hold, 1200.0))
        assert a.to_record() == b.to_record()
    assert a.state is FROZEN
    sup.close()
    clone.close()

