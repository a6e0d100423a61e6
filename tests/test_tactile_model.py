"""The simulated tactile images, checked through the reflex core's proxies (issue 4)."""

from __future__ import annotations

import math
import warnings

import mujoco
import numpy as np
import pytest

from tactilereflex_gym.reflex import ReflexParams, TactileProxies
from tactilereflex_gym.sim.tactile import (
    ERR_RNG,
    WARN_NONFINITE,
    TactileConfig,
    TactileSensorModel,
    partial_slip_factor,
)
from tactilereflex_gym.sim.tactile_config import ERR_CONFIG, ERR_CONFIG_TYPE, RANDOMIZED_FIELDS
from tactilereflex_gym.sim.tactile_contact import ERR_MISSING_NAME, PadContact
from tactilereflex_gym.sim.tactile_testscene import build_test_scene

SUBSTEPS = 42  # 12 Hz control at the 2 ms physics step


def _step(model, data, frames=1):
    for _ in range(frames * SUBSTEPS):
        mujoco.mj_step(model, data)


class Rig:
    """Test scene + sensor model + proxies, one reading per 12 Hz frame."""

    def __init__(self, config=None, seed=1, **scene):
        self.model, self.data = build_test_scene(**scene)
        self.sensor = TactileSensorModel(self.model, config or TactileConfig())
        self.sensor.reset(np.random.default_rng(seed))
        self.proxies = TactileProxies(ReflexParams())
        self.proxies.set_reference(*self.sensor.render(self.data))

    def squeeze(self, force, settle_frames=8):
        self.data.ctrl[:] = force
        _step(self.model, self.data, settle_frames)
        self.proxies.reset()
        self.read()

    def read(self, frames=1):
        out = []
        for _ in range(frames):
            _step(self.model, self.data)
            out.append(self.proxies.update(*self.sensor.render(self.data), refresh_reference=False))
        return out

    def remove_support(self):
        g = self.model.geom("support").id
        self.model.geom_contype[g] = 0
        self.model.geom_conaffinity[g] = 0


def _sy(readings):
    return np.array([[r.left.sy_raw, r.right.sy_raw] for r in readings])


# ---------------------------------------------------------------------- configuration / api
def test_config_rejects_impossible_values():
    with pytest.raises(ValueError, match=ERR_CONFIG.split("{")[0]):
        TactileConfig(width=8)
    with pytest.raises(ValueError, match="vignette"):
        TactileConfig(vignette=1.5)
    with pytest.raises(ValueError, match=ERR_CONFIG_TYPE.split("{")[0].replace(".", r"\.")):
        TactileConfig(noise_std_grey=math.nan)


def test_reset_needs_a_generator():
    model, _ = build_test_scene()
    sensor = TactileSensorModel(model, TactileConfig(width=160, height=120))
    with pytest.raises(TypeError, match="numpy Generator"):
        sensor.reset(0)
    assert "np_random" in ERR_RNG


def test_model_without_pads_is_refused():
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match="conventions"):
        TactileSensorModel(model)
    assert "pad" in ERR_MISSING_NAME


@pytest.mark.parametrize("size", [(640, 480), (160, 120), (320, 200)])
def test_frames_are_uint8_of_the_configured_size(size):
    model, data = build_test_scene()
    left, right = TactileSensorModel(model, TactileConfig(width=size[0], height=size[1])).render(data)
    for img in (left, right):
        assert img.dtype == np.uint8 and img.shape == (size[1], size[0]) and img.flags.c_contiguous


