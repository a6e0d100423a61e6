"""Behaviour cloning in torch from a recorded Minari dataset, and the policy that deploys the result.

The network maps features of the policy observation (standardised vectors; tactile images
through a small CNN) to an encoded action (:class:`BCActionCodec`), trained with mean-squared
error: the arm part as absolute joint targets scaled to the demonstrated range (``arm_mode=
"offset"``: their offset from the measured joints, which integrates any bias into a runaway
joint), the gripper part as an intent (closed / open) plus the effort of a closed grip; a closed
intent is sent with the demonstrations' own closed stroke, so a small regression error never turns
"hold" into "open" for the reflex. A BC bundle folder holds ``bc_model.pt`` (state dict) and
``bc_spec.json`` (env config, action bounds, codec, features, network sizes).

What the network sees is a choice (``features``), and the default is deliberately narrow: the
measured joints and the phase. The demonstrators are "haptic-free" (the reflex owns the grip), so
their actions do not depend on the gripper reading, the proxies or the images; given those inputs
a cloned policy latches on to them instead (copycat: the measured opening predicts the next grip
intent, so the clone never closes; the measured joints predict the next target, so the arm runs
off). Feeding the joints works only with demonstrations recorded with arm noise (DART,
:func:`tactilereflex_gym.policies.demos.record_demonstrations`), whose labels say how to come back. docs/learning.md
has the measured ablation.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from .demos import dataset_summary
from .learning_env import LearningEnvConfig
from .observations import PolicyObservation

BC_MODEL_FILE = "bc_model.pt"
BC_SPEC_FILE = "bc_spec.json"

ERR_EMPTY_DATASET = (
    "the dataset has no steps to learn from (with only_successful: no successful episode); record "
    "(more) demonstrations first"
)
ERR_BC_BUNDLE = "{path} is not a BC bundle: it lacks {missing}; train one with examples/train_bc.py"
ARM_MODES = ("absolute", "offset")
ERR_ARM_MODE = "arm_mode={mode!r}: choose one of {choices}"
ERR_BC_ARGS = "epochs and batch_size must be positive integers; got epochs={epochs!r}, batch_size={batch!r}"

VECTOR_KEYS = ("arm_qpos", "gripper", "phase", "proxies")
FEATURES = (*VECTOR_KEYS, "tactile")
DEFAULT_FEATURES = ("arm_qpos", "phase")
LEGACY_FEATURES = FEATURES
"""What a bundle written before ``features`` existed was trained on (everything the dataset had)."""
WARN_COPYCAT = (
    "cloning from the measured joints on demonstrations recorded without arm noise: the clone learns to "
    "copy the joints it reads (copycat) and drifts off the demonstrated path; record with "
    "examples/record_demos.py --arm-noise-rad 0.025 (DART), or train on features=('phase',)"
)
ERR_FEATURES = (
    "BC features {features!r}: choose a non-empty subset of {choices}, each present in the dataset's "
    "observations ({keys})"
)


class BCNet(nn.Module):
    """CNN over (2, h, w) uint8 tactile (optional) + MLP over the vector features -> tanh action."""

    def __init__(self, vector_dim: int, tactile_shape: tuple[int, int, int] | None, hidden: int = 128,
                 features: tuple[str, ...] = LEGACY_FEATURES) -> None:
        super().__init__()
        self.features = tuple(features)
        self.tactile_shape = tactile_shape
        # Standardised inputs (set from the dataset by train_bc, saved in the state dict): raw joint
        # angles, a 0-1 phase and log-compressed proxies differ in scale by 10x or more.
        self.register_buffer("vec_mean", torch.zeros(vector_dim))
        self.register_buffer("vec_std", torch.ones(vector_dim))
        feat = vector_dim
        if tactile_shape is not None:
            c, h, w = tactile_shape
            self.cnn = nn.Sequential(
                nn.Conv2d(c, 16, 5, stride=2),
                nn.ReLU(),
                nn.Conv2d(16, 32, 3, stride=2),
                nn.ReLU(),
                nn.AdaptiveAvgPool2d((3, 4)),
                nn.Flatten(),
            )
            feat += 32 * 3 * 4
        self.head = nn.Sequential(
            nn.Linear(feat, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 8), nn.Tanh()
        )

    def forward(self, vec: torch.Tensor, tactile: torch.Tensor | None = None) -> torch.Tensor:
        parts = [(vec - self.vec_mean) / self.vec_std]
        if self.tactile_shape is not None:
            parts.append(self.cnn(tactile.float() / 255.0))
        return self.head(torch.cat(parts, dim=1))


def _vector(obs: dict[str, np.ndarray], features: tuple[str, ...]) -> np.ndarray:
    """Concatenate the chosen vector features in a fixed order (batch axis first)."""
    return np.concatenate([np.asarray(obs[k], np.float32) for k in VECTOR_KEYS if k in features and k in obs], axis=-1)


def check_features(features: tuple[str, ...] | list[str], obs_keys) -> tuple[str, ...]:
    """The features as a tuple, after checking each is known and observed (and one is a vector)."""
    feats = tuple(features)
    keys = sorted(obs_keys)
    if not feats or any(f not in FEATURES or f not in keys for f in feats) or not set(feats) & set(VECTOR_KEYS):
        raise ValueError(ERR_FEATURES.format(features=feats, choices=FEATURES, keys=keys))
    return feats


class BCActionCodec:
    """Env action <-> network target, with scales taken from the demonstrations themselves."""

    def __init__(self, arm_scale: np.ndarray, closed_stroke: float, low: np.ndarray, high: np.ndarray,
                 arm_mode: str = "absolute", arm_centre: np.ndarray | None = None) -> None:
        if arm_mode not in ARM_MODES:
            raise ValueError(ERR_ARM_MODE.format(mode=arm_mode, choices=ARM_MODES))
        self.arm_mode = arm_mode
        self.arm_scale = np.asarray(arm_scale, dtype=np.float64)
        self.arm_centre = np.zeros(6) if arm_centre is None else np.asarray(arm_centre, dtype=np.float64)
        self.closed_stroke = float(closed_stroke)
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)

    @classmethod
    def fit(cls, actions: np.ndarray, qpos: np.ndarray, low: np.ndarray, high: np.ndarray,
            arm_mode: str = "absolute") -> BCActionCodec:
        closed = actions[:, 7] > 0
        closed_stroke = float(np.median(actions[closed, 6])) if closed.any() else 0.0
        if arm_mode == "absolute":
            # the demonstrated range of each joint target maps to +-1 (a little margin beyond it)
            lo, hi = actions[:, :6].min(axis=0), actions[:, :6].max(axis=0)
            return cls(0.55 * (hi - lo) + 1e-3, closed_stroke, low, high, arm_mode, 0.5 * (hi + lo))
        delta = np.abs(actions[:, :6] - qpos)
        arm_scale = delta.max(axis=0) + 1e-3  # the largest offset demonstrated maps to +-1
        return cls(arm_scale, closed_stroke, low, high, arm_mode)

    def _arm_base(self, qpos: np.ndarray) -> np.ndarray:
        return np.asarray(qpos, np.float64) if self.arm_mode == "offset" else self.arm_centre

    def encode(self, actions: np.ndarray, qpos: np.ndarray) -> np.ndarray:
        out = np.empty((len(actions), 8), np.float32)
        out[:, :6] = np.clip((actions[:, :6] - self._arm_base(qpos)) / self.arm_scale, -1.0, 1.0)
        out[:, 6] = np.where(actions[:, 7] > 0, 1.0, -1.0)
        out[:, 7] = np.clip(2.0 * actions[:, 7] / self.high[7] - 1.0, -1.0, 1.0)
        return out

    def decode(self, out: np.ndarray, qpos: np.ndarray) -> np.ndarray:
        out = np.clip(np.nan_to_num(np.asarray(out, np.float64), nan=0.0), -1.0, 1.0)
        a = np.empty(8)
        a[:6] = self._arm_base(qpos) + self.arm_scale * out[:6]
        if out[6] > 0:  # closed: the demonstrations' stroke, an effort that is never the open intent 0
            a[6], a[7] = self.closed_stroke, max((out[7] + 1.0) * 0.5 * self.high[7], 1.0)
        else:
            a[6], a[7] = self.high[6], 0.0
        return np.clip(a, self.low, self.high).astype(np.float32)

    def to_dict(self) -> dict:
        return {"arm_scale": self.arm_scale.tolist(), "closed_stroke": self.closed_stroke,
                "low": self.low.tolist(), "high": self.high.tolist(), "arm_mode": self.arm_mode,
                "arm_centre": self.arm_centre.tolist()}  # fmt: skip

    @classmethod
    def from_dict(cls, d: dict) -> BCActionCodec:
        return cls(np.asarray(d["arm_scale"]), d["closed_stroke"], np.asarray(d["low"]), np.asarray(d["high"]),
                   d.get("arm_mode", "offset"), d.get("arm_centre"))


def _recorded_arm_noise(dataset: Any) -> float:
    return float((dataset_summary(dataset).get("arm_noise") or {}).get("std_rad", 0.0))


def dataset_arrays(
    dataset: Any, only_successful: bool = False, features: tuple[str, ...] = FEATURES
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]:
    """(vector features, tactile or None, env actions, arm_qpos) of the steps of a Minari dataset.

    ``only_successful`` keeps the episodes whose last step reports ``is_success`` (imitate the pours
    that worked, not the demonstrations the reflex could not save); an episode whose success the env
    could not know (``success_known`` False) is stored with ``is_success`` False and left out too. ``features`` that the dataset
    does not observe are left out.
    """
    vecs, tacs, acts, qs = [], [], [], []
    for ep in dataset.iterate_episodes():
        if only_successful and not bool(np.asarray(ep.infos["is_success"])[-1]):
            continue
        n = len(ep.actions)
        obs = {k: np.asarray(v)[:n] for k, v in ep.observations.items()}  # obs has n+1 entries
        vecs.append(_vector(obs, features))
        if "tactile" in obs and "tactile" in features:
            tacs.append(obs["tactile"])
        acts.append(np.asarray(ep.actions, np.float32))
        qs.append(np.asarray(obs["arm_qpos"], np.float64))
    if not acts or sum(len(a) for a in acts) == 0:
        raise ValueError(ERR_EMPTY_DATASET)
    tac = np.concatenate(tacs) if tacs else None
    return np.concatenate(vecs), tac, np.concatenate(acts), np.concatenate(qs)


def train_bc(
    dataset: Any,
    epochs: int = 10,
    batch_size: int = 64,
    lr: float = 1e-3,
    seed: int = 0,
    only_successful: bool = False,
    arm_mode: str = "absolute",
    features: tuple[str, ...] = DEFAULT_FEATURES,
) -> tuple[BCNet, BCActionCodec, list[float]]:
    """Fit a :class:`BCNet` to the dataset; returns the net (``net.features`` says what it reads),
    its action codec and each epoch's mean loss."""
    if not (isinstance(epochs, int) and epochs > 0 and isinstance(batch_size, int) and batch_size > 0):
        raise ValueError(ERR_BC_ARGS.format(epochs=epochs, batch=batch_size))
    features = check_features(features, dataset.observation_space.spaces)
    if "arm_qpos" in features and not _recorded_arm_noise(dataset):
        warnings.warn(WARN_COPYCAT, stacklevel=2)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    vec, tac, act, qpos = dataset_arrays(dataset, only_successful, features)
    space = dataset.action_space
    codec = BCActionCodec.fit(act, qpos, space.low, space.high, arm_mode)
    target = codec.encode(act, qpos)
    net = BCNet(vec.shape[1], tuple(tac.shape[1:]) if tac is not None else None, features=features)
    net.vec_mean.copy_(torch.from_numpy(vec.mean(axis=0)))
    net.vec_std.copy_(torch.from_numpy(vec.std(axis=0) + 1e-3))  # + floor: a constant feature stays 0
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    vec_t, tgt_t = torch.from_numpy(vec), torch.from_numpy(target)
    tac_t = torch.from_numpy(tac) if tac is not None else None
    losses = []
    for _ in range(epochs):
        order = rng.permutation(len(vec))
        total = 0.0
        for start in range(0, len(order), batch_size):
            idx = torch.from_numpy(order[start : start + batch_size])
            pred = net(vec_t[idx], tac_t[idx] if tac_t is not None else None)
            loss = nn.functional.mse_loss(pred, tgt_t[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        losses.append(total / len(order))
    return net, codec, losses


def save_bc_bundle(
    folder: str | Path, net: BCNet, codec: BCActionCodec, cfg: LearningEnvConfig, extra: dict | None = None
) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    torch.save(net.state_dict(), folder / BC_MODEL_FILE)
    spec = {
        "env_config": cfg.to_dict(),
        "codec": codec.to_dict(),
        "vector_dim": net.head[0].in_features - (32 * 3 * 4 if net.tactile_shape else 0),
        "tactile_shape": list(net.tactile_shape) if net.tactile_shape else None,
        "features": list(net.features),
        "extra": extra or {},
    }
    (folder / BC_SPEC_FILE).write_text(json.dumps(spec, indent=2, default=float))
    return folder


class BCPolicy:
    """Deploys a BC bundle: ``act(obs, info)`` -> env ``Box(8)`` action (put the reflex beneath)."""

    def __init__(self, bundle: str | Path) -> None:
        folder = Path(bundle)
        missing = [f for f in (BC_MODEL_FILE, BC_SPEC_FILE) if not (folder / f).is_file()]
        if missing:
            raise FileNotFoundError(ERR_BC_BUNDLE.format(path=folder, missing=missing))
        self.spec = json.loads((folder / BC_SPEC_FILE).read_text())
        self.config = LearningEnvConfig.from_dict(self.spec["env_config"])
        shape = tuple(self.spec["tactile_shape"]) if self.spec["tactile_shape"] else None
        features = tuple(self.spec.get("features", LEGACY_FEATURES))
        self.net = BCNet(self.spec["vector_dim"], shape, features=features)
        state = torch.load(folder / BC_MODEL_FILE, weights_only=True)
        # a bundle from before input standardisation lacks its buffers: identity, as it was trained
        missing, unexpected = self.net.load_state_dict(state, strict=False)
        if unexpected or set(missing) - {"vec_mean", "vec_std"}:
            raise ValueError(ERR_BC_BUNDLE.format(path=folder, missing=sorted(set(missing) | set(unexpected))))
        self.net.eval()
        self.codec = BCActionCodec.from_dict(self.spec["codec"])
        self._features: PolicyObservation | None = None
        self._step = 0

    def reset(self, *, seed: int | None = None) -> None:
        self._step = 0

    def act(self, obs: dict, info: dict | None = None) -> np.ndarray:
        if self._features is None:
            self._features = PolicyObservation.for_observation(obs, self.config.obs_mode, self.config.horizon_steps)
        feats = self._features(obs, info, self._step)
        vec = torch.from_numpy(_vector(feats, self.net.features)[None])
        tac = torch.from_numpy(np.asarray(feats["tactile"])[None]) if "tactile" in feats else None
        with torch.no_grad():
            u = self.net(vec, tac if self.net.tactile_shape else None).numpy()[0]
        self._step += 1
        return self.codec.decode(u, obs["arm_qpos"])

    __call__ = act
