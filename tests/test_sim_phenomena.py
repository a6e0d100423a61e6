"""The paper's phenomena emerge from the physics (privileged state; no scripted motion)."""

import mujoco
import numpy as np
import pytest

from tactilereflex_gym.reflex.params import ReflexParams
from tactilereflex_gym.reflex.proxies import TactileProxies
from tactilereflex_gym.sim import scene
from tactilereflex_gym.sim import world as W
from tactilereflex_gym.sim.cup import SOFT_CUP
from tactilereflex_gym.sim.protocol import ForceEvent, Protocol
from tactilereflex_gym.sim.tactile import TactileConfig, TactileSensorModel
from tactilereflex_gym.sim.world import SimWorld, grasped_hold

pytestmark = pytest.mark.slow  # the physical phenomena, each a MuJoCo episode


def _close(w: SimWorld, effort: float, max_s: float = 1.5) -> None:
    """Close 2 mm per 1/12 s at ``effort`` until both pads touch, then hold the measured stroke."""
    t = 0.0
    while t < max_s:
        s = w.last
        if (s["pad_normal_force"] > 0.3).all():
            break
        w.set_gripper(max(w.gripper_state()[0] - 0.002, 0.0), effort)
        w.step(1 / 12)
        t += 1 / 12
    w.set_gripper(w.gripper_state()[0], effort)
    w.step(0.3)


def test_1_static_hold_at_e_init_no_slip():
    w = grasped_hold("soft", 45.0, effort=1200)
    speeds, drift = [], []
    for _ in range(24):
        s = w.step(1 / 12)
        speeds.append(s["slip_speed"])
        drift.append(s["drift_angle_deg"])
    assert max(speeds) < W.SLIP_SPEED
    assert max(drift) < 1.0 and not s["dropped"]


def test_2_liftoff_transfers_weight_to_pads():
    w = SimWorld("soft", 45.0)
    _close(w, 1200)
    before = w.last["pad_tangential_force"].sum()
    w.remove_support()
    w.step(1.5)
    after = w.last["pad_tangential_force"].sum()
    weight = (0.004 + 0.045) * 9.81
    assert before < 0.3 * weight
    assert after == pytest.approx(weight, rel=0.2)


def test_3_low_effort_slips_more_effort_holds():
    low = SimWorld("soft", 90.0)
    _close(low, 300)
    low.remove_support()
    slipped = False
    for _ in range(18):
        s = low.step(1 / 12)
        slipped |= s["slip"] or s["dropped"]
    assert slipped
    ok = SimWorld("soft", 90.0)
    _close(ok, 1200)
    ok.remove_support()
    ok.step(0.5)
    for _ in range(12):
        s = ok.step(1 / 12)
        assert not s["slip"] and not s["dropped"]


def _oversqueeze(cup: str) -> dict:
    w = grasped_hold(cup, 45.0, effort=1200)
    base = w.stroke_cmd
    w.set_gripper(base - 0.004, 5000)
    w.step(12.0)
    w.set_gripper(0.07, 1200)  # open: what stays is permanent
    return w.step(0.5)


def test_4_sustained_oversqueeze_deforms_soft_not_hard():
    soft = _oversqueeze("soft")
    hard = _oversqueeze("hard")
    assert soft["deformed"] and soft["permanent_set_mm"] >= 1.0
    assert hard["permanent_set_mm"] == 0.0 and not hard["deformed"]


def test_4b_brief_peak_leaves_no_irreversible_set():
    w = grasped_hold("soft", 45.0, effort=1200)
    base = w.stroke_cmd
    w.set_gripper(base - 0.003, 5000)
    s = w.step(1.0)
    assert s["permanent_set_mm"] < 0.5 and not s["deformed"]


def _squeeze_to_rest(closure_m: float) -> tuple[float, float, float, float]:
    """Hold at e_init, then e_max with the stroke ``closure_m`` further in until the wall stops
    creeping: (pad force at the hold, final pad force, set 4 s before the end, final set in m)."""
    w = grasped_hold("soft", 45.0, effort=1200)
    f_hold = float(w.last["pad_normal_force"].mean())
    w.set_gripper(w.stroke_cmd - closure_m, 5000)
    w.step(20.0)  # ~6 creep time constants (creep_damping / wall stiffness in series with the servo)
    before = w.permanent_set_mm() / 1000
    s = w.step(4.0)
    return f_hold, float(s["pad_normal_force"].mean()), before, w.permanent_set_mm() / 1000


def test_4c_a_sustained_over_squeeze_dents_the_wall_only_as_far_as_the_stroke_closes():
    # why Phase 2's configs A and C sit on the deformation threshold (docs/simulator.md,
    # Limitations): at e_max the stroke, not the effort, ends the crush. The wall creeps until the
    # pad force is back at its yield force, so the set stops short of the closure per side less
    # the wall's elastic share
    spec = SOFT_CUP
    sets = []
    for closure in (0.004, 0.006):
        f_hold, f_end, before, final = _squeeze_to_rest(closure)
        assert f_end == pytest.approx(spec.yield_force, rel=0.05)
        assert final - before < 0.02 * final  # at rest
        assert final < closure / 2 - (spec.yield_force - f_hold) / spec.wall_stiffness
        sets.append(final)
    assert sets[1] > sets[0] + 0.0005  # 1 mm more per side, about 1 mm more set


