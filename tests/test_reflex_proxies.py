"""Proxies on images whose answers can be computed by hand."""

from __future__ import annotations

import numpy as np
import pytest

from tactilereflex_gym.reflex import ReflexParams, TactileProxies
from tactilereflex_gym.reflex import frames as fr
from tactilereflex_gym.reflex import proxies as px_mod
from tactilereflex_gym.reflex.synthetic import ContactPatch, SyntheticSensor

H, W = 120, 160


def _background(seed: int = 0) -> np.ndarray:
    # textured like a real gel (a flat image would be flagged as a camera dropout)
    return np.random.default_rng(seed).integers(80, 120, (H, W)).astype(np.uint8)


def _proxies(**kw) -> TactileProxies:
    p = ReflexParams(tau=6.0, n_min=50, morph_kernel=5, gamma=1.5, alpha=0.3, parallel_sensors=False, **kw)
    return TactileProxies(p)


def test_blob_area_intensity_centroid_by_hand():
    ref = _background()
    px = _proxies()
    px.set_reference(ref, ref)
    img = ref.copy()
    img[30:70, 50:100] += 40  # 40 x 50 block, dI = 40 exactly
    r = px.update(img, ref)
    assert r.left.support == 40 * 50
    assert r.left.fn_raw == pytest.approx(40 * 50 * 40**1.5 / (H * W), rel=1e-6)
    assert r.left.cop == pytest.approx((74.5, 49.5))
    assert r.left.in_contact and not r.right.in_contact
    assert r.right.support == 0 and r.right.fn_raw == 0.0 and r.right.cop is None
    assert r.cop_y_mean is None and not r.dual_contact
    assert r.fn_ema_max == pytest.approx(r.left.fn_raw)


def test_weight_exponent_and_dual_cop():
    ref = _background(1)
    px = _proxies()
    px.set_reference(ref, ref)
    a, b = ref.copy(), ref.copy()
    a[10:30, 10:30] += 20
    a[60:80, 100:120] += 80  # brighter block pulls the CoP by its weight 80^1.5 vs 20^1.5
    b[40:60, 40:60] += 30
    r = px.update(a, b)
    wa, wb = 20**1.5, 80**1.5
    cy_left = (wa * 19.5 + wb * 69.5) / (wa + wb)
    assert r.left.cop[1] == pytest.approx(cy_left)
    assert r.cop_y_mean == pytest.approx(0.5 * (cy_left + 49.5))
    assert r.dual_contact


def test_opening_removes_noise_specks():
    ref = _background(2)
    px = _proxies()
    px.set_reference(ref, ref)
    img = ref.copy()
    img[5:7, 5:7] += 50  # 2x2 speck: smaller than the 5x5 opening
    r = px.update(img, ref)
    assert r.left.support == 0


def test_global_brightness_change_is_cancelled():
    ref = _background(3)
    px = _proxies()
    px.set_reference(ref, ref)
    blob = ref.copy()
    blob[30:70, 50:100] += 40
    base = px.update(blob, ref)
    px.reset()
    shifted = px.update(blob + 12, ref + 12)  # +12 grey levels everywhere, over tau
    assert shifted.right.support == 0
    assert shifted.left.support == base.left.support
    assert shifted.left.fn_raw == pytest.approx(base.left.fn_raw)
    assert shifted.left.brightness_offset == pytest.approx(12.0)


def test_brightness_change_without_compensation_floods_the_mask():
    ref = _background(3)
    px = _proxies(brightness_compensation=False, max_support_fraction=0.9)
    px.set_reference(ref, ref)
    r = px.update(ref + 12, ref)
    assert r.left.support == H * W and not r.left.valid  # implausible frame, flagged


