"""PiperEnv: shared spaces and contract, units and clipping, lifecycle, bad input."""

import time

import gymnasium
import numpy as np
import pytest

from tactilereflex_gym.contract import PIPER_JOINT_LIMITS_RAD, GripperTactileContract, missing_contract_parts
from tactilereflex_gym.envs.piper_config import ERR_ARM_MODE, PiperConfig
from tactilereflex_gym.envs.piper_env import ERR_FIRMWARE_JOINT_ZERO, WARN_FIRMWARE_UNKNOWN, PiperEnv
from tactilereflex_gym.hardware.cameras import ERR_CAMERA_OPEN
from tactilereflex_gym.hardware.frames import PlaybackSource
from tactilereflex_gym.hardware.piper_link import CAN_UP_HINT
from tactilereflex_gym.testing.grasp_scene import wait_until
from tactilereflex_gym.testing.piper_fixtures import (
    RELAXED_LIVENESS,
    simulated_env,
    unique_channel,
)

# liveness timing is tested in test_hardware_watchdog.py; a loaded CI core must not end these episodes
RELAXED = RELAXED_LIVENESS


def _noise_frames(shape, n=8, seed=0):
    rng = np.random.default_rng(seed)
    return rng.integers(90, 130, size=(n, *shape), dtype=np.uint8)


def test_spaces_and_contract_match_docs():
    env = PiperEnv(cameras=(PlaybackSource("l", _noise_frames((48, 64))), PlaybackSource("r", _noise_frames((48, 64)))),
                   tactile_size=(48, 64), policy_tactile_size=(24, 32))
    assert missing_contract_parts(env) == []
    assert isinstance(env.gripper_tactile_contract, GripperTactileContract)
    a = env.action_space
    assert isinstance(a, gymnasium.spaces.Box) and a.shape == (8,) and a.dtype == np.float32
    np.testing.assert_allclose(a.low[:6], np.asarray(PIPER_JOINT_LIMITS_RAD)[:, 0], rtol=1e-6)
    assert (a.low[6], a.high[6], a.low[7], a.high[7]) == (0.0, np.float32(0.07), 0.0, 5000.0)
    o = env.observation_space
    assert set(o.spaces) == {"arm_qpos", "gripper", "tactile"}
    assert o["tactile"].shape == (2, 24, 32) and o["tactile"].dtype == np.uint8
    assert o["arm_qpos"].shape == (6,) and o["gripper"].shape == (2,)
    assert env.control_hz == 12.0
    env.close()  # never connected: a no-op
    with pytest.raises(ValueError, match="supports 'joint' only"):
        PiperEnv(arm_mode="ee_delta")
    assert "ee_delta" in ERR_ARM_MODE.format(mode="ee_delta")


def test_registered_id_builds_the_env():
    import tactilereflex_gym  # noqa: F401 - registers the ids

    spec = gymnasium.spec("TactileReflex/PiperReal-v0")
    assert spec.entry_point == "tactilereflex_gym.envs.piper_env:PiperEnv"


def test_reset_step_observation_and_units(no_leaks):
    with simulated_env(policy_tactile_size=(60, 80), watchdog=RELAXED) as (env, node, scene):
        obs, info = env.reset(seed=3)
        assert env.observation_space.contains(obs), {k: (v.dtype, v.shape) for k, v in obs.items()}
        assert info["is_success"] is None and info["fault"] is None and info["feedback_age_s"] < 0.1
        np.testing.assert_allclose(obs["arm_qpos"], env.home_qpos, atol=1e-3)
        left, right = env.tactile_frames()
        assert left.shape == (120, 160) and left.dtype == np.uint8
        target = env.home_qpos + np.array([0.03, -0.02, 0.01, 0.0, 0.0, 0.0])
        act = np.concatenate([target, [0.0, 1500.0]]).astype(np.float32)
        t0 = time.monotonic()
        for _ in range(30):
            obs, reward, terminated, truncated, info = env.step(act)
        elapsed = time.monotonic() - t0
        assert 30 / 12 * 0.98 <= elapsed <= 30 / 12 + 0.1 * info["loop_overruns"] + 0.5  # paced at control_hz
        assert not terminated and info["clipped"]["any"] is False
        np.testing.assert_allclose(obs["arm_qpos"], target, atol=2e-3)
        assert obs["gripper"][0] == pytest.approx(0.04 - 1.5e-3, abs=1e-3)  # stalled on the 40 mm object
        assert obs["gripper"][1] == 1500.0 and info["gripper_force_n"] == pytest.approx(1.5)
        assert env.gripper_state() == (pytest.approx(obs["gripper"][0], abs=1e-4), 1500.0)
        # Sync and frame age depend on thread scheduling: check them against the relaxed liveness
        # limits (the production timings are in benchmarks/bench_real_watchdog.py).
        assert info["tactile_skew_s"] <= RELAXED.camera_stale_s and max(info["frame_age_s"]) < RELAXED.camera_stale_s


