"""Joint trajectories with gripper intents: record, save/load, and replay at a chosen speed.

This is the paper's kinesthetic replay (Sec. IV-C): a trajectory ``q(t)`` recorded once (teleop, a
scripted run, or the real arm in teach mode) and replayed, the gripper part carrying the policy's
*intent* (open / grasp with a nominal effort) that the reflex layer then rewrites.

Joint targets are interpolated linearly in time; gripper commands are held piecewise constant
(zero-order hold), because an intent such as "close now" must not be blended into a half-open one.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tactilereflex_gym.contract import EFFORT_MAX, STROKE_MAX_M

ARM_DIM = 6
FORMAT_VERSION = 1

ERR_TRAJ_SHAPE = (
    "trajectory arrays disagree: t has shape {t}, q {q}, stroke {stroke}, effort {effort}; "
    "expected t (N,), q (N, 6), stroke (N,), effort (N,) with N >= 1"
)
ERR_TRAJ_TIME = "trajectory times must be finite, start at >= 0 and strictly increase; got {detail}"
ERR_TRAJ_NONFINITE = "trajectory {name} contains NaN or inf values: re-record or clean the trajectory"
ERR_TRAJ_GRIPPER_RANGE = (
    "trajectory gripper commands out of range: stroke must lie in [0, {smax}] m and effort in "
    "[0, {emax}] counts; got stroke [{smin_v}, {smax_v}], effort [{emin_v}, {emax_v}]"
)
ERR_TRAJ_FILE = "cannot read trajectory file {path}: {reason}"
ERR_SPEED = "replay speed must be a finite number > 0 (1.0 = recorded speed); got {speed!r}"
ERR_CONTROL_HZ = "control_hz must be a finite number > 0; got {hz!r}"
ERR_RECORD_EMPTY = "nothing recorded: call record(...) at least once before to_trajectory()"
ERR_DEMO_FORMAT = "cannot read the env's demo trajectory: {reason}"
ERR_OBS_NO_QPOS = "observation has no 'arm_qpos' entry (got keys {keys}); record from a contract env"


@dataclass
class JointTrajectory:
    """A joint-space trajectory with a gripper command per sample.

    ``t`` (N,) seconds from the start, ``q`` (N, 6) joint position targets (rad), ``stroke`` (N,)
    commanded opening (m), ``effort`` (N,) nominal effort (counts), ``meta`` free JSON-able notes
    (source, env id, control_hz of the recording, ...).
    """

    t: np.ndarray
    q: np.ndarray
    stroke: np.ndarray
    effort: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=np.float64).reshape(-1)
        self.q = np.asarray(self.q, dtype=np.float64)
        self.stroke = np.asarray(self.stroke, dtype=np.float64).reshape(-1)
        self.effort = np.asarray(self.effort, dtype=np.float64).reshape(-1)
        n = self.t.shape[0]
        if (
            n < 1
            or self.q.shape != (n, ARM_DIM)
            or self.stroke.shape != (n,)
            or self.effort.shape != (n,)
        ):
            raise ValueError(
                ERR_TRAJ_SHAPE.format(
                    t=self.t.shape, q=self.q.shape, stroke=self.stroke.shape, effort=self.effort.shape
                )
            )
        for name in ("q", "stroke", "effort"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(ERR_TRAJ_NONFINITE.format(name=name))
        if not np.all(np.isfinite(self.t)) or self.t[0] < 0 or np.any(np.diff(self.t) <= 0):
            raise ValueError(ERR_TRAJ_TIME.format(detail=f"t[0]={self.t[0]!r}, N={n}"))
        if (
            self.stroke.min() < 0
            or self.stroke.max() > STROKE_MAX_M + 1e-9
            or self.effort.min() < 0
            or self.effort.max() > EFFORT_MAX
        ):
            raise ValueError(
                ERR_TRAJ_GRIPPER_RANGE.format(
                    smax=STROKE_MAX_M,
                    emax=EFFORT_MAX,
                    smin_v=self.stroke.min(),
                    smax_v=self.stroke.max(),
                    emin_v=self.effort.min(),
                    emax_v=self.effort.max(),
                )
            )

    @property
    def duration(self) -> float:
        """Time of the last sample (s)."""
        return float(self.t[-1])

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def sample(self, time_s: float) -> tuple[np.ndarray, float, float]:
        """``(q, stroke, effort)`` at ``time_s``: q linear, gripper zero-order hold, clamped at the ends."""
        ts = float(np.clip(time_s, self.t[0], self.t[-1]))
        q = np.array([np.interp(ts, self.t, self.q[:, j]) for j in range(ARM_DIM)])
        # Gripper: the latest sample at or before ts (intents switch, they do not blend).
        k = int(np.searchsorted(self.t, ts, side="right") - 1)
        k = max(k, 0)
        return q, float(self.stroke[k]), float(self.effort[k])

    def save(self, path: str | Path) -> Path:
        """Write a ``.npz`` file (arrays + JSON meta, no pickles)."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = dict(self.meta, format_version=FORMAT_VERSION)
        np.savez(
            path,
            t=self.t,
            q=self.q,
            stroke=self.stroke,
            effort=self.effort,
            meta=np.array(json.dumps(meta)),
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> JointTrajectory:
        """Read a file written by :meth:`save`; raises ``ValueError`` naming what is wrong."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in ("t", "q", "stroke", "effort")}
                meta = json.loads(str(z["meta"])) if "meta" in z.files else {}
        except (OSError, KeyError, ValueError) as exc:
            raise ValueError(ERR_TRAJ_FILE.format(path=path, reason=exc)) from exc
        return cls(meta=meta, **arrays)

    def to_dict(self) -> dict[str, Any]:
        return {
            "t": self.t.tolist(),
            "q": self.q.tolist(),
            "stroke": self.stroke.tolist(),
            "effort": self.effort.tolist(),
            "meta": self.meta,
        }


class TrajectoryRecorder:
    """Collects (measured joint positions, commanded gripper) per control step into a trajectory.

    Recording the *measured* ``arm_qpos`` rather than the commanded arm part makes the same recorder
    work for joint-target runs, end-effector teleop and the real arm in teach mode.
    """

    def __init__(self, control_hz: float = 12.0, meta: dict[str, Any] | None = None) -> None:
        if not (np.isfinite(control_hz) and control_hz > 0):
            raise ValueError(ERR_CONTROL_HZ.format(hz=control_hz))
        self.control_hz = float(control_hz)
        self.meta = dict(meta or {})
        self._q: list[np.ndarray] = []
        self._grip: list[tuple[float, float]] = []

    def record(self, obs: dict[str, np.ndarray], action: np.ndarray) -> None:
        """Append one step: ``obs['arm_qpos']`` and the action's stroke and effort."""
        if "arm_qpos" not in obs:
            raise KeyError(ERR_OBS_NO_QPOS.format(keys=sorted(obs)))
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        self._q.append(np.asarray(obs["arm_qpos"], dtype=np.float64).reshape(ARM_DIM).copy())
        self._grip.append((float(a[ARM_DIM]), float(a[ARM_DIM + 1])))

    def __len__(self) -> int:
        return len(self._q)

    def to_trajectory(self) -> JointTrajectory:
        if not self._q:
            raise ValueError(ERR_RECORD_EMPTY)
        n = len(self._q)
        grip = np.asarray(self._grip)
        return JointTrajectory(
            t=np.arange(n) / self.control_hz,
            q=np.stack(self._q),
            stroke=np.clip(grip[:, 0], 0.0, STROKE_MAX_M),
            effort=np.clip(grip[:, 1], 0.0, EFFORT_MAX),
            meta=dict(self.meta, control_hz=self.control_hz, source=self.meta.get("source", "recorded")),
        )


class TrajectoryPolicy:
    """Replays a :class:`JointTrajectory` as ``Box(8)`` actions on an ``arm_mode="joint"`` env.

    ``speed`` scales playback (2.0 = twice as fast). Time advances by ``speed / control_hz`` per
    :meth:`act` call, so replay is a pure function of the step count: deterministic by construction.
    After the end the last sample is held and :attr:`finished` turns true.
    """

    def __init__(
        self, trajectory: JointTrajectory | str | Path | Mapping, control_hz: float = 12.0, speed: float = 1.0
    ) -> None:
        if isinstance(trajectory, (str, Path)):
            trajectory = JointTrajectory.load(trajectory)
        elif not isinstance(trajectory, JointTrajectory):
            trajectory = as_joint_trajectory(trajectory)  # e.g. the dict of PourEnv.demo_trajectory()
        if not (isinstance(speed, (int, float)) and np.isfinite(speed) and speed > 0):
            raise ValueError(ERR_SPEED.format(speed=speed))
        if not (isinstance(control_hz, (int, float)) and np.isfinite(control_hz) and control_hz > 0):
            raise ValueError(ERR_CONTROL_HZ.format(hz=control_hz))
        self.trajectory = trajectory
        self.control_hz = float(control_hz)
        self.speed = float(speed)
        self._step = 0

    @property
    def time(self) -> float:
        """Trajectory time (s) of the next action."""
        return self._step * self.speed / self.control_hz

    @property
    def finished(self) -> bool:
        """True once every sample up to the trajectory's end has been played."""
        return self._step >= self.n_steps

    @property
    def n_steps(self) -> int:
        """Control steps needed to play the whole trajectory once at this speed."""
        return int(np.floor(self.trajectory.duration * self.control_hz / self.speed)) + 1

    def reset(self, *, seed: int | None = None) -> None:
        """Rewind to the start (replay has no randomness; ``seed`` is accepted for the common API)."""
        self._step = 0

    def act(self, obs: Any = None, info: dict | None = None) -> np.ndarray:
        """Next action ``[q (6), stroke, effort]`` as float32."""
        q, stroke, effort = self.trajectory.sample(self.time)
        self._step += 1
        return np.concatenate([q, [stroke, effort]]).astype(np.float32)

    __call__ = act


_INTENT_OPEN = ("open", "release", "idle")


def _field(obj: Any, *names: str) -> Any:
    for n in names:
        if isinstance(obj, Mapping) and n in obj:
            return obj[n]
        if hasattr(obj, n):
            return getattr(obj, n)
    return None


def as_joint_trajectory(demo: Any, nominal_effort: float = 1200.0) -> JointTrajectory:
    """Convert what an env ships as its demonstration into a :class:`JointTrajectory`.

    Accepts a JointTrajectory, or any mapping/object with times (``t``/``times``), joint targets
    (``q``/``qpos``/``joint_targets``) and gripper commands as ``stroke`` + ``effort`` arrays, a
    ``gripper`` (N, 2) array, or string ``intent``/``gripper_intent`` labels (``"open"`` -> fully open,
    effort 0; anything else, e.g. ``"grasp"``/``"hold"`` -> closed at ``nominal_effort``).
    """
    if isinstance(demo, JointTrajectory):
        return demo
    t = _field(demo, "t", "times", "time")
    q = _field(demo, "q", "qpos", "joint_targets", "joints")
    if t is None or q is None:
        raise ValueError(ERR_DEMO_FORMAT.format(reason=f"no times/joint targets in {type(demo).__name__}"))
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    stroke, effort = _field(demo, "stroke", "stroke_m"), _field(demo, "effort", "effort_counts")
    grip = _field(demo, "gripper")
    intents = _field(demo, "intent", "intents", "gripper_intent", "gripper_intents")
    if stroke is None and grip is not None and np.ndim(grip) == 2:
        g = np.asarray(grip, dtype=np.float64)
        stroke, effort = g[:, 0], g[:, 1]
    elif stroke is None and intents is not None:
        labels = [str(x).lower() for x in intents]
        is_open = np.array([lab in _INTENT_OPEN for lab in labels])
        stroke = np.where(is_open, STROKE_MAX_M, 0.0)
        effort = np.where(is_open, 0.0, nominal_effort)
    if stroke is None or effort is None:
        raise ValueError(ERR_DEMO_FORMAT.format(reason="no gripper commands or intents"))
    meta = dict(_field(demo, "meta") or {})
    meta.setdefault("source", "env.demo_trajectory")
    return JointTrajectory(
        t - t[0],
        np.asarray(q, dtype=np.float64),
        np.clip(np.asarray(stroke, dtype=np.float64), 0.0, STROKE_MAX_M),
        np.clip(np.asarray(effort, dtype=np.float64), 0.0, EFFORT_MAX),
        meta=meta,
    )