@pytest.mark.parametrize("dy", [0.5, 1.0])
def test_known_shift_gives_expected_sy(dy):
    s = SyntheticSensor((240, 320), seed=4, noise_std=0.0)
    p = ReflexParams(flow_backend="farneback_full", n_min=50, parallel_sensors=False)
    px = TactileProxies(p)
    px.set_reference(s.render(None), s.render(None))
    patch = ContactPatch(160, 120, 70, 55)
    px.update(s.render(patch, 0.0), s.render(patch, 0.0))
    r = px.update(s.render(patch, dy), s.render(patch, 0.0))
    assert r.left.sy_raw == pytest.approx(dy, rel=0.15)
    assert r.right.sy_raw < 0.05  # the other sensor did not move


def test_median_is_area_invariant():
    s = SyntheticSensor((240, 320), seed=5, noise_std=1.0)
    p = ReflexParams(n_min=50, parallel_sensors=False)
    px = TactileProxies(p)
    px.set_reference(s.render(None), s.render(None))
    small, large = ContactPatch(160, 120, 25, 20), ContactPatch(160, 120, 110, 90)
    px.update(s.render(small, 0), s.render(large, 0))
    r = px.update(s.render(small, 1.0), s.render(large, 1.0))
    assert r.left.support * 5 < r.right.support
    assert r.left.sy_raw == pytest.approx(r.right.sy_raw, rel=0.1)


def test_reference_refreshes_only_without_contact():
    ref = _background(6)
    p = ReflexParams(n_min=50, parallel_sensors=False, ref_alpha=1.0, brightness_compensation=False)
    px = TactileProxies(p)
    px.set_reference(ref, ref)
    drift = ref + 3  # below tau: no contact, so I_ref follows it
    px.update(drift, drift)
    touched = drift.copy()
    touched[30:70, 50:100] += 40
    r = px.update(touched, drift)
    assert r.left.support == 2000
    # in contact: the reference must not absorb the object
    r2 = px.update(touched, drift)
    assert r2.left.support == 2000


def test_ema_follows_alpha():
    ref = _background(7)
    px = _proxies()
    px.set_reference(ref, ref)
    img = ref.copy()
    img[30:70, 50:100] += 40
    r0 = px.update(ref, ref)
    r1 = px.update(img, ref)
    assert r1.left.fn_ema == pytest.approx(0.3 * r1.left.fn_raw + 0.7 * r0.left.fn_raw)


def test_parallel_and_serial_agree():
    s1, s2 = SyntheticSensor((240, 320), seed=8), SyntheticSensor((240, 320), seed=9)
    frames = [(s1.render(ContactPatch(160, 120, 60, 50), k * 0.7), s2.render(ContactPatch(150, 110, 40, 60), k * 0.3))
              for k in range(3)]
    out = []
    for par in (True, False):
        px = TactileProxies(ReflexParams(n_min=50, parallel_sensors=par))
        px.set_reference(s1.background.astype(np.uint8), s2.background.astype(np.uint8))
        out.append([px.update(a, b).to_dict() for a, b in frames])
        px.close()
    assert out[0] == out[1]


# ------------------------------------------------------------------ bad input
def test_update_before_reference():
    px = _proxies()
    with pytest.raises(RuntimeError, match="set_reference"):
        px.update(_background(), _background())
    assert px_mod.ERR_NO_REFERENCE.startswith("TactileProxies.update()")


