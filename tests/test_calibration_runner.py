"""Phase 1 runner: recorder, simulated protocol driver, calibrate_and_write and the CLI (issue 4).

A small protocol env on the tactile test scene stands in for CalibrationProtocol-v0, so these
tests exercise the runner end to end without the full Piper scene.
"""

from __future__ import annotations

import sys
import types
import warnings

import gymnasium
import mujoco
import numpy as np
import pytest

from tactilereflex_gym.cli import main as cli_main
from tactilereflex_gym.experiments import phase1_calibration as ph1
from tactilereflex_gym.reflex import ReflexParams
from tactilereflex_gym.reflex.calibration import CalibrationRecording
from tactilereflex_gym.reflex.proxies import RESOLUTION_NOTE, WARN_RESOLUTION, TactileProxies
from tactilereflex_gym.sim.tactile import TactileConfig, TactileSensorModel
from tactilereflex_gym.sim.tactile_testscene import build_test_scene

pytestmark = pytest.mark.slow  # the Phase 1 protocol in MuJoCo

HZ = 12.0
SLIP_SPEED = 0.001  # m/s, the sim envs' slip label


class StubProtocolEnv(gymnasium.Env):
    """Closing, static hold, liftoff, push, press-release on the test scene, labelled like the env."""

    metadata = {"render_modes": []}
    control_hz = HZ

    def __init__(self, cup="soft", static_hold_s=10.0, tactile=None, press_n=2.0, volume_ml=0.0):
        self.static_hold_s = static_hold_s
        self.press_n = press_n
        self.model, self.data = build_test_scene(mass=0.05 if cup == "soft" else 0.1)
        self.sensor = TactileSensorModel(self.model, tactile or TactileConfig(width=320, height=240))
        self.action_space = gymnasium.spaces.Box(-1, 1, (8,), np.float32)
        self.observation_space = gymnasium.spaces.Box(0, 255, (1,), np.uint8)
        self._support = self.model.geom("support").id
        self._cup = self.model.body("cup").id
        s = static_hold_s
        # each disturbance is followed by a "settle" phase (the gel relaxes): not static, not slip;
        # the press lasts long enough (~4 s) for the slow CoP reference (alpha_bg) to follow it
        plan = [("none", 0.5), ("static", s), ("liftoff", 0.5), ("settle", 0.7), ("static", 1.0),
                ("push", 0.3), ("settle", 0.7), ("static", 1.0), ("press", 4.0), ("release", 0.5),
                ("settle", 0.7), ("static", 1.0)]
        self._timeline, t = [], 0.0
        for event, duration in plan:
            self._timeline.append((t, t + duration, event))
            t += duration

    def timeline(self):
        return list(self._timeline)

    def tactile_frames(self):
        return self._frames

    def gripper_state(self):
        return 0.05, 0.0

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        self.model.geom_contype[self._support] = 1
        self.model.geom_conaffinity[self._support] = 1
        mujoco.mj_forward(self.model, self.data)
        self.sensor.reset(self.np_random)
        self._frames = self.sensor.render(self.data)
        self.t = 0.0
        return np.zeros(1, np.uint8), {}

    def _event(self):
        for a, b, e in self._timeline:
            if a <= self.t < b:
                return e
        return "done"

    def _since(self, event):
        starts = [a for a, b, e in self._timeline if e == event and a <= self.t < b]
        return self.t - starts[0] if starts else np.inf

    def step(self, action):
        event = self._event()
        d = self.data
        d.ctrl[:] = 3.0
        d.xfrc_applied[self._cup] = 0.0
        if event == "liftoff":
            self.model.geom_contype[self._support] = 0
            self.model.geom_conaffinity[self._support] = 0
        elif event == "push":
            d.xfrc_applied[self._cup, 2] = -1.5
        elif event == "press":
            d.xfrc_applied[self._cup, 2] = -self.press_n
        z0 = d.xpos[self._cup, 2]
        for _ in range(int(round(1 / HZ / self.model.opt.timestep))):
            mujoco.mj_step(self.model, d)
        self.t += 1 / HZ
        speed = abs(d.xpos[self._cup, 2] - z0) * HZ
        self._frames = self.sensor.render(d)
        # like the paper's operator labels: the onset of a liftoff or push is a slip event, and so
        # is any frame where the cup really moves against the pads
        onset = event in ("liftoff", "push") and self._since(event) < 3 / HZ
        info = {"event": event, "slip_true": bool(onset or speed > SLIP_SPEED), "dropped": False}
        return np.zeros(1, np.uint8), 0.0, self._event() == "done", False, info


@pytest.fixture(scope="module")
def recorded():
    env = StubProtocolEnv()
    rec = ph1.ProtocolRecorder(ReflexParams())
    stats = ph1.drive_sim_protocol(env, rec, seeds=[0], progress=False)
    recording = rec.recording()
    rec.close()
    return recording, stats, rec.params


