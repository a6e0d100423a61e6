"""Policy observation features and normalised action mapping shared by training and deployment."""

from __future__ import annotations

import numpy as np
import pytest

from tactilereflex_gym.policies.actions import ERR_RESIDUAL_NEEDS_DEMO, ActionMapping, NormalizedActionWrapper
from tactilereflex_gym.policies.contract_stub import ContractStubEnv
from tactilereflex_gym.policies.observations import (
    ERR_NO_PROXIES,
    PROXY_FEATURES,
    PolicyObservation,
    PolicyObservationWrapper,
    proxy_features,
)


def test_absolute_mapping_hits_bounds_and_nan_is_centre():
    env = ContractStubEnv()
    m = ActionMapping.for_space(env.action_space)
    lo, hi = env.action_space.low, env.action_space.high
    np.testing.assert_allclose(m(-np.ones(8), 0), lo)
    np.testing.assert_allclose(m(np.ones(8), 0), hi)
    np.testing.assert_allclose(m(np.full(8, 5.0), 0), hi)  # clipped, never beyond the env's bounds
    np.testing.assert_allclose(m(np.full(8, np.nan), 0), (lo + hi) / 2, rtol=1e-6)


def test_residual_mapping_follows_the_demo():
    env = ContractStubEnv()
    demo = env.demo_trajectory()
    with pytest.raises(ValueError, match="needs a demonstration"):
        ActionMapping.for_space(env.action_space, mode="residual")
    assert "residual" in ERR_RESIDUAL_NEEDS_DEMO
    m = ActionMapping.for_space(env.action_space, mode="residual", demo=demo, control_hz=12.0)
    u = np.zeros(8)
    u[7] = -1.0
    for step in (0, 30, 60):
        q, stroke, effort = demo.sample(step / 12.0)
        a = m(u, step)
        np.testing.assert_allclose(a[:6], q, atol=1e-6)
        assert a[6] == pytest.approx(stroke)
        # open intent -> effort 0; hold intent -> never below min_effort (0 would mean "open")
        assert a[7] == (pytest.approx(m.min_effort) if effort > 0 else 0.0)
    u[7] = 1.0
    assert m(u, 60)[7] == pytest.approx(env.action_space.high[7])


def test_wrapper_spaces_and_phase():
    env = NormalizedActionWrapper(
        PolicyObservationWrapper(ContractStubEnv(), "tactile", horizon=10),
        ActionMapping.for_space(ContractStubEnv().action_space),
    )
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.action_space.low.min() == -1.0 and env.action_space.high.max() == 1.0
    for _ in range(3):
        obs, *_ = env.step(np.zeros(8, np.float32))
    assert obs["phase"][0] == pytest.approx(0.3)


def test_lowdim_features_fail_closed_and_require_the_reflex():
    feats = proxy_features({"proxies": {"fn_raw_l": float("nan"), "sy_raw_r": 0.5, "contact_l": True}, "dcy": None})
    assert feats.shape == (len(PROXY_FEATURES),) and np.all(np.isfinite(feats))
    assert feats[0] == 0.0 and feats[3] == pytest.approx(0.5) and feats[6] == 1.0 and feats[9] == 0.0
    builder = PolicyObservation(ContractStubEnv().observation_space, "lowdim")
    obs, _ = ContractStubEnv().reset(seed=0)
    assert builder(obs, {}, 0)["proxies"].sum() == 0.0  # reset: no reflex reading yet
    with pytest.raises(KeyError, match="TactileReflexWrapper"):
        builder(obs, {}, 5)
    assert "TactileReflexWrapper" in ERR_NO_PROXIES