@pytest.mark.parametrize(
    ("left", "right", "exc", "expected"),
    [
        (np.zeros((H, W, 3), np.uint8), np.zeros((H, W), np.uint8), ValueError,
         fr.ERR_SHAPE.format(side="left", shape=(H, W, 3))),
        (np.zeros((H, W), np.float32), np.zeros((H, W), np.uint8), ValueError,
         fr.ERR_DTYPE.format(side="left", dtype="float32")),
        (np.full((H, W), np.nan), np.zeros((H, W), np.uint8), ValueError, fr.ERR_NOT_FINITE.format(side="left")),
        (np.zeros((H, W), np.uint8), np.zeros((H, W + 1), np.uint8), ValueError,
         fr.ERR_MISMATCH.format(left=(H, W), right=(H, W + 1))),
        ([[0]], np.zeros((H, W), np.uint8), TypeError, fr.ERR_NOT_ARRAY.format(side="left", kind="list")),
        (np.zeros((H, W), np.uint8), np.zeros((4, 4), np.uint8), ValueError,
         fr.ERR_TOO_SMALL.format(side="right", shape=(4, 4), min_side=fr.MIN_SIDE)),
    ],
)
def test_bad_frames_raise_clear_errors(left, right, exc, expected):
    px = _proxies()
    with pytest.raises(exc) as info:
        px.set_reference(left, right)
    assert str(info.value) == expected
    with pytest.raises(RuntimeError) as info:
        px.update(left, right)  # no reference yet: that is reported first
    assert str(info.value) == px_mod.ERR_NO_REFERENCE