def test_recorder_refuses_frames_before_the_noise_floor():
    rec = ph1.ProtocolRecorder()
    frame = np.zeros((120, 160), np.uint8)
    with pytest.raises(RuntimeError, match="start"):
        rec.add(frame, frame, "static", False)
    with pytest.raises(ValueError, match="no-contact frame"):
        rec.start()
    assert "no-contact" in ph1.ERR_NO_NOISE and "start()" in ph1.ERR_NOT_STARTED


def test_driver_records_labelled_frames_and_a_noise_floor(recorded):
    recording, stats, params = recorded
    assert isinstance(recording, CalibrationRecording)
    assert len(recording) == stats.frames
    assert stats.noise_frames >= ph1.MIN_NOISE_FRAMES
    labels = set(recording.event)
    assert {"closing", "static", "liftoff", "push", "press", "release"} <= labels
    assert params.tau > 0 and params.n_min >= params.morph_kernel**2
    assert recording.tau == params.tau and recording.n_min == params.n_min
    assert recording.slip_true.any() and not recording.slip_true[recording.event == "closing"].all()


def test_calibrate_and_write_produces_loadable_params_and_paper_comparison(recorded, tmp_path):
    recording, _, params = recorded
    result, paths = ph1.calibrate_and_write(recording, tmp_path, cup="soft", base=params, meta={"cup": "soft"})
    for key in ("params", "text", "markdown", "png", "comparison", "comparison_png", "recording", "protocol"):
        assert paths[key].is_file(), key
    loaded = ReflexParams.load(paths["params"])
    for name in ("theta_s", "theta_q", "theta_c", "f_lim", "f_stop", "tau", "n_min"):
        assert getattr(loaded, name) == pytest.approx(getattr(result.params, name))
    # the slip threshold sits between the static noise ceiling and the weakest slip
    static_sy = result.samples["static_sy"]
    assert np.percentile(static_sy, 99.9) <= loaded.theta_s <= min(result.samples["slip_peaks"])
    text = paths["comparison"].read_text()
    assert "tab:thresholds" in text and "tab:sy_separation" in text
    assert "| theta_s |" in text and "0.112" in text  # paper's soft noise P95 next to ours
    assert "held-out" in paths["markdown"].read_text()
    assert result.heldout.n_events + result.insample.n_events > 0
    # the pixel thresholds say which frame size they hold for, and the recording keeps it
    h, w = recording.frame_shape
    assert loaded.notes[RESOLUTION_NOTE] == [w, h]
    assert CalibrationRecording.load(paths["recording"]).frame_shape == (h, w)


def test_params_calibrated_at_another_resolution_warn(recorded):
    _, _, params = recorded
    frame = np.full((60, 80), 120, np.uint8)
    px = TactileProxies(params.replace(notes={RESOLUTION_NOTE: [160, 120]}, parallel_sensors=False))
    with pytest.warns(UserWarning) as caught:
        px.set_reference(frame, frame)
    assert str(caught[0].message) == WARN_RESOLUTION.format(w=80, h=60, cw=160, ch=120)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        px.set_reference(frame, frame)  # once per parameter set, not every episode
        TactileProxies(params.replace(notes={RESOLUTION_NOTE: [80, 60]})).set_reference(frame, frame)


def test_separation_rows_group_slips_by_source(recorded):
    recording, _, _ = recorded
    rows = ph1.separation_by_source(recording)
    assert rows and all(r.weakest <= r.strongest and r.n_events >= 1 for r in rows)
    assert sum(r.n_events for r in rows) == len(ph1.slip_events(recording))


def test_cli_runs_the_sim_protocol(tmp_path, monkeypatch):
    env_id = "TactileReflexTest/StubProtocol-v0"
    if env_id not in gymnasium.registry:
        gymnasium.register(env_id, entry_point=StubProtocolEnv)
    monkeypatch.setattr(ph1, "ENV_ID", env_id)
    out = tmp_path / "calib"
    rc = cli_main(["calibrate", "--cup", "hard", "--out", str(out), "--episodes", "2", "--static-hold-s", "5",
                   "--resolution", "320x240", "--no-progress"])
    assert rc == 0
    params = ReflexParams.load(out / "params.json")
    assert params.notes["cup"] == "hard"
    assert "hard cup" in (out / "comparison.md").read_text()


def test_cli_rejects_a_bad_resolution(capsys):
    with pytest.raises(SystemExit):
        cli_main(["calibrate", "--out", "x", "--resolution", "640by480"])
    assert "640x480" in capsys.readouterr().err


def test_cli_real_delegates_to_the_hardware_module(monkeypatch, tmp_path):
    seen = {}
    fake = types.ModuleType("tactilereflex_gym.apps.real_calibration")

    def run_real_calibration(robot, protocol, out, **kwargs):
        seen.update(robot=robot, protocol=protocol, out=out, **kwargs)
        return 0

    fake.run_real_calibration = run_real_calibration
    fake.protocol_from_args = lambda args: ("protocol", args.episodes)
    fake.add_real_calibration_args = lambda parser: parser.add_argument("--base-params", default=None)
    monkeypatch.setitem(sys.modules, "tactilereflex_gym.apps.real_calibration", fake)
    rc = cli_main(["calibrate", "--real", "--cup", "soft", "--out", str(tmp_path), "--can-channel", "can1",
                   "--cameras", "2", "3", "--episodes", "4"])
    assert rc == 0 and seen["robot"].can_channel == "can1" and seen["robot"].cameras == ("2", "3")
    assert seen["protocol"] == ("protocol", 4) and seen["cup"] == "soft" and not seen["dry_run"]


