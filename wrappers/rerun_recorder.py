"""Per-step Rerun recording of an episode (``.rrd``), to scrub through in the Rerun viewer.

Beside :class:`~tactilereflex_gym.wrappers.telemetry.TelemetryRecorder` (CSV): one recording per
episode, on the timelines ``step`` and ``sim_time``, holding

* ``tactile/{left,right}``: both tactile images (JPEG), with the contact mask on top (``.../mask``);
* ``scene``: the scene camera (:class:`~tactilereflex_gym.wrappers.scene_view.SceneView`), when given;
* ``signals/F_n``, ``signals/S_y``, ``signals/CoP_y``, ``signals/dC_y``: the per-sensor proxies,
  the EMA aggregates and the thresholds of the parameters in use, one plot each;
* ``command/{effort,stroke}/{policy,sent,measured}``: what the policy asked for, what was sent;
* ``reflex/state`` and ``reflex/fired/*`` (0/1), ``reflex/log``: state changes, firings, faults;
* ``ground_truth/*``: the simulator's privileged state (drift, slip speed, pad forces, water...).

Needs the optional ``rerun-sdk`` package (``pip install 'tactilereflex-gym[viz]'``); nothing is
imported before a recorder is made. :func:`read_rrd_scalars` reads a recording back.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from tactilereflex_gym.reflex.record import as_float as _num
from tactilereflex_gym.reflex.record import as_pair as _pair

ERR_NO_RERUN = (
    "Rerun recordings need the rerun-sdk package: pip install 'tactilereflex-gym[viz]' "
    "(or pip install rerun-sdk)"
)
ERR_NO_REFLEX = "info has no 'reflex' entry: record the info of a TactileReflexWrapper (or FrozenEffortWrapper) step"
ERR_CLOSED = "this RerunRecorder is closed: make a new one per episode"
ERR_NO_FILE = "Rerun recording {path} does not exist"
ERR_NO_IMAGE = "no image logged under {entity!r} in {path}"

APPLICATION_ID = "tactilereflex"
JPEG_QUALITY = 90
STATE_CODES = {"IDLE": 0, "CLOSING": 1, "HOLDING": 2, "FROZEN": 3, "OFF": 4}
"""Integer codes of the state series ``reflex/state`` (those of the runners' series)."""
CHANNELS = ("slip", "release", "protect")
GROUND_TRUTH_KEYS = (
    "drift_angle_deg", "slip_speed", "slip_true", "permanent_set_mm", "deformed", "dropped",
    "water_poured_ml", "water_spilled_ml", "water_remaining_ml", "measured_effort", "measured_stroke",
)
"""Scalar keys of the env's own ``info`` logged under ``ground_truth/`` (privileged in simulation)."""


def require_rerun():
    """The ``rerun`` module, or ImportError with :data:`ERR_NO_RERUN`."""
    try:
        import rerun
    except ImportError as exc:
        raise ImportError(ERR_NO_RERUN) from exc
    return rerun


def has_rerun() -> bool:
    import importlib.util

    return importlib.util.find_spec("rerun") is not None


def contact_masks(env) -> tuple[np.ndarray, np.ndarray] | None:
    """The reflex's contact masks of the last step (uint8, 255 = support), when ``env`` is or wraps
    a TactileReflexWrapper (None otherwise)."""
    inner = env
    while inner is not None:
        sup = getattr(inner, "supervisor", None)
        masks = getattr(getattr(sup, "proxies", None), "last_masks", None)
        if masks is not None:
            return masks
        inner = getattr(inner, "env", None)
    return None



class RerunRecorder:
    """Log one episode to ``path`` (.rrd). Call :meth:`record` after every ``env.step`` and
    :meth:`close` at the end.

    >>> rec = RerunRecorder("runs/ep0.rrd", params=env.params, name="pour 45 ml reflex")
    >>> obs, info = env.reset(seed=0)
    >>> for _ in range(n):
    ...     obs, r, term, trunc, info = env.step(policy(obs))
    ...     rec.record(info, env=env)
    >>> rec.close()

    ``env`` (the wrapped env) supplies the tactile images (``env.unwrapped.tactile_frames()``) and
    the contact masks; ``scene`` a :class:`~tactilereflex_gym.wrappers.scene_view.SceneView`
    (or anything with ``frame()``) rendered every ``scene_stride``-th step.
    """

    def __init__(
        self,
        path: str | Path,
        params=None,
        name: str | None = None,
        scene=None,
        scene_stride: int = 1,
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        rr = require_rerun()
        self._rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.params = params
        self.scene = scene
        self.scene_stride = max(1, int(scene_stride))
        self.n_steps = 0
        self._state: str | None = None
        self._fault = ""
        self._event = None
        self._closed = False
        rid = name or self.path.stem
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=rid)
        self.rec.save(str(self.path))
        self.rec.send_recording_name(rid)
        meta = dict(metadata or {})
        if params is not None:
            meta["params"] = params.to_dict()
        self.rec.log("meta", rr.TextDocument(json.dumps(meta, indent=2, default=str), media_type="text/markdown"),
                     static=True)

    # ------------------------------------------------------------------ logging
    def _scalar(self, entity: str, value: Any) -> None:
        v = _num(value)
        if math.isfinite(v):
            self.rec.log(entity, self._rr.Scalars(v))

    def record(self, info: Mapping[str, Any], env=None, tactile=None, masks=None, scene: np.ndarray | None = None) -> None:
        """Log one step: ``info`` of the wrapped env's ``step`` (must carry ``info["reflex"]``).

        ``tactile`` / ``masks`` / ``scene`` override what is taken from ``env`` / the scene view."""
        if self._closed:
            raise RuntimeError(ERR_CLOSED)
        reflex = info.get("reflex")
        if not isinstance(reflex, Mapping):
            raise KeyError(ERR_NO_REFLEX)
        rr = self._rr
        step = int(self.n_steps)
        t = _num(info.get("time", reflex.get("t")))
        self.rec.set_time("step", sequence=step)
        if math.isfinite(t):
            self.rec.set_time("sim_time", duration=t)
        self._images(env, tactile, masks, scene, step)
        prox = reflex.get("proxies") or {}
        if hasattr(prox, "to_dict"):
            prox = prox.to_dict()
        for side, s in (("left", "l"), ("right", "r")):
            self._scalar(f"signals/F_n/{side}", prox.get(f"fn_raw_{s}"))
            self._scalar(f"signals/S_y/{side}", prox.get(f"sy_raw_{s}"))
            self._scalar(f"signals/CoP_y/{side}", prox.get(f"cop_y_{s}"))
            self._scalar(f"signals/contact/{side}", prox.get(f"contact_{s}"))
            self._scalar(f"signals/support/{side}", prox.get(f"support_{s}"))
        self._scalar("signals/F_n/ema_max", prox.get("fn_ema_max"))
        self._scalar("signals/S_y/ema_max", prox.get("sy_ema_max"))
        self._scalar("signals/CoP_y/mean", prox.get("cop_y_mean"))
        self._scalar("signals/CoP_y/reference", reflex.get("cop_ref"))
        self._scalar("signals/dC_y/dC_y", reflex.get("dcy"))
        p = self.params
        if p is not None:
            for entity, value in (("signals/F_n/F_lim", p.f_lim), ("signals/F_n/F_stop", p.f_stop),
                                  ("signals/S_y/theta_s", p.theta_s), ("signals/S_y/theta_q", p.theta_q),
                                  ("signals/dC_y/theta_c", p.theta_c)):
                self._scalar(entity, value)
        for src, name in (("policy_cmd", "policy"), ("sent_cmd", "sent"), ("measured", "measured")):
            stroke, effort = _pair(reflex.get(src))
            self._scalar(f"command/effort/{name}", effort)
            self._scalar(f"command/stroke/{name}", stroke)
        self._reflex_state(reflex, step)
        for key in GROUND_TRUTH_KEYS:
            if key in info and not isinstance(info[key], (str, Mapping)):
                self._scalar(f"ground_truth/{key}", info[key])
        pad = info.get("pad_normal_force")
        if pad is not None:
            fl, fr = _pair(pad)
            self._scalar("ground_truth/pad_normal_force/left", fl)
            self._scalar("ground_truth/pad_normal_force/right", fr)
        event = info.get("event")
        if isinstance(event, str) and event != self._event:
            self._event = event
            self.rec.log("ground_truth/event", rr.TextLog(f"event: {event}"))
        self.n_steps += 1

    def _reflex_state(self, reflex: Mapping[str, Any], step: int) -> None:
        rr = self._rr
        state = reflex.get("state")
        name = getattr(state, "name", None) or str(state).split(".")[-1]
        self._scalar("reflex/state", STATE_CODES.get(name.upper(), -1))
        if name != self._state:
            self._state = name
            self.rec.log("reflex/log", rr.TextLog(f"state {name}", level="INFO"))
        fired = tuple(reflex.get("fired") or ())
        for ch in CHANNELS:
            self._scalar(f"reflex/fired/{ch}", float(ch in fired))
        if fired:
            self.rec.log("reflex/log", rr.TextLog("fired: " + ", ".join(fired), level="DEBUG"))
        self._scalar("reflex/intervened", reflex.get("intervened"))
        fault = str(reflex.get("fault") or "")
        self._scalar("reflex/fault", float(bool(fault)))
        if fault and fault != self._fault:
            self.rec.log("reflex/log", rr.TextLog(f"fault: {fault}", level="WARN"))
        self._fault = fault

    def _images(self, env, tactile, masks, scene, step: int) -> None:
        rr = self._rr
        if tactile is None and env is not None:
            frames_fn = getattr(env.unwrapped, "tactile_frames", None)
            try:
                tactile = frames_fn() if callable(frames_fn) else None
            except Exception:  # noqa: BLE001 - a broken camera is logged as a fault, not a crash here
                tactile = None
        if masks is None and env is not None:
            masks = contact_masks(env)
        if tactile is not None:
            for side, img in zip(("left", "right"), tactile, strict=False):
                img = np.asarray(img)
                if img.dtype == np.uint8 and img.ndim in (2, 3):
                    self.rec.log(f"tactile/{side}", rr.Image(img).compress(jpeg_quality=JPEG_QUALITY))
        if masks is not None:
            for side, m in zip(("left", "right"), masks, strict=False):
                m = np.asarray(m)
                if m.ndim == 2:
                    self.rec.log(f"tactile/{side}/mask", rr.SegmentationImage((m > 0).astype(np.uint8)))
        if scene is None and self.scene is not None and step % self.scene_stride == 0:
            scene = self.scene.frame()
        if scene is not None:
            self.rec.log("scene", rr.Image(np.asarray(scene)).compress(jpeg_quality=JPEG_QUALITY))

    def close(self) -> Path:
        """Flush and close the file; returns its path."""
        if not self._closed:
            self.rec.flush()
            self.rec.disconnect()
            self._closed = True
        return self.path

    def __enter__(self) -> RerunRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_rrd_scalars(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every scalar series of a recording: entity path -> (``step`` values, scalar values)."""
    chunks = _chunks(path)
    out: dict[str, list[tuple[int, float]]] = {}
    for c in chunks:
        rb = c.to_record_batch()
        if "Scalars:scalars" not in rb.schema.names or "step" not in rb.schema.names:
            continue
        steps = rb.column("step").to_pylist()
        values = rb.column("Scalars:scalars").to_pylist()
        for s, v in zip(steps, values, strict=True):
            out.setdefault(c.entity_path, []).append((int(s), float(v[0]) if v else math.nan))
    return {k: (np.array([s for s, _ in sorted(v)]), np.array([x for _, x in sorted(v)])) for k, v in out.items()}


def read_rrd_entities(path: str | Path) -> dict[str, int]:
    """Entity path -> number of logged rows (images and text included)."""
    counts: dict[str, int] = {}
    for c in _chunks(path):
        counts[c.entity_path] = counts.get(c.entity_path, 0) + int(c.num_rows)
    return counts


def read_rrd_image(path: str | Path, entity: str, index: int = -1) -> np.ndarray:
    """Decode one logged image of ``entity`` (the ``index``-th in step order), e.g. ``"tactile/left"``."""
    import cv2

    rows: list[tuple[int, Any, int]] = []  # (step, record batch, row)
    for c in _chunks(path):
        if c.entity_path.lstrip("/") == entity.strip("/"):
            rb = c.to_record_batch()
            if "step" in rb.schema.names:
                rows.extend((int(s), rb, i) for i, s in enumerate(rb.column("step").to_pylist()))
    if not rows:
        raise KeyError(ERR_NO_IMAGE.format(entity=entity, path=path))
    rows.sort(key=lambda r: r[0])
    _, rb, i = rows[index]
    names = rb.schema.names
    if "EncodedImage:blob" in names:
        blob = np.asarray(rb.column("EncodedImage:blob")[i].as_py()[0], np.uint8)
        img = cv2.imdecode(blob, cv2.IMREAD_UNCHANGED)
        return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    arch = next(a for a in ("SegmentationImage", "Image") if f"{a}:buffer" in names)
    buf = np.asarray(rb.column(f"{arch}:buffer")[i].as_py()[0], np.uint8)
    fmt = rb.column(f"{arch}:format")[i].as_py()[0]
    img = buf.reshape(int(fmt["height"]), int(fmt["width"]), -1)
    return img[..., 0] if img.shape[2] == 1 else img


def _chunks(path: str | Path):
    require_rerun()
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(ERR_NO_FILE.format(path=path))
    return RrdReader(path).stream().to_chunks()