def test_clipping_is_reported_and_limits_hold(no_leaks):
    with simulated_env(max_joint_step=0.05, watchdog=RELAXED) as (env, node, scene):
        env.reset()
        act = np.concatenate([env.home_qpos + [1.0, 0, 0, 0, 0, 0], [0.2, 9000.0]]).astype(np.float32)
        _, _, _, _, info = env.step(act)
        c = info["clipped"]
        assert c["arm"][0] and not any(c["arm"][1:]) and c["stroke"] and c["effort"] and c["any"]
        assert info["commanded"]["q"][0] == pytest.approx(env.home_qpos[0] + 0.05)
        assert (info["commanded"]["stroke"], info["commanded"]["effort"]) == (0.07, 5000.0)


def test_nonfinite_action_holds_and_ends_episode(no_leaks):
    with simulated_env(watchdog=RELAXED) as (env, node, scene):
        env.reset()
        act = np.concatenate([env.home_qpos, [0.0, 2000.0]]).astype(np.float32)
        assert wait_until(lambda: (env.step(act), node.snapshot().stalled)[1], 5.0)
        effort = node.snapshot().effort_cmd
        bad = act.copy()
        bad[7] = np.nan
        _, _, terminated, _, info = env.step(bad)
        assert terminated and info["fault"]["code"] == "invalid_action"
        assert wait_until(lambda: node.snapshot().last_gripper_cmd_raw[1] == env.link.effort_cmd, 1.0)
        assert node.snapshot().effort_cmd == effort
        with pytest.raises(ValueError, match=r"expected \(8,\)"):
            env.step(act[:7])


def test_close_after_exception_leaves_safe_state(no_leaks):
    with simulated_env(watchdog=RELAXED) as (env, node, scene):
        with pytest.raises(ZeroDivisionError):
            with env:
                env.reset()
                act = np.concatenate([env.home_qpos, [0.0, 1800.0]]).astype(np.float32)
                for _ in range(20):
                    env.step(act)
                fingers = node.snapshot().stroke
                raise ZeroDivisionError("user code failed mid-episode")
        assert not env.link.connected and env.link.latched == "env closed"
        time.sleep(0.1)
        s = node.snapshot()
        assert s.effort_cmd <= 1800 and s.stroke_target <= fingers + 1e-4  # no more squeeze, never wider
        assert s.stroke == pytest.approx(fingers, abs=1e-3)  # still holding the object
        assert s.arm_enabled and s.gripper_enabled  # motors stay on: the arm does not fall
        env.close()  # idempotent


def test_unreachable_can_channel_names_what_to_check(no_leaks):
    ch = unique_channel("nobody")
    frames = _noise_frames((48, 64))
    env = PiperEnv(can_channel=ch, can_bustype="virtual", tactile_size=(48, 64), connect_timeout=0.2,
                   cameras=(PlaybackSource("l", frames), PlaybackSource("r", frames)))
    with pytest.raises(ConnectionError) as err:
        env.reset()
    assert CAN_UP_HINT.format(channel=ch) in str(err.value)
    env.close()


def test_missing_camera_names_the_index(no_leaks):
    env = PiperEnv(can_channel=unique_channel("cam"), can_bustype="virtual", cameras=(97, 98))
    with pytest.raises(RuntimeError) as err:
        env.reset()
    msg = str(err.value)
    assert "97" in msg and "ls /dev/video*" in msg and "left" in msg
    assert ERR_CAMERA_OPEN.split("{")[0] in msg
    env.close()


def test_wrong_frame_size_names_both_sizes(no_leaks):
    small = _noise_frames((60, 80))
    env = PiperEnv(can_channel=unique_channel("size"), can_bustype="virtual", tactile_size=(120, 160),
                   cameras=(PlaybackSource("l", small), PlaybackSource("r", small)))
    with pytest.raises(ValueError) as err:
        env.reset()
    msg = str(err.value)
    assert "80x60" in msg and "160x120" in msg and "tactile_size=(60, 80)" in msg
    env.close()