def test_frame_size_must_match_reference():
    px = _proxies()
    px.set_reference(_background(), _background())
    small = np.zeros((H // 2, W // 2), np.uint8)
    with pytest.raises(ValueError) as info:
        px.update(small, small)
    assert str(info.value) == fr.ERR_REF_MISMATCH.format(shape=small.shape, ref=(H, W))


def test_uniform_frame_is_invalid():
    ref = _background()
    px = _proxies()
    px.set_reference(ref, ref)
    r = px.update(np.zeros((H, W), np.uint8), ref)
    assert not r.left.valid and not r.valid


# ------------------------------------------------------------------ properties
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402

_small = arrays(np.uint8, (24, 32), elements=st.integers(0, 255))


@settings(max_examples=40, deadline=None)
@given(ref=_small, frames=st.lists(st.tuples(_small, _small), min_size=1, max_size=4))
def test_property_readings_are_finite_and_bounded(ref, frames):
    p = ReflexParams(n_min=9, morph_kernel=3, parallel_sensors=False, flow_max_pixels=10**4, flow_tile=8,
                     flow_roi_margin=4)
    px = TactileProxies(p)
    px.set_reference(ref, ref)
    for a, b in frames:
        r = px.update(a, b)
        for s in (r.left, r.right):
            assert np.isfinite([s.fn_raw, s.sy_raw, s.fn_ema, s.sy_ema]).all()
            assert s.fn_raw >= 0 and s.sy_raw >= 0 and 0 <= s.support <= 24 * 32
            assert s.in_contact == (s.support >= p.n_min)
            if s.cop is not None:
                assert 0 <= s.cop[0] <= 31 and 0 <= s.cop[1] <= 23
        assert (r.cop_y_mean is not None) == r.dual_contact


def test_noise_frame_is_flagged_and_never_tightens():
    from tactilereflex_gym.reflex import ReflexController, ReflexState

    s = SyntheticSensor((120, 160), seed=11)
    p = ReflexParams(n_min=25, f_stop=0.1, parallel_sensors=False)
    px, ctl = TactileProxies(p), ReflexController(p)
    px.set_reference(s.render(None), s.render(None))
    patch = ContactPatch(80, 60, 40, 30)
    ctl.step(px.update(s.render(patch), s.render(patch)), 0.03)
    assert ctl.state is ReflexState.HOLDING
    e, pos = ctl.effort, ctl.position
    garbage = np.random.default_rng(0).integers(0, 256, (120, 160)).astype(np.uint8)
    reading = px.update(garbage, s.render(patch))
    assert not reading.valid
    cmd = ctl.step(reading, 0.03)
    assert cmd.effort == e and cmd.position == pos and cmd.fault is not None


def test_large_contact_does_not_pull_the_brightness_offset():
    """A contact over most of the gel must not be taken for a global brightness change (that
    would shrink dI and F_n and so weaken force protection)."""
    ref = _background(12)
    px = _proxies()
    px.set_reference(ref, ref)
    grown = []
    for rows in (30, 50, 70, 85, 95, 100):  # the contact grows over frames to 100 of 120 rows
        img = ref.copy()
        img[:rows, :] += 30
        grown.append(px.update(img, ref).left)
    assert grown[-1].brightness_offset == 0.0
    assert grown[-1].support == 100 * W
    plain = _proxies(brightness_compensation=False)
    plain.set_reference(ref, ref)
    assert grown[-1].fn_raw == pytest.approx(plain.update(img, ref).left.fn_raw)


@pytest.mark.parametrize("backend", ["farneback_roi", "dis"])
def test_proxies_pickle_and_copy(backend):
    import copy
    import pickle

    s = SyntheticSensor((120, 160), seed=13)
    px = TactileProxies(ReflexParams(n_min=25, flow_backend=backend))
    px.set_reference(s.render(None), s.render(None))
    patch = ContactPatch(80, 60, 40, 30)
    px.update(s.render(patch, 0.0), s.render(patch, 0.0))
    frames = (s.render(patch, 0.8), s.render(patch, 0.8))
    clones = [pickle.loads(pickle.dumps(px)), copy.deepcopy(px)]
    expected = px.update(*frames).to_dict()
    for c in clones:
        assert c.update(*frames).to_dict() == expected


class _NanOnce:
    """A flow backend that returns NaN once, when armed, and otherwise the real shear."""

    def __init__(self, backend) -> None:
        self.backend, self.armed = backend, False

    def shear(self, prev, cur, mask):
        if self.armed:
            self.armed = False
            return float("nan")
        return self.backend.shear(prev, cur, mask)


@pytest.mark.parametrize("side", [0, 1], ids=["left", "right"])
def test_one_nan_shear_faults_that_cycle_only(side):
    """Issue 16: a NaN from the flow backend must raise a fault for its cycle and leave later cycles
    (EMA and the max over sensors) as if it had never come."""
    import math

    from tactilereflex_gym.reflex import ReflexController, ReflexState

    s = (SyntheticSensor((120, 160), seed=11), SyntheticSensor((120, 160), seed=12))
    p = ReflexParams(n_min=25, f_stop=0.1, parallel_sensors=False)
    px, ctl = TactileProxies(p), ReflexController(p)
    px.set_reference(s[0].render(None), s[1].render(None))
    patch = ContactPatch(80, 60, 40, 30)
    for k in range(4):
        shift = 0.3 * k  # some shear on both sensors, so that both EMAs are non-zero
        r = px.update(s[0].render(patch, shift), s[1].render(patch, shift))
        ctl.step(r, 0.03)
    assert ctl.state is ReflexState.HOLDING and r.left.sy_ema > 0 and r.right.sy_ema > 0
    nan_once = _NanOnce(px._sensors[side].backend)
    px._sensors[side].backend = nan_once
    nan_once.armed = True
    bad = px.update(s[0].render(patch, 1.2), s[1].render(patch, 1.2))
    assert not bad.valid and math.isnan((bad.left, bad.right)[side].sy_raw)
    assert ctl.step(bad, 0.03).fault is not None
    for _ in range(2):
        r = px.update(s[0].render(patch, 1.2), s[1].render(patch, 1.2))
        assert r.valid and math.isfinite(r.left.sy_ema) and math.isfinite(r.right.sy_ema)
        assert r.sy_ema_max == max(r.left.sy_ema, r.right.sy_ema)
        assert ctl.step(r, 0.03).fault is None


def test_aggregates_keep_a_nan_of_either_sensor():
    import math

    assert math.isnan(px_mod._max_or_nan(1.0, math.nan)) and math.isnan(px_mod._max_or_nan(math.nan, 1.0))
    assert px_mod._max_or_nan(1.0, 2.0) == 2.0
    assert px_mod._ema(0.5, math.nan, 0.3) == 0.5 and px_mod._ema(None, math.nan, 0.3) is None
