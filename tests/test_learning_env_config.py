"""The learning env's config: what a training command asks for reaches the env, and survives a bundle."""

from __future__ import annotations

import argparse

import pytest

pytest.importorskip("stable_baselines3")  # the trainer's options live with the trainer

from tactilereflex_gym.policies.learning_env import LearningEnvConfig, make_base_env  # noqa: E402
from tactilereflex_gym.policies.rl_training import add_arguments, config_from_args  # noqa: E402
from tactilereflex_gym.sim.tactile_config import ERR_CONFIG  # noqa: E402


def _cfg(*argv: str) -> LearningEnvConfig:
    return config_from_args(add_arguments(argparse.ArgumentParser()).parse_args(list(argv)))


def test_tactile_randomisation_reaches_the_sensors_and_the_saved_config():
    cfg = _cfg("--tactile-resolution", "120", "160", "--tactile-randomize", "0.2")
    assert LearningEnvConfig.from_dict(cfg.to_dict()) == cfg
    env = make_base_env(cfg)
    try:
        env.reset(seed=0)
        sensor = env.unwrapped.sensor
        assert (sensor.width, sensor.height, sensor.config.randomize) == (160, 120, 0.2)
        left, right = sensor.pad_params
        assert left.depth_gain_grey_per_mm != right.depth_gain_grey_per_mm   # one draw per sensor
    finally:
        env.close()
    # a bundle saved before the option rebuilds the shipped model
    old = {k: v for k, v in cfg.to_dict().items() if k != "tactile_randomize"}
    assert LearningEnvConfig.from_dict(old).tactile_randomize == 0.0
    assert _cfg().tactile_randomize == 0.0


def test_a_spread_outside_the_model_is_refused_with_the_config_error():
    with pytest.raises(ValueError, match=ERR_CONFIG.split("{")[0]):
        make_base_env(_cfg("--tactile-randomize", "1.5"))