def test_missing_video_file_and_bad_spec():
    with pytest.raises(FileNotFoundError, match="cannot open the left tactile camera"):
        PiperEnv(cameras=("/nonexistent/tactile_left.mp4", 1))
    with pytest.raises(ValueError, match="neither a device index"):
        PiperEnv(cameras=(object(), 1))


def test_spaces_equal_the_mujoco_env():
    """A policy moves between sim and real unchanged: identical action and observation spaces."""
    from tactilereflex_gym.envs.pour_env import PourEnv
    from tactilereflex_gym.sim.tactile import TactileConfig

    sim = PourEnv(tactile=TactileConfig(width=64, height=48), policy_tactile_size=(24, 32))
    frames = _noise_frames((48, 64))
    real = PiperEnv(cameras=(PlaybackSource("l", frames), PlaybackSource("r", frames)), tactile_size=(48, 64),
                    policy_tactile_size=(24, 32))
    try:
        assert real.action_space == sim.action_space
        assert real.observation_space == sim.observation_space
        assert real.gripper_tactile_contract == sim.gripper_tactile_contract
    finally:
        sim.close()
        real.close()


def test_one_config_dataclass_builds_the_env():
    from tactilereflex_gym.envs.piper_config import ERR_UNKNOWN_OPTION
    from tactilereflex_gym.hardware.cameras import CameraSettings

    settings = CameraSettings(exposure=-4.0, white_balance=None, fps=60.0)
    cfg = PiperConfig(can_channel="can7", cameras=[3, "/dev/video5"], tactile_size=[240, 320], control_hz=24,
                      camera_settings=settings, max_episode_s=2.0)
    assert cfg.cameras == (3, "/dev/video5") and cfg.tactile_size == (240, 320) and cfg.control_hz == 24.0
    env = PiperEnv(cfg)
    assert env.config == cfg and env.link.channel == "can7" and env.max_steps == 48
    assert env.cameras.left.settings == settings and env.cameras.right.spec == "/dev/video5"  # camera settings inside
    assert env.observation_space["tactile"].shape == (2, 240, 320)
    # keyword options lay over the config (and over the defaults), so gymnasium.make takes either
    assert PiperEnv(cfg, control_hz=12.0).config == cfg.replace(control_hz=12.0)
    assert PiperEnv(can_channel="can7").config == PiperConfig(can_channel="can7")
    made = gymnasium.make("TactileReflex/PiperReal-v0", config=cfg, strict=True)
    assert made.unwrapped.config == cfg.replace(strict=True)
    with pytest.raises(TypeError) as err:
        PiperEnv(cfg, can="can0")
    assert str(err.value).startswith(ERR_UNKNOWN_OPTION.split("{")[0]) and "'can'" in str(err.value)
    with pytest.raises(ValueError, match="finite number > 0"):
        PiperConfig(control_hz=0)


def test_env_pickles_as_its_config():
    import pickle

    env = PiperEnv(PiperConfig(can_channel="can3", tactile_size=(48, 64), home_on_reset=False))
    clone = pickle.loads(pickle.dumps(env))
    assert isinstance(clone, PiperEnv) and clone is not env
    assert clone.config == env.config and clone.link.channel == "can3" and not clone._connected


def test_connect_reads_the_firmware_and_refuses_an_older_joint_zero(no_leaks):
    with simulated_env(watchdog=RELAXED) as (env, _node, _scene):
        env.reset(seed=0)
        assert env.firmware == "S-V1.6-3"
    with simulated_env(watchdog=RELAXED, node_kwargs={"firmware": "S-V1.5-1"}) as (env, node, _scene):
        with pytest.raises(RuntimeError) as err:
            env.reset(seed=0)
        assert str(err.value) == ERR_FIRMWARE_JOINT_ZERO.format(text="S-V1.5-1")
        assert not env.link.connected  # refused before anything was enabled or moved
        assert node.snapshot().n_joint_cmds == 0


def test_an_unreadable_firmware_version_is_a_warning(no_leaks):
    with simulated_env(watchdog=RELAXED, node_kwargs={"firmware": ""}) as (env, _node, _scene):
        with pytest.warns(UserWarning) as caught:
            env.reset(seed=0)
        assert WARN_FIRMWARE_UNKNOWN.format(text=None) in [str(w.message) for w in caught]
        assert env.firmware is None