def test_images_are_a_function_of_state_and_seed():
    def run(seed):
        model, data = build_test_scene()
        sensor = TactileSensorModel(model, TactileConfig(width=160, height=120))
        sensor.reset(np.random.default_rng(seed))
        data.ctrl[:] = 2.0
        frames = []
        for _ in range(3):
            _step(model, data)
            frames.extend(sensor.render(data))
        return frames

    a, b, c = run(5), run(5), run(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_randomisation_changes_parameters_within_the_spread():
    model, _ = build_test_scene()
    sensor = TactileSensorModel(model, TactileConfig(width=160, height=120, randomize=0.2))
    base = TactileConfig()
    seen = set()
    for seed in range(3):
        sensor.reset(np.random.default_rng(seed))
        ratio = sensor.params.noise_std_grey / base.noise_std_grey
        assert 0.8 <= ratio <= 1.2
        seen.add(round(ratio, 6))
    assert len(seen) == 3


def test_each_sensor_unit_draws_its_own_parameters():
    """Two hand-made sensors do not share a gel, an LED or a camera: with a spread each pad gets its
    own draw, so a symmetric squeeze reads a different F_n on the two sides; without one both pads
    are the configured model and read alike."""
    model, _ = build_test_scene()
    plain = TactileSensorModel(model, TactileConfig(width=160, height=120))
    assert plain.pad_params[0] is plain.config and plain.pad_params[1] is plain.config
    sensor = TactileSensorModel(model, TactileConfig(width=160, height=120, randomize=0.2))
    sensor.reset(np.random.default_rng(3))
    left, right = sensor.pad_params
    assert sensor.params is left
    base = TactileConfig()
    for name in RANDOMIZED_FIELDS:
        a, b = getattr(left, name) / getattr(base, name), getattr(right, name) / getattr(base, name)
        assert a <= 1.2 and b <= 1.2 and (name == "background_grey" or min(a, b) >= 0.8)
        assert a != b, name

    def lr_gap(config, seed):
        rig = Rig(config, seed=seed)
        rig.squeeze(2.0)
        r = rig.read(4)[-1]
        return abs(math.log(r.left.fn_raw / r.right.fn_raw))

    # without the cameras' exposure spread, so that only the units' own parameters differ
    same = [lr_gap(TactileConfig(width=160, height=120, exposure_spread=0.0), s) for s in range(4)]
    units = [lr_gap(TactileConfig(width=160, height=120, exposure_spread=0.0, randomize=0.3), s) for s in range(4)]
    assert max(same) < 0.05            # the symmetric squeeze reads alike on identical units
    assert np.mean(units) > 0.1 and min(units) > max(same)


# ---------------------------------------------------------------------- what the images must do
def test_no_contact_gives_no_support_despite_flicker():
    rig = Rig(TactileConfig(gain_flicker_std=0.01))
    for r in rig.read(20):
        assert not r.left.in_contact and not r.right.in_contact


def test_global_brightness_change_is_cancelled():
    rig = Rig()
    left, right = rig.sensor.render(rig.data)
    brighter = [np.clip(f.astype(np.int16) + 25, 0, 255).astype(np.uint8) for f in (left, right)]
    r = rig.proxies.update(*brighter, refresh_reference=False)
    assert not r.left.in_contact and not r.right.in_contact


def test_pressing_harder_raises_fn_and_area_monotonically():
    rig = Rig()
    fn, area = [], []
    for force in (0.5, 1.0, 2.0, 4.0):
        rig.squeeze(force)
        r = rig.read()[0]
        fn.append((r.left.fn_raw, r.right.fn_raw))
        area.append((r.left.support, r.right.support))
    fn, area = np.array(fn), np.array(area)
    assert np.all(np.diff(fn, axis=0) > 0), fn
    assert np.all(np.diff(area, axis=0) > 0), area
    assert np.all(area[0] >= ReflexParams().n_min)


@pytest.fixture(scope="module")
def protocol():
    """Static hold, then liftoff, a downward push and a twist, each with S_y per frame."""
    rig = Rig(mass=0.08)
    rig.squeeze(2.0)
    out = {"static": _sy(rig.read(60))}
    rig.remove_support()
    out["liftoff"] = _sy(rig.read(4))
    body = rig.model.body("cup").id
    rig.data.xfrc_applied[body, 2] = -1.0
    out["push"] = _sy(rig.read(2))
    rig.data.xfrc_applied[body, 2] = 0.0
    rig.read(6)
    rig.data.xfrc_applied[body, 3] = 0.05  # torque about the grasp axis: rotational slip
    out["twist"] = _sy(rig.read(3))
    rig.data.xfrc_applied[body, 3] = 0.0
    return out


def test_static_hold_stays_at_the_noise_floor(protocol):
    static = protocol["static"]
    assert np.all(static > 0)  # flow noise exists: a floor, not a dead channel
    # the median over the support keeps the floor similar on both sides
    p95 = np.percentile(static, 95, axis=0)
    assert 0.5 < p95[0] / p95[1] < 2.0


@pytest.mark.parametrize("event", ["liftoff", "push", "twist"])
def test_events_peak_clearly_above_the_static_floor(protocol, event):
    ceiling = np.percentile(protocol["static"], 99.9)
    assert protocol[event].max() > 2.0 * ceiling, (event, protocol[event].max(), ceiling)


def test_slip_moves_the_object_texture_by_the_slip_distance():
    # a kinematic jump of the cup makes the solver report large transient friction, so the elastic
    # shear is switched off here to see the object-fixed texture alone
    rig = Rig(TactileConfig(gel_shear_compliance_m3_per_n=0.0))
    rig.squeeze(2.0)
    rig.read(2)
    shift_px = 2.0
    free = rig.model.joint("cup_free").qposadr[0]
    sensor = rig.sensor
    # image +y is world -z: slide the cup down by exactly 2 px of gel, loads unchanged
    rig.data.qpos[free + 2] -= shift_px / sensor.px_per_m
    rig.data.qvel[:] = 0
    mujoco.mj_forward(rig.model, rig.data)
    r = rig.proxies.update(*sensor.render(rig.data), refresh_reference=False)
    for s in (r.left, r.right):
        assert s.sy_raw == pytest.approx(shift_px, rel=0.3)


def test_load_decrease_moves_the_centre_of_pressure_up():
    rig = Rig(mass=0.25)
    rig.squeeze(4.0)
    rig.remove_support()
    rig.read(8)
    before = [r.cop_y_mean for r in rig.read(10)]
    body = rig.model.body("cup").id
    for mass in np.linspace(0.25, 0.05, 6):
        rig.model.body_mass[body] = mass
        rig.read()
    after = [r.cop_y_mean for r in rig.read(5)]
    assert None not in before + after
    shift = np.mean(after) - np.mean(before)
    assert shift < 0  # image y is along gravity: less weight, less downward gel shear
    assert abs(shift) > 5 * max(np.std(before), 0.05)


def _hanging(squeeze_n: float, config: TactileConfig | None = None) -> Rig:
    rig = Rig(config, mass=0.1)
    rig.squeeze(squeeze_n)
    rig.remove_support()
    rig.read(12)
    return rig


def _contact_depth(rig: Rig, side: int) -> np.ndarray:
    c = rig.sensor.last_contacts[side]
    return rig.sensor._depth(c, float(c.gap.min()), side)


def _contact_area(rig: Rig, side: int) -> float:
    return float(np.count_nonzero(_contact_depth(rig, side))) * rig.sensor.cell_area_m2


def test_a_light_grip_shears_the_gel_further_per_newton_than_a_firm_one():
    # the same weight on the pads: the gel's tangential compliance falls with the contact's size
    # (Mindlin: (2 - nu) / (8 G a)), so the light grip's gel shows more shear per newton
    light, firm = _hanging(1.5), _hanging(4.0)
    for side in (0, 1):
        per_newton = []
        for rig in (light, firm):
            load = rig.sensor._gel_load[side][1]
            assert abs(load) > 0.1  # half of the 1 N weight, through the gel's play
            per_newton.append(rig.sensor.gel_shear_m[side][1] / load)
            depth = _contact_depth(rig, side)
            _, cx, cy, _ = rig.sensor._moments(depth)
            compliance = rig.sensor._compliances(depth, cx, cy, side)[0]
            assert per_newton[-1] == pytest.approx(compliance, rel=0.15)
        assert per_newton[0] > 1.15 * per_newton[1]


def test_partial_slip_follows_mindlin_deresiewicz_first_loading():
    # delta(q) = 1.5 delta_0 [1 - (1 - q)^(2/3)]: the secant over a step integrates it exactly
    assert partial_slip_factor(0.0, 1e-6) == pytest.approx(1.0, rel=1e-5)
    assert partial_slip_factor(0.0, 1.0) == pytest.approx(1.5)
    steps = np.linspace(0.0, 0.9, 10)
    total = sum(partial_slip_factor(a, b) * (b - a) for a, b in zip(steps[:-1], steps[1:], strict=True))
    assert total == pytest.approx(1.5 * (1.0 - 0.1 ** (2.0 / 3.0)), rel=1e-9)
    assert partial_slip_factor(0.9, 0.95) > 2.0   # the slip annulus grows fastest near the limit
    assert partial_slip_factor(0.6, 0.3) == 1.0   # unloading is elastic


def _gel_shear_and_friction_use(squeeze_n: float, partial_slip: bool) -> tuple[float, tuple[float, float]]:
    rig = _hanging(squeeze_n, TactileConfig(partial_slip=partial_slip))
    return abs(rig.sensor.gel_shear_m[0][1]) + abs(rig.sensor.gel_shear_m[1][1]), rig.sensor.friction_use


def test_a_weight_near_the_friction_limit_shears_the_gel_further_than_a_stuck_contact():
    # the same 1 N weight on a grip that holds it with little margin (0.8 * 2 * 0.75 N = 1.2 N of
    # friction): the gel slips from its contact edge inwards and shows more shear per newton than
    # the stuck compliance; a firm grip's contact stays far from its limit and does not
    # (friction use: 0.5 N per pad / (0.8 F_n), tracked whether or not partial slip is modelled)
    light, light_stuck = (_gel_shear_and_friction_use(0.75, slip) for slip in (True, False))
    firm, firm_stuck = (_gel_shear_and_friction_use(4.0, slip) for slip in (True, False))
    for _, use in (light, light_stuck):
        assert all(0.7 < u < 1.0 for u in use)
    for _, use in (firm, firm_stuck):
        assert all(0.1 < u < 0.25 for u in use)
    assert light[0] > 1.25 * light_stuck[0]
    assert firm[0] == pytest.approx(firm_stuck[0], rel=0.05)


def test_the_gel_twists_as_mindlin_says_and_a_larger_contact_twists_less():
    # torsion of a circular contact on an elastic half-space: 3 / (16 G a^3); a disk of cells
    sensor = TactileSensorModel(build_test_scene()[0], TactileConfig())
    g = sensor.params.gel_shear_compliance_m3_per_n / sensor.params.max_indent_m   # 1 / G
    cx, cy = float(sensor.gpx.mean()), float(sensor.gpy.mean())
    twists = []
    for radius_m in (0.003, 0.005):
        r_px = radius_m * sensor.px_per_m
        disk = (np.hypot(sensor.gpx - cx, sensor.gpy - cy) <= r_px).astype(np.float32)
        area = np.count_nonzero(disk) * sensor.cell_area_m2
        _, twist, _ = sensor._compliances(disk, cx, cy, 0)
        a = math.sqrt(area / math.pi)
        assert twist == pytest.approx(3.0 * g / (16.0 * a**3), rel=1e-9)  # the half-space bound applies
        twists.append(twist)
    assert twists[0] > 4.0 * twists[1]  # ~ a^-3: (5/3)^3 = 4.6


def test_tightening_at_a_constant_load_leaves_the_gel_shear():
    # Mindlin-Deresiewicz: contact area that joins after the load came on carries none of it
    rig = _hanging(1.5)
    before = rig.sensor.gel_shear_m
    area = _contact_area(rig, 0)
    rig.data.ctrl[:] = 4.0
    rig.read(12)
    assert _contact_area(rig, 0) > 1.3 * area
    for side in (0, 1):
        assert rig.sensor.gel_shear_m[side][1] == pytest.approx(before[side][1], rel=0.1)


def test_off_centre_grasp_asymmetry_with_area_invariant_shear_noise():
    # The crowned gel rolls its contact towards the tilt instead of lifting off on one side, so a
    # misaligned pad costs less than on a flat gel (8 deg: about 1.7x; docs/tactile.md)
    rig = Rig(right_pad_pitch_deg=8.0)
    rig.squeeze(2.0)
    readings = rig.read(40)
    fn = np.array([[r.left.fn_raw, r.right.fn_raw] for r in readings]).mean(0)
    area = np.array([[r.left.support, r.right.support] for r in readings]).mean(0)
    assert fn[0] / fn[1] > 1.5 and area[0] / area[1] > 1.5
    p95 = np.percentile(_sy(readings), 95, axis=0)
    assert 0.5 < p95[0] / p95[1] < 2.0


def test_non_finite_contact_state_renders_no_contact():
    rig = Rig()
    rig.squeeze(2.0)
    probe = rig.sensor.probe
    real_read = probe.read

    def broken(data):
        left, right = real_read(data)
        return PadContact(math.nan, left.ft, left.tz, left.gap, left.surf), right

    probe.read = broken
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        left, _ = rig.sensor.render(rig.data)
    assert any(WARN_NONFINITE in str(w.message) for w in caught)
    r = rig.proxies.update(left, left, refresh_reference=False)
    assert not r.left.in_contact


def test_symmetric_3x3_solve_matches_numpy():
    from tactilereflex_gym.sim.tactile import _solve_sym3

    rng = np.random.default_rng(0)
    for _ in range(50):
        m = rng.standard_normal((3, 3)) * rng.uniform(1, 500)
        a = m @ m.T + 1e-3 * np.eye(3)
        b = rng.standard_normal((3, 2))
        got = _solve_sym3(a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2], b)
        assert np.allclose(got, np.linalg.solve(a, b), rtol=1e-6, atol=1e-12)


