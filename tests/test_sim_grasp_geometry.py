"""Trial-to-trial grasp geometry and camera exposure: seeded draws, and the asymmetry they cause."""

import math

import mujoco
import numpy as np
import pytest

from tactilereflex_gym.reflex.params import ReflexParams
from tactilereflex_gym.reflex.proxies import TactileProxies
from tactilereflex_gym.sim import grasp_geometry as G
from tactilereflex_gym.sim import scene
from tactilereflex_gym.sim.cup import HARD_CUP, SOFT_CUP
from tactilereflex_gym.sim.grasp_geometry import GraspGeometry
from tactilereflex_gym.sim.protocol import CALIB_PUSH_N, ForceEvent, Protocol
from tactilereflex_gym.sim.tactile import TactileConfig, TactileSensorModel
from tactilereflex_gym.sim.world import SLIP_SPEED, SimWorld, grasped_hold


def test_draws_are_seeded_and_inside_the_stated_tolerances():
    a = [GraspGeometry.draw(SOFT_CUP, np.random.default_rng(s)) for s in range(200)]
    b = [GraspGeometry.draw(SOFT_CUP, np.random.default_rng(s)) for s in range(200)]
    assert a == b
    off = np.array([g.offset_m for g in a])
    tilt = np.degrees(np.array([g.wall_tilt_rad for g in a]))
    assert np.abs(off[:, :2]).max() <= G.PLACEMENT_LATERAL_M and np.abs(off[:, 2]).max() <= G.PLACEMENT_HEIGHT_M
    # every trial differs, and the wall leans by the draft on average
    assert len({g.offset_m for g in a}) == 200
    assert tilt.mean() == pytest.approx(SOFT_CUP.wall_draft_deg, abs=0.3)
    roll = math.degrees(G.GRIPPER_ROLL_RAD)
    spread = math.sqrt(2 * SOFT_CUP.wall_waviness_deg**2 + 4 * roll**2 / 3)
    assert np.std(tilt[:, 0] - tilt[:, 1]) == pytest.approx(spread, rel=0.2)
    # the rigid measuring cup is truer than the fluted disposable one
    hard = np.degrees([GraspGeometry.draw(HARD_CUP, np.random.default_rng(s)).wall_tilt_rad for s in range(200)])
    assert np.std(hard[:, 0] - hard[:, 1]) < np.std(tilt[:, 0] - tilt[:, 1])


def test_bad_geometry_is_refused_with_the_reason():
    with pytest.raises(ValueError, match="offset_m"):
        GraspGeometry((0.0, 0.05, 0.0))
    with pytest.raises(ValueError, match="wall_tilt_rad"):
        GraspGeometry(wall_tilt_rad=(math.nan, 0.0))


@pytest.mark.slow
@pytest.mark.parametrize("cup", ["soft", "hard"])
def test_reset_places_the_cup_and_turns_the_walls(cup):
    w = SimWorld(cup, 45.0)
    cup0 = w.data.xpos[w.model.body("cup").id].copy()
    geo = GraspGeometry((0.001, -0.0015, 0.002), (math.radians(8.0), math.radians(2.0)))
    w.reset(geometry=geo)
    assert w.data.xpos[w.model.body("cup").id] - cup0 == pytest.approx(np.array(geo.offset_m), abs=1e-9)
    # each wall patch's axis leans outward (away from the cup axis) by its own slope
    for g, sgn, tilt in zip(w._image_geoms, (1.0, -1.0), geo.wall_tilt_rad, strict=True):
        axis = w.data.geom_xmat[g].reshape(3, 3)[:, 2]
        assert math.degrees(math.atan2(sgn * axis[1], axis[2])) == pytest.approx(math.degrees(tilt), abs=1e-6)
    # the cup stands on its moved support and stays there; the collision walls stay upright
    for g in w._patch_geoms:
        assert w.data.geom_xmat[g].reshape(3, 3)[:, 2] == pytest.approx([0.0, 0.0, 1.0], abs=1e-9)
    w.step(0.5)
    assert w.data.xpos[w.model.body("cup").id] - cup0 == pytest.approx(np.array(geo.offset_m), abs=3e-4)
    # the state round-trips (pickling mid-episode keeps the trial's geometry)
    st = w.get_state()
    w2 = SimWorld(cup, 45.0)
    w2.set_state(st)
    assert w2.geometry == geo
    assert w2.model.geom_quat[w2._image_geoms] == pytest.approx(w.model.geom_quat[w._image_geoms])


