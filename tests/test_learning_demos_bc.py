"""Demonstrations to a local Minari dataset and back, a tiny behaviour-cloning run, BCPolicy."""

from __future__ import annotations

import numpy as np
import pytest

from tactilereflex_gym.policies import TrajectoryPolicy
from tactilereflex_gym.policies.bc import (
    ERR_FEATURES,
    WARN_COPYCAT,
    BCPolicy,
    dataset_arrays,
    save_bc_bundle,
    train_bc,
)
from tactilereflex_gym.policies.demos import (
    ERR_ARM_NOISE,
    ERR_DATASET_EXISTS,
    ERR_DATASET_ID,
    dataset_summary,
    load_demonstrations,
    record_demonstrations,
)
from tactilereflex_gym.policies.evaluation import evaluate_policy
from tactilereflex_gym.policies.learning_env import LearningEnvConfig, make_deploy_env
from tactilereflex_gym.policies.observations import PolicyObservationWrapper
from tactilereflex_gym.reflex import ReflexParams

DATASET = "tactilereflex/stub-replay-v0"
CFG = LearningEnvConfig(env_id="stub", reflex=True, action_mode="absolute", policy_tactile_size=(48, 64))


def _replay(env, rng):
    return TrajectoryPolicy(env.unwrapped.demo_trajectory(), control_hz=12.0)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    root = tmp_path_factory.mktemp("minari")
    summary = record_demonstrations(root, DATASET, CFG, _replay, n_episodes=3, seed=7)
    return root, summary


def test_dataset_round_trip_matches_a_fresh_replay(recorded):
    root, summary = recorded
    ds = load_demonstrations(root, DATASET)
    assert ds.total_episodes == 3
    meta = dataset_summary(ds)
    assert meta["env_config"]["env_id"] == "stub"
    assert meta["reflex_params"] == ReflexParams.resolve("soft").to_dict()
    ep = next(iter(ds.iterate_episodes([0])))
    assert ep.observations["tactile"].dtype == np.uint8 and ep.observations["tactile"].shape[1:] == (2, 48, 64)
    # replay the same seed by hand: the stored (lossless) observations and actions must match
    env = PolicyObservationWrapper(make_deploy_env(CFG), CFG.obs_mode, CFG.horizon_steps)
    obs, _ = env.reset(seed=summary["episodes"][0]["seed"])
    pol = _replay(env, None)
    np.testing.assert_array_equal(obs["tactile"], ep.observations["tactile"][0])
    for k in range(len(ep.actions)):
        a = pol.act(env.last_raw_obs)
        np.testing.assert_allclose(a, ep.actions[k], rtol=1e-6)
        obs, *_ = env.step(a)
        np.testing.assert_array_equal(obs["tactile"], ep.observations["tactile"][k + 1])
    assert bool(ep.infos["is_success"][-1]) == summary["episodes"][0]["success"]


def test_dataset_guards(recorded, tmp_path):
    root, _ = recorded
    with pytest.raises(FileExistsError, match="already exists"):
        record_demonstrations(root, DATASET, CFG, _replay, n_episodes=1)
    with pytest.raises(ValueError, match="namespace/name-vN"):
        record_demonstrations(root, "no version", CFG, _replay, n_episodes=1)
    with pytest.raises(FileNotFoundError, match="record_demos.py"):
        load_demonstrations(tmp_path, DATASET)
    assert "{id" in ERR_DATASET_EXISTS and "{id" in ERR_DATASET_ID


def test_tiny_bc_epochs_reduce_the_loss_and_deploy(recorded, tmp_path):
    root, _ = recorded
    ds = load_demonstrations(root, DATASET)
    vec, tac, act, qpos = dataset_arrays(ds)
    assert len(vec) == len(act) == len(qpos) == ds.total_steps and tac.shape[1:] == (2, 48, 64)
    net, codec, losses = train_bc(ds, epochs=4, batch_size=32, seed=0, features=("arm_qpos", "gripper", "phase", "tactile"))
    assert losses[-1] < losses[0] and net.tactile_shape == (2, 48, 64)
    # the codec round-trips the demonstrated actions (arm exactly, gripper as intent + effort)
    back = np.array([codec.decode(t, q) for t, q in zip(codec.encode(act, qpos), qpos, strict=True)])
    np.testing.assert_allclose(back[:, :6], act[:, :6], atol=1e-5)
    np.testing.assert_array_equal(back[:, 7] > 0, act[:, 7] > 0)
    np.testing.assert_allclose(back[act[:, 7] > 0, 7], act[act[:, 7] > 0, 7], rtol=1e-4)
    bundle = save_bc_bundle(tmp_path / "bc", net, codec, CFG)
    policy = BCPolicy(bundle)
    res = evaluate_policy(policy, CFG, n_episodes=1, seed=0, max_steps=30)
    assert 0.0 <= res["success_rate"] <= 1.0 and res["episodes"][0]["steps"] <= 30
    env = make_deploy_env(CFG)
    obs, info = env.reset(seed=0)
    policy.reset()
    a1 = policy.act(obs, info)
    policy.reset()
    assert env.action_space.contains(a1)
    np.testing.assert_array_equal(a1, policy.act(obs, info))


