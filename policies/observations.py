"""What a learned policy observes: a deterministic function of the env's observation and info.

Two modes, shared by training (as a wrapper) and deployment (:class:`tactilereflex_gym.policies.SB3Policy`), so a model
sees exactly the same features in both:

* ``"tactile"``: ``arm_qpos`` (rad), ``gripper`` scaled to [0, 1] (stroke / 0.07 m, effort / 5000),
  ``tactile`` (2, h, w) uint8 (use the env's ``policy_tactile_size`` to downsample), ``phase``.
* ``"lowdim"``: the same without images, plus ``proxies``: the reflex's image-level proxies read from
  ``info["reflex"]["proxies"]`` (so the TactileReflexWrapper must sit below; it reports proxies with
  the reflex on and off).

``phase`` is the step count divided by ``horizon`` steps: pouring is a timed task and the demo
trajectory (residual action mode) is indexed by time, so the policy is told where it is.
Non-finite proxy values are replaced by 0 with a validity flag cleared, never passed on as NaN.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tactilereflex_gym.contract import EFFORT_MAX, STROKE_MAX_M

OBS_MODES = ("tactile", "lowdim")

ERR_OBS_MODE = "unknown observation mode {mode!r}: choose one of {choices}"
ERR_OBS_KEYS = (
    "the env's observation lacks {missing} (has {keys}); policies need the contract observation "
    "Dict(arm_qpos, gripper, tactile) of docs/interfaces.md section 2"
)
ERR_NO_PROXIES = (
    "the 'lowdim' observation reads info['reflex']['proxies'], which this env does not report: "
    "wrap the env in tactilereflex_gym.wrappers.TactileReflexWrapper (enabled=True or False) before PolicyObservation"
)
ERR_HORIZON = "horizon must be a positive number of steps; got {h!r}"

PROXY_FEATURES = (
    "fn_raw_left",
    "fn_raw_right",
    "sy_raw_left",
    "sy_raw_right",
    "fn_ema_max",
    "sy_ema_max",
    "contact_left",
    "contact_right",
    "dcy",
    "dcy_valid",
)
"""Order of the ``proxies`` vector of the lowdim mode."""

_FN_SCALE = 10.0  # F_n proxies span ~0.1 to ~100: log-compress them
_DCY_SCALE = 20.0  # CoP shifts of interest are a few to ~20 px


def _finite(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def proxy_features(reflex_info: Mapping[str, Any]) -> np.ndarray:
    """Fixed-length float32 vector (see :data:`PROXY_FEATURES`) from ``info["reflex"]``.

    Reads the wrapper's flat proxy record (``proxies.fn_raw_l`` ... ``proxies.contact_r``) and
    ``dcy``; missing or non-finite entries (no contact, a sensing fault) read as 0.
    """
    prox = reflex_info.get("proxies", {}) or {}

    def fn(v: Any) -> float:
        return float(np.log1p(max(_finite(v) or 0.0, 0.0) / _FN_SCALE))

    def sy(v: Any) -> float:
        return float(np.clip(_finite(v) or 0.0, 0.0, 20.0))

    dcy = _finite(reflex_info.get("dcy"))
    vals = [
        fn(prox.get("fn_raw_l")),
        fn(prox.get("fn_raw_r")),
        sy(prox.get("sy_raw_l")),
        sy(prox.get("sy_raw_r")),
        fn(prox.get("fn_ema_max")),
        sy(prox.get("sy_ema_max")),
        1.0 if bool(prox.get("contact_l", False)) else 0.0,
        1.0 if bool(prox.get("contact_r", False)) else 0.0,
        float(np.clip((dcy or 0.0) / _DCY_SCALE, -5.0, 5.0)),
        1.0 if dcy is not None else 0.0,
    ]
    return np.asarray(vals, dtype=np.float32)


class PolicyObservation:
    """Builds the policy's observation from (env obs, info, step index); stateless apart from config."""

    def __init__(self, env_obs_space: spaces.Dict, mode: str = "tactile", horizon: float = 240.0) -> None:
        if mode not in OBS_MODES:
            raise ValueError(ERR_OBS_MODE.format(mode=mode, choices=OBS_MODES))
        if not (np.isfinite(horizon) and horizon > 0):
            raise ValueError(ERR_HORIZON.format(h=horizon))
        keys = list(getattr(env_obs_space, "spaces", {}))
        missing = [k for k in ("arm_qpos", "gripper", "tactile") if k not in keys]
        if missing:
            raise ValueError(ERR_OBS_KEYS.format(missing=missing, keys=keys))
        self.mode = mode
        self.horizon = float(horizon)
        q = env_obs_space["arm_qpos"]
        sub: dict[str, spaces.Space] = {
            "arm_qpos": spaces.Box(q.low.astype(np.float32), q.high.astype(np.float32)),
            "gripper": spaces.Box(0.0, 1.0, (2,), np.float32),
            "phase": spaces.Box(0.0, np.inf, (1,), np.float32),
        }
        if mode == "tactile":
            sub["tactile"] = env_obs_space["tactile"]
        else:
            sub["proxies"] = spaces.Box(-np.inf, np.inf, (len(PROXY_FEATURES),), np.float32)
        self.observation_space = spaces.Dict(sub)

    @classmethod
    def for_observation(cls, obs: dict, mode: str = "tactile", horizon: float = 240.0) -> PolicyObservation:
        """A builder for deployed policies that see observations but not the env's space: only key
        checks and the tactile shape matter there, so the joint bounds are left open."""
        env_space = spaces.Dict(
            {
                "arm_qpos": spaces.Box(-np.inf, np.inf, (6,), np.float32),
                "gripper": spaces.Box(-np.inf, np.inf, (2,), np.float32),
                "tactile": spaces.Box(0, 255, np.asarray(obs["tactile"]).shape, np.uint8),
            }
        )
        return cls(env_space, mode, horizon)

    def __call__(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None, step: int) -> dict:
        g = np.asarray(obs["gripper"], dtype=np.float64)
        gripper = np.nan_to_num(np.array([g[0] / STROKE_MAX_M, g[1] / EFFORT_MAX]), nan=0.0)
        out = {
            "arm_qpos": np.nan_to_num(np.asarray(obs["arm_qpos"], np.float32)),
            "gripper": np.clip(gripper, 0.0, 1.0).astype(np.float32),
            "phase": np.array([step / self.horizon], np.float32),
        }
        if self.mode == "tactile":
            out["tactile"] = np.asarray(obs["tactile"], np.uint8)
        else:
            reflex = (info or {}).get("reflex")
            if reflex is None:
                if step > 0:
                    raise KeyError(ERR_NO_PROXIES)
                reflex = {}  # reset: the reflex has not run yet, read as no contact
            out["proxies"] = proxy_features(reflex)
        return out


class PolicyObservationWrapper(gym.Wrapper):
    """Applies :class:`PolicyObservation` during training (needs info, hence not an ObservationWrapper).

    At reset the reflex has not run yet; the lowdim proxies read as zeros (no contact) then.
    """

    def __init__(self, env: gym.Env, mode: str = "tactile", horizon: float = 240.0) -> None:
        super().__init__(env)
        self.builder = PolicyObservation(env.observation_space, mode, horizon)
        self.observation_space = self.builder.observation_space
        self._step = 0
        self.last_raw_obs: dict[str, np.ndarray] | None = None
        """The env's own observation of the latest reset/step (what scripted demonstrators read)."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._step = 0
        self.last_raw_obs = obs
        return self.builder(obs, info, self._step), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._step += 1
        self.last_raw_obs = obs
        return self.builder(obs, info, self._step), reward, terminated, truncated, info