def _held_proxies(geometry: GraspGeometry, config: TactileConfig, seed: int = 0):
    """Mean (left, right) raw F_n and contact support of a 2.5 N soft-cup hold without support."""
    w = grasped_hold("soft", 45.0, effort=2500, settle_s=0.8, geometry=geometry)
    sensor = TactileSensorModel(w.model, config)
    sensor.reset(np.random.default_rng(seed))
    empty = mujoco.MjData(w.model)  # the open gripper at home: the no-contact reference
    mujoco.mj_forward(w.model, empty)
    proxies = TactileProxies(ReflexParams())
    proxies.set_reference(*sensor.render(empty))
    fn, area = [], []
    for _ in range(8):
        w.step(1 / 12)
        r = proxies.update(*sensor.render(w.data), refresh_reference=False)
        fn.append((r.left.fn_raw, r.right.fn_raw))
        area.append((r.left.support, r.right.support))
    assert (w.last["pad_normal_force"] > 2.0).all() and not w.last["dropped"]
    return np.mean(fn, axis=0), np.mean(area, axis=0), w.last["pad_normal_force"]


@pytest.mark.slow
def test_a_steeper_wall_under_one_pad_shrinks_its_imaged_contact():
    """Equal forces on both pads (the cup is in equilibrium), unequal images: the pad whose wall
    leans more meets it higher on the gel's crown, over less of the gel."""
    cfg = TactileConfig(width=160, height=120, exposure_spread=0.0)
    even_fn, even_area, even_force = _held_proxies(GraspGeometry((0, 0, 0), (math.radians(4.0),) * 2), cfg)
    fn, area, force = _held_proxies(GraspGeometry((0, 0, 0), (math.radians(1.0), math.radians(10.0))), cfg)
    assert force[0] == pytest.approx(force[1], rel=0.02)
    assert even_fn[0] == pytest.approx(even_fn[1], rel=0.1)
    assert area[0] > 1.3 * area[1] and fn[0] > 1.3 * fn[1]


def test_each_camera_draws_its_own_exposure_per_episode():
    model = scene.build_model("soft")
    sensor = TactileSensorModel(model, TactileConfig(width=64, height=48))
    draws = []
    for seed in range(20):
        sensor.reset(np.random.default_rng(seed))
        draws.append(sensor.exposure)
    draws = np.array(draws)
    r = TactileConfig().exposure_spread
    assert np.all(np.abs(draws - 1.0) <= r) and np.std(draws[:, 0] - draws[:, 1]) > r / 3
    sensor.reset(np.random.default_rng(3))
    assert sensor.exposure == tuple(draws[3])
    off = TactileSensorModel(model, TactileConfig(width=64, height=48, exposure_spread=0.0))
    off.reset(np.random.default_rng(3))
    assert off.exposure == (1.0, 1.0)


@pytest.mark.slow
def test_the_protocols_pushes_span_the_grips_slip_limit():
    """The Phase 1 push range runs from a touch the soft hold resists to a shove that slips the cup
    in the grip, as the paper's pushes did (they were there to produce slip events). A push along
    the approach axis at the rim twists the cup about the closing axis, which the short contact
    resists least; straight down, 2.5 N stays inside the 2 mu F = 4 N friction of the hold."""
    direction = (1.0, 0.0, 0.0)
    peaks = []
    for magnitude in CALIB_PUSH_N:
        w = grasped_hold("soft", 45.0, effort=2500)
        t0 = w.time
        force = tuple(magnitude * d for d in direction)
        w.external_force = Protocol([ForceEvent(t0, t0 + 0.8, force, (0.0, 0.0, w.spec.height), "push", hand=True)])
        peaks.append(max(w.step(1 / 12)["slip_speed"] for _ in range(12)))
        assert not w.last["dropped"]
    assert peaks[0] < SLIP_SPEED < peaks[1]