def test_bc_reads_only_the_features_it_was_trained_on(recorded, tmp_path):
    root, _ = recorded
    ds = load_demonstrations(root, DATASET)
    with pytest.warns(UserWarning) as warned:  # no arm noise in these demonstrations
        net, codec, _ = train_bc(ds, epochs=1, batch_size=64, seed=0)  # default: joints and phase
    assert any(str(w.message) == WARN_COPYCAT for w in warned)
    assert net.features == ("arm_qpos", "phase") and net.tactile_shape is None
    assert net.head[0].in_features == 6 + 1
    policy = BCPolicy(save_bc_bundle(tmp_path / "bc", net, codec, CFG))
    env = make_deploy_env(CFG)
    obs, info = env.reset(seed=0)
    a = policy.act(obs, info)
    policy.reset()
    # the images and the gripper reading do not reach the network: changing them changes nothing
    other = dict(obs, tactile=np.full_like(obs["tactile"], 255), gripper=np.zeros_like(obs["gripper"]))
    np.testing.assert_array_equal(a, policy.act(other, info))
    for bad in ((), ("proxies",), ("tactile",), ("speed",)):  # empty, not observed, no vector, unknown
        with pytest.raises(ValueError) as err:
            train_bc(ds, epochs=1, features=bad)
        assert str(err.value).startswith(ERR_FEATURES.split("{")[0])


def test_arm_noise_perturbs_the_executed_joints_but_stores_the_clean_labels(tmp_path):
    clean = record_demonstrations(tmp_path, "tactilereflex/stub-clean-v0", CFG, _replay, n_episodes=1, seed=3)
    noisy = record_demonstrations(tmp_path, "tactilereflex/stub-dart-v0", CFG, _replay, n_episodes=1, seed=3, arm_noise_rad=0.05)
    assert noisy["arm_noise"] == {"std_rad": 0.05, "tau_s": 0.5} and clean["arm_noise"]["std_rad"] == 0.0
    ep_c = next(iter(load_demonstrations(tmp_path, "tactilereflex/stub-clean-v0").iterate_episodes()))
    ep_n = next(iter(load_demonstrations(tmp_path, "tactilereflex/stub-dart-v0").iterate_episodes()))
    n = min(len(ep_c.actions), len(ep_n.actions))
    # labels: the demonstrator's own actions, identical with and without noise
    np.testing.assert_array_equal(ep_c.actions[:n], ep_n.actions[:n])
    # the arm went elsewhere: the measured joints differ by about the noise
    dq = np.asarray(ep_n.observations["arm_qpos"][1:n]) - np.asarray(ep_c.observations["arm_qpos"][1:n])
    assert 0.01 < float(np.sqrt(np.mean(dq**2))) < 0.2
    for bad in ({"arm_noise_rad": -0.1}, {"arm_noise_rad": float("nan")}, {"arm_noise_tau_s": 0.0}):
        with pytest.raises(ValueError) as err:
            record_demonstrations(tmp_path, "tactilereflex/stub-bad-v0", CFG, _replay, n_episodes=1, **bad)
        assert str(err.value).startswith(ERR_ARM_NOISE.split("{")[0])


def _codec_data(n=50, seed=0):
    rng = np.random.default_rng(seed)
    qpos = np.cumsum(rng.normal(0, 0.02, (n, 6)), axis=0)
    actions = np.zeros((n, 8))
    actions[:, :6] = qpos + rng.normal(0, 0.01, (n, 6))
    actions[:, 6], actions[:, 7] = 0.05, np.where(np.arange(n) < 5, 0.0, 1200.0)
    actions[:5, 6] = 0.07
    low, high = np.r_[np.full(6, -3.0), 0.0, 0.0], np.r_[np.full(6, 3.0), 0.07, 5000.0]
    return actions, qpos, low, high


@pytest.mark.parametrize("mode", ["absolute", "offset"])
def test_bc_codec_round_trips_the_demonstrated_actions(mode):
    from tactilereflex_gym.policies.bc import BCActionCodec

    actions, qpos, low, high = _codec_data()
    codec = BCActionCodec.fit(actions, qpos, low, high, arm_mode=mode)
    codec = BCActionCodec.from_dict(codec.to_dict())  # what a bundle stores
    enc = codec.encode(actions, qpos)
    assert np.all(np.abs(enc) <= 1.0)
    for k in (2, 30):
        dec = codec.decode(enc[k], qpos[k])
        np.testing.assert_allclose(dec[:6], actions[k, :6], atol=1e-5)
        assert (dec[7] > 0) == (actions[k, 7] > 0)


def test_bc_absolute_targets_cannot_run_away_from_the_demonstrated_range():
    # offsets integrate: a constant network bias walks the joint away from anything demonstrated
    # (the base joint reached 3.3 rad that way); absolute targets stay inside the demonstrated range
    from tactilereflex_gym.policies.bc import ERR_ARM_MODE, BCActionCodec

    actions, qpos, low, high = _codec_data()
    absolute = BCActionCodec.fit(actions, qpos, low, high, arm_mode="absolute")
    offset = BCActionCodec.fit(actions, qpos, low, high, arm_mode="offset")
    q_abs, q_off = qpos[0].copy(), qpos[0].copy()
    biased = np.full(8, 0.3)
    for _ in range(200):
        q_abs = absolute.decode(biased, q_abs)[:6]
        q_off = offset.decode(biased, q_off)[:6]
    lo, hi = actions[:, :6].min(0), actions[:, :6].max(0)
    assert np.all(q_abs <= hi + 0.1 * (hi - lo) + 1e-9) and np.all(q_abs >= lo)
    assert np.any(q_off > hi + 1.0)
    assert BCActionCodec.from_dict({k: v for k, v in offset.to_dict().items() if k != "arm_mode"}).arm_mode == "offset"
    with pytest.raises(ValueError) as info:
        BCActionCodec(offset.arm_scale, 0.05, low, high, arm_mode="velocity")
    assert str(info.value) == ERR_ARM_MODE.format(mode="velocity", choices=("absolute", "offset"))