def test_theta_c_fallback_is_flagged_not_silent(recorded, tmp_path):
    recording, _, params = recorded
    # "release" labels on quiet static frames: their dips are CoP noise, so theta_c cannot be placed
    event = np.where(recording.event == "release", "settle", recording.event)
    quiet = np.flatnonzero(event == "static")[40:52]
    event[quiet] = "release"
    broken = CalibrationRecording(recording.fn_raw, recording.sy_raw, recording.support, recording.cop_y_mean,
                                  event, recording.slip_true, recording.tau, recording.n_min,
                                  recording.flow_backend, episode=recording.episode)
    with pytest.raises(ValueError, match="overlap"):
        ph1.calibrate_and_write(broken, tmp_path / "strict", cup="soft", base=params, allow_theta_c_fallback=False)
    with pytest.warns(UserWarning, match="kept the base theta_c"):
        result, paths = ph1.calibrate_and_write(broken, tmp_path / "lenient", cup="soft", base=params)
    assert result.params.theta_c == params.theta_c
    assert not result.derivations["theta_c"].derived
    assert "theta_c_fallback" in ReflexParams.load(paths["params"]).notes
    assert "theta_c rule could not be applied" in paths["comparison"].read_text()


def test_theta_c_fallback_is_chosen_by_the_exception_type(recorded, tmp_path, monkeypatch):
    from tactilereflex_gym.reflex.calibration import ERR_COP_OVERLAP, CopOverlapError

    recording, _, params = recorded
    real = ph1.calibrate_thresholds

    def failing_once(exc):
        calls = []

        def fake(rec, **kwargs):
            calls.append(rec)
            if len(calls) == 1:
                raise exc
            return real(rec, **kwargs)
        return fake, calls

    # the core's type, whatever its wording: theta_c falls back, the rest is calibrated
    fake, calls = failing_once(CopOverlapError("release dips within the static CoP noise (reworded)"))
    monkeypatch.setattr(ph1, "calibrate_thresholds", fake)
    with pytest.warns(UserWarning, match="kept the base theta_c"):
        result, _ = ph1.calibrate_and_write(recording, tmp_path / "typed", cup="soft", base=params)
    assert len(calls) == 2 and "reworded" in result.params.notes["theta_c_fallback"]
    # another error that merely reads like the overlap message is not a theta_c problem
    fake, calls = failing_once(ValueError(ERR_COP_OVERLAP.format(noise=-0.1, weakest=-0.05)))
    monkeypatch.setattr(ph1, "calibrate_thresholds", fake)
    with pytest.raises(ValueError, match="overlap") as err:
        ph1.calibrate_and_write(recording, tmp_path / "plain", cup="soft", base=params)
    assert type(err.value) is ValueError and len(calls) == 1


def test_scripted_grasp_approaches_fast_closes_slowly_then_holds():
    class World:
        class spec:  # noqa: N801 - mimics SimWorld.spec
            radius = 0.028

    class FakeEnv:
        world = World()
        stroke = 0.07

        @property
        def unwrapped(self):
            return self

        def gripper_state(self):
            return self.stroke, 0.0

        def home_arm_action(self):
            return np.zeros(6, np.float32)

    env, grasp = FakeEnv(), ph1.ScriptedGrasp(effort=2500.0)
    a = grasp(env, None)
    assert a.shape == (8,) and a[7] == 2500.0
    assert a[6] == pytest.approx(0.07 - grasp.approach_step)        # far from the cup: fast
    env.stroke = 0.057
    assert grasp(env, None)[6] == pytest.approx(0.057 - grasp.close_step)  # near: slow steps
    dual = types.SimpleNamespace(dual_contact=True)
    grasp(env, dual)
    held = grasp(env, dual)[6]
    assert held == pytest.approx(0.057 - grasp.squeeze_m) and grasp.hold_age == 0
    env.stroke = 0.050
    assert grasp(env, dual)[6] == held                                 # the hold command stays put


def test_sim_parts_uses_the_public_handles():
    class Sensor:  # any object with render(data): not necessarily a TactileSensorModel
        def render(self, data):
            return data

    world = types.SimpleNamespace(data=object())
    env = types.SimpleNamespace(sensor=Sensor(), world=world)
    env.unwrapped = env
    sensor, data = ph1._sim_parts(env)
    assert sensor is env.sensor and data is world.data
    bare = types.SimpleNamespace()
    bare.unwrapped = bare
    assert ph1._sim_parts(bare) == (None, None)


def test_sim_parts_of_the_registered_env():
    import gymnasium

    env = gymnasium.make("TactileReflex/CalibrationProtocol-v0", tactile=TactileConfig(width=64, height=48))
    sensor, data = ph1._sim_parts(env)
    assert sensor is env.unwrapped.sensor and data is env.unwrapped.world.data
    env.close()