def test_texture_on_a_cylinder_follows_its_arc_length():
    # a cup turning about its own axis carries its texture by the arc length it turns, however far
    # (a flat projection would fold the texture back past a quarter turn)
    from tactilereflex_gym.sim.tactile_testscene import squeeze

    model, data = build_test_scene()
    squeeze(model, data, 2.0, 0.3)
    sensor = TactileSensorModel(model, TactileConfig(width=160, height=120))
    probe = sensor.probe
    radius = float(model.geom("cup_wall").size[0])
    circ = max(1, round(2 * np.pi * radius / probe.period)) * probe.period  # stretched to whole periods
    adr = model.jnt_qposadr[model.joint("cup_free").id]
    q0 = data.qpos[adr + 3:adr + 7].copy()

    def centre_coords(angle: float) -> np.ndarray:
        turn = np.empty(4)
        mujoco.mju_axisAngle2Quat(turn, np.array([0.0, 0.0, 1.0]), angle)
        mujoco.mju_mulQuat(data.qpos[adr + 3:adr + 7], q0, turn)
        mujoco.mj_forward(model, data)
        surf = probe.read(data)[0].surf
        return surf[surf.shape[0] // 2, surf.shape[1] // 2]

    start = centre_coords(0.0)
    assert np.all(np.isfinite(start))
    for angle in (0.3, 1.2, 2.5):
        moved = centre_coords(angle) - start
        # the texture slides by -angle of arc (the surface point under the ray came from behind)
        assert abs(abs(moved[0]) - angle / (2 * np.pi) * circ) < 1e-4 * circ, angle
        assert abs(moved[1]) < 1e-9
