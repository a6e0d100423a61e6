"""Deploy a saved Stable-Baselines3 model behind the reflex, on the sim or the real env.

A *policy bundle* is a folder written by ``examples/train_pour.py`` (or :func:`save_policy_bundle`)::

    model.zip          the SB3 model
    policy_spec.json   algorithm, LearningEnvConfig, ActionMapping
    demo.npz           the demonstration of the residual action mode (when used)

:class:`SB3Policy` rebuilds the same observation features and action mapping, so it acts on the
*deploy* env (base env + TactileReflexWrapper) with the env's own ``Box(8)`` actions.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .actions import ActionMapping
from .learning_env import LearningEnvConfig
from .observations import PolicyObservation
from .trajectory import JointTrajectory

SPEC_FILE = "policy_spec.json"
MODEL_FILE = "model.zip"
DEMO_FILE = "demo.npz"
ALGORITHMS = ("PPO", "SAC")

ERR_BUNDLE_MISSING = (
    "{path} is not a policy bundle: it lacks {missing}. Point SB3Policy at the folder written by "
    "examples/train_pour.py (model.zip + policy_spec.json)"
)
ERR_ALGO = "unknown SB3 algorithm {algo!r} in {path}: supported {choices}"
ERR_OBS_SPACE_MISMATCH = (
    "the env's observation space does not match the one the model was trained on ({detail}); "
    "build the env with the bundle's config (tactilereflex_gym.policies.learning_env.make_deploy_env(policy.config))"
)


def save_policy_bundle(
    folder: str | Path,
    model: Any,
    cfg: LearningEnvConfig,
    mapping: ActionMapping,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write model.zip, policy_spec.json and (residual mode) demo.npz into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / MODEL_FILE)
    write_spec(folder, type(model).__name__, cfg, mapping, extra)
    return folder


def write_spec(
    folder: str | Path,
    algorithm: str,
    cfg: LearningEnvConfig,
    mapping: ActionMapping,
    extra: dict[str, Any] | None = None,
) -> None:
    """Write policy_spec.json (+ demo.npz) so that a folder holding SB3 zips becomes a bundle."""
    folder = Path(folder)
    spec = {
        "algorithm": algorithm,
        "env_config": cfg.to_dict(),
        "action_mapping": mapping.to_dict(),
        "extra": extra or {},
    }
    (folder / SPEC_FILE).write_text(json.dumps(spec, indent=2))
    if mapping.demo is not None:
        mapping.demo.save(folder / DEMO_FILE)


def _algorithm_class(name: str, path: Path):
    import stable_baselines3 as sb3

    if name not in ALGORITHMS:
        raise ValueError(ERR_ALGO.format(algo=name, path=path, choices=ALGORITHMS))
    return getattr(sb3, name)


class SB3Policy:
    """Acts with a saved SB3 model: ``act(obs, info) -> Box(8)`` env action.

    ``bundle`` is a bundle folder (uses its model.zip) or one .zip inside it (best_model.zip).

    ``deterministic=True`` uses the mean action (the usual choice for deployment).
    Call :meth:`reset` at the start of each episode: the phase feature and the residual mapping
    are indexed by the step count.
    """

    def __init__(self, bundle: str | Path, deterministic: bool = True, device: str = "cpu") -> None:
        folder = Path(bundle)
        model_path = folder / MODEL_FILE
        if folder.suffix == ".zip":  # a particular zip of a bundle folder (best_model.zip, a checkpoint)
            folder, model_path = folder.parent, folder
        missing = [str(p.name) for p in (model_path, folder / SPEC_FILE) if not p.is_file()]
        if missing:
            raise FileNotFoundError(ERR_BUNDLE_MISSING.format(path=folder, missing=missing))
        self.spec = json.loads((folder / SPEC_FILE).read_text())
        self.config = LearningEnvConfig.from_dict(self.spec["env_config"])
        demo = JointTrajectory.load(folder / DEMO_FILE) if (folder / DEMO_FILE).is_file() else None
        self.mapping = ActionMapping.from_dict(self.spec["action_mapping"], demo=demo)
        cls = _algorithm_class(self.spec["algorithm"], folder)
        self.model = cls.load(model_path, device=device)
        self.deterministic = deterministic
        self._features: PolicyObservation | None = None
        self._step = 0

    def reset(self, *, seed: int | None = None) -> None:
        self._step = 0
        if seed is not None and not self.deterministic:
            self.model.set_random_seed(seed)  # sampled actions reproducible per episode

    def _builder(self, obs: dict) -> PolicyObservation:
        if self._features is None:
            self._features = PolicyObservation.for_observation(obs, self.config.obs_mode, self.config.horizon_steps)
            expected = self.model.observation_space
            if self.config.obs_mode == "tactile" and "tactile" in expected.spaces:
                want = expected["tactile"].shape
                got = np.asarray(obs["tactile"]).shape
                if tuple(want) != tuple(got):
                    raise ValueError(ERR_OBS_SPACE_MISMATCH.format(detail=f"tactile {got} vs trained {want}"))
        return self._features

    def predict_normalized(self, obs: dict, info: dict | None = None) -> np.ndarray:
        """The model's normalised action in [-1, 1]^8 for this step (does not advance the step)."""
        features = self._builder(obs)(obs, info, self._step)
        u, _ = self.model.predict(features, deterministic=self.deterministic)
        return np.asarray(u, dtype=np.float32).reshape(-1)

    def act(self, obs: dict, info: dict | None = None) -> np.ndarray:
        """Env action ``[arm 6, stroke m, effort counts]`` for this step."""
        u = self.predict_normalized(obs, info)
        a = self.mapping(u, self._step)
        self._step += 1
        return a

    __call__ = act