def test_6_press_release_shifts_load_on_pads():
    w = grasped_hold("soft", 45.0, effort=2000)
    sensor = TactileSensorModel(w.model, TactileConfig(width=160, height=120))
    sensor.reset(np.random.default_rng(0))
    empty = mujoco.MjData(w.model)
    mujoco.mj_forward(w.model, empty)
    proxies = TactileProxies(ReflexParams())
    proxies.set_reference(*sensor.render(empty))

    def hold(duration: float) -> tuple[dict, float]:
        cops = []
        for _ in range(round(duration * 12)):
            s = w.step(1 / 12)
            cops.append(proxies.update(*sensor.render(w.data), refresh_reference=False).cop_y_mean)
        return s, float(np.mean(cops[-3:]))

    rest, rest_cop = hold(0.5)
    t0 = w.time
    w.external_force = Protocol([ForceEvent(t0, t0 + 0.8, (0.0, 0.0, -0.6), (0.0, 0.0, 0.055), "press")])
    pressed, pressed_cop = hold(0.6)
    released, released_cop = hold(0.8)
    assert pressed["pad_tangential_force"].sum() > rest["pad_tangential_force"].sum() + 0.4
    assert released["pad_tangential_force"].sum() < pressed["pad_tangential_force"].sum() - 0.4
    # The added load shears the gel: the imaged centre of pressure moves along gravity (image +y)
    # and comes back on release. MuJoCo contacts have no tangential compliance, so this is the
    # tactile model's shear response to the physical tangential force, not a contact-point move.
    assert pressed_cop > rest_cop + 0.5
    assert released_cop < pressed_cop - 0.5


def test_7_off_centre_grasp_gives_unequal_contact():
    def first_contacts(offset):
        w = SimWorld("soft", 45.0, grasp_offset=(0.0, offset, 0.0))
        for _ in range(20):
            w.set_gripper(max(w.gripper_state()[0] - 0.002, 0.0), 1200)
            s = w.step(1 / 12)
            if (s["pad_normal_force"] > 0.05).any():
                return s["pad_normal_force"]
        raise AssertionError("no contact")

    centred = first_contacts(0.0)
    off = first_contacts(0.008)
    assert min(centred) > 0.5 * max(centred)
    assert min(off) < 0.2 * max(off)


def _pour(volume_ml: float, effort: float, extra_closure: float) -> dict:
    """Replay the shipped demonstration; grasp like the reflex (close, hold the measured stroke),
    then keep (effort, stroke - extra_closure) frozen for the rest of the pour."""
    from tactilereflex_gym.envs.pour_env import PourEnv

    env = PourEnv(volume_ml=volume_ml, tactile=None, randomize=False)
    env.reset(seed=0)
    demo = env.demo_trajectory()
    stroke, holding, info, peak_drift = 0.07, False, env.world.last, 0.0
    for k in range(demo["t"].size):
        if demo["grasp"][k] and not holding:
            if (info["pad_normal_force"] > 0.3).all():
                holding = True
                stroke = env.gripper_state()[0] - extra_closure
            else:
                stroke = max(env.gripper_state()[0] - 0.002, 0.0)
        e = effort if holding else 1200.0
        _, _, term, _, info = env.step(np.concatenate([demo["q"][k], [stroke, e]]).astype(np.float32))
        peak_drift = max(peak_drift, info["drift_angle_deg"])
        assert not term
    info["peak_drift"] = peak_drift
    return info


@pytest.mark.parametrize("volume", [45.0, 90.0])
def test_5_tilting_drifts_at_frozen_e_init_and_holds_with_more_effort(volume):
    frozen = _pour(volume, 1200.0, 0.0)
    firm = _pour(volume, 5000.0, 0.003)
    # Frozen effort: still held, but the cup pivots in the grip and no water reaches the target.
    assert not frozen["dropped"] and frozen["peak_drift"] > 30.0
    assert frozen["water_poured_ml"] < 1.0 and not frozen["is_success"]
    # More effort with a few mm of closure: aligned, water poured, cup intact.
    assert firm["peak_drift"] < 20.0
    assert firm["water_poured_ml"] > 0.3 * volume and firm["is_success"]


def test_the_demonstration_closes_on_the_cup_it_is_replayed_on():
    """The shipped demonstration was made for the soft cup; replayed on the narrower hard cup its
    grasp closes the same 2 mm inside that cup's wall, so the replay (and the reflex, which never
    closes further than the policy asks) reaches both walls."""
    from tactilereflex_gym.envs.pour_env import PourEnv

    strokes = {}
    for cup in ("soft", "hard"):
        env = PourEnv(cup=cup, volume_ml=45.0, tactile=None, randomize=False)
        env.reset(seed=0)
        demo = env.demo_trajectory()
        outer = 2 * (env.world.spec.radius + scene.WALL_THICK)
        strokes[cup] = float(demo["stroke"][demo["grasp"]].min())
        assert strokes[cup] == pytest.approx(outer - 0.002, abs=1e-9)
        for k in np.flatnonzero(demo["grasp"])[:24]:
            _, _, term, _, info = env.step(env.demo_action(int(k)))
            assert not term
        assert (info["pad_normal_force"] > 0.3).all(), f"{cup}: {info['pad_normal_force']}"
    assert strokes["hard"] < strokes["soft"]
