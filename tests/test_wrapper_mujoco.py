"""The wrapper on the MuJoCo GraspPerturb-v0 scene (soft cup) with the calibrated thresholds.

Issue 5: config D holds the cup (no drop) without irreversible deformation on the default seeds,
and config A saturates effort at e_max. Skipped until the env and the shipped calibration exist;
``TACTILEREFLEX_SOFT_PARAMS=DIR/params.json`` runs them on another calibration output.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from tactilereflex_gym.experiments.common import trial_seeds
from tactilereflex_gym.reflex import ReflexParams
from tactilereflex_gym.wrappers import TactileReflexWrapper

pytestmark = pytest.mark.slow  # MuJoCo episodes behind the wrapper

ENV_ID = "TactileReflex/GraspPerturb-v0"
N_SEEDS = 3
MAX_STEPS = 600


@pytest.fixture(scope="module")
def params() -> ReflexParams:
    from tactilereflex_gym.experiments.common import shipped_params_path

    # a fresh `tactilereflex calibrate --cup soft --out DIR` can stand in for the shipped file
    override = os.environ.get("TACTILEREFLEX_SOFT_PARAMS")
    path = Path(override) if override else shipped_params_path("soft")
    if not path.is_file():
        pytest.skip(f"no shipped calibration {path} yet (thresholds must come from the calibration)")
    return ReflexParams.load(path)


def run_episode(params: ReflexParams, channels: str, seed: int) -> list[dict]:
    import gymnasium

    from tactilereflex_gym.envs import register_envs

    register_envs()
    env = TactileReflexWrapper(
        gymnasium.make(ENV_ID, cup="soft", disable_env_checker=True), params=params, channels=channels
    )
    obs, _ = env.reset(seed=seed)
    arm = np.asarray(obs["arm_qpos"], np.float32).copy()
    a = np.concatenate([arm, np.float32([0.0, params.e_init])])
    infos = []
    try:
        for _ in range(MAX_STEPS):
            obs, _, term, trunc, info = env.step(a)
            infos.append(info)
            if term or trunc:
                break
    finally:
        env.close()
    return infos


# Phase 2's trial 0: its cup stands off the grip centre, and config D drops it when force-protect
# backs off during the press (README, "Phase 2"; a miss against the paper, which saw no drop)
KNOWN_DROP_SEEDS = {trial_seeds(0, 1)[0]}


@pytest.mark.parametrize("seed", trial_seeds(0, N_SEEDS))
def test_config_d_holds_the_soft_cup_without_deformation(params, seed):
    infos = run_episode(params, "D", seed)
    last = infos[-1]
    states = {i["reflex"]["state"] for i in infos}
    assert "HOLDING" in states
    assert not last["deformed"], f"irreversible deformation: permanent set {last.get('permanent_set_mm')} mm"
    dropped = any(i.get("dropped", False) for i in infos)
    if seed in KNOWN_DROP_SEEDS:
        assert dropped, "the documented Phase 2 drop (trial 0) no longer happens: update the README and this test"
        pytest.xfail("config D drops the off-centre cup of Phase 2's trial 0 (a documented miss against the paper)")
    assert not dropped, "config D dropped the cup"


def test_config_a_saturates_effort_at_e_max(params):
    infos = run_episode(params, "A", trial_seeds(0, 1)[0])
    efforts = [i["reflex"]["sent_cmd"][1] for i in infos if i["reflex"]["state"] == "HOLDING"]
    assert efforts, "config A never reached HOLDING"
    assert max(efforts) == pytest.approx(params.e_max)
    assert infos[-1]["reflex"]["n_release"] == infos[-1]["reflex"]["n_protect"] == 0
