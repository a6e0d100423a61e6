"""``tactilereflex calibrate --real``: the static-hold-and-unload protocol on the real gripper.

A person is guided through the protocol of paper Sec. III-C / Phase 1 while the robot holds:

1. no contact (``noise_s``): the noise floor tau and n_min per sensor;
2. closing onto the object on its support at the holding effort (contact onsets -> f_stop);
3. static hold (``static_s``, paper ~2 min) with a live proxy readout (-> theta_q, f_lim, theta_s noise);
4. ``unloads`` times: the person removes the support at the prompt (weight transfer -> slip events;
   the ``slip_window_s`` after each removal is labelled slip) and puts it back;
5. ``presses`` times: the person pushes the object up from below (load decrease -> theta_c).

The frames are turned into the core's :class:`~tactilereflex_gym.reflex.calibration.CalibrationRecording`
and handed to the Phase 1 writer, so parameters file and report come from the same code as the
simulated calibration. Prompts are injectable (:class:`Prompter`) so tests and ``--dry-run`` drive
the protocol without a person.
"""

from __future__ import annotations

import argparse
import logging
import time
import uuid
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from tactilereflex_gym.reflex import GraspSupervisor, ReflexParams
from tactilereflex_gym.reflex.calibration import CalibrationRecording
from tactilereflex_gym.reflex.supervisor import without_contact_stop

log = logging.getLogger(__name__)

ERR_NO_STALL = (
    "the gripper did not close onto the object within {timeout:.0f} s (measured effort {effort:.0f}, "
    "commanded {cmd:.0f}): is the object between the fingers? Is it narrower than {stroke:.1f} mm?"
)
ERR_CONTACT_LOST = (
    "{what}: a sensor saw no contact in {frac:.0%} of the static-hold frames (support below n_min={n_min}); "
    "re-seat the object so that both gels touch it, then calibrate again"
)
ERR_WATCHDOG = "calibration stopped by the watchdog: {reason}; fix the cause and calibrate again"
DRY_RUN_MASS_KG = 0.06
STEPS = ("no_contact", "place_object", "remove_support", "replace_support", "press", "end_press", "done")


class Prompter(Protocol):
    def ask(self, step: str, text: str) -> None:
        """Tell the person what to do for ``step`` (one of STEPS) and return when they are ready."""


class ConsolePrompter:
    """Prints the instruction and waits for Enter."""

    def __init__(self, read: Callable[[str], str] = input) -> None:
        self.read = read

    def ask(self, step: str, text: str) -> None:
        self.read(f"\n>>> {text}\n    press Enter when ready ... ")


@dataclass
class ProtocolConfig:
    noise_s: float = 2.0
    static_s: float = 120.0
    unloads: int = 3
    unload_window_s: float = 2.0
    slip_window_s: float = 0.5
    """Frames this long after each support removal are labelled slip (the load-transfer transient)."""
    presses: int = 2
    press_window_s: float = 1.5
    effort: float | None = None
    """Holding effort (counts); default the base parameters' e_init."""
    close_timeout_s: float = 20.0
    settle_s: float = 0.5
    """Time after the stall before the static hold starts (recorded as 'settle')."""
    readout_every_s: float = 0.5


class _Session:
    """Steps the env at its control rate and feeds every frame pair into the Phase 1 recorder."""

    def __init__(self, env, recorder, say: Callable[[str], None], hold: Callable[[], np.ndarray],
                 readout_every_s: float = 0.5):
        self.env, self.rec, self.say, self.hold = env, recorder, say, hold
        self.readout_every_s = readout_every_s
        self.episode = 0

    def frames(self) -> tuple[np.ndarray, np.ndarray]:
        _, _, terminated, _, info = self.env.step(self.hold())
        if terminated:
            raise RuntimeError(ERR_WATCHDOG.format(reason=info["reason"]))
        left, right = self.env.tactile_frames()
        return left.copy(), right.copy()

    def step(self, event: str, slip: bool = False):
        return self.rec.add(*self.frames(), event, slip, self.episode)

    def run(self, seconds: float, event: str, label: str, slip_until: float = 0.0) -> None:
        t0 = time.monotonic()
        next_print = t0
        while (now := time.monotonic()) - t0 < seconds:
            r = self.step(event, slip=(now - t0) < slip_until)
            if now >= next_print:
                next_print += max(0.05, self.readout_every_s)
                self.say(f"  [{label}] {now - t0:5.1f}/{seconds:.0f} s  Fn L/R {r.left.fn_raw:7.3f}/{r.right.fn_raw:7.3f}"
                         f"  Sy L/R {r.left.sy_raw:5.3f}/{r.right.sy_raw:5.3f}"
                         f"  support {r.left.support}/{r.right.support}")


def close_until_stall(env, sess: _Session, params: ReflexParams, grip: dict, effort: float, timeout_s: float) -> None:
    """Close onto the object with the grasp supervisor's CLOSING (``close_step`` per cycle at ``effort``,
    fail-safe on bad frames) until the gripper stalls at 80 % of ``effort``.

    F_stop is one of the thresholds this protocol measures, so contact must not end the closing
    (:func:`~tactilereflex_gym.reflex.supervisor.without_contact_stop`); the gripper's stall does.
    ``grip`` is the command the session sends; the closing frames are recorded as "closing".
    """
    contract = env.gripper_tactile_contract
    closer = GraspSupervisor(without_contact_stop(params), stroke_range=contract.stroke_range,
                             effort_range=contract.effort_range)
    try:
        closer.reset(env.tactile_frames(), env.gripper_state())
        t0 = time.monotonic()
        while True:
            cycle = closer.step((contract.stroke_range[0], effort), env.tactile_frames(), env.gripper_state())
            grip.update(stroke=cycle.sent[0], effort=cycle.sent[1])
            sess.step("closing")
            measured_e = env.gripper_state()[1]
            if measured_e >= 0.8 * effort:
                return
            if time.monotonic() - t0 > timeout_s:
                raise RuntimeError(ERR_NO_STALL.format(timeout=timeout_s, effort=measured_e, cmd=effort,
                                                       stroke=contract.stroke_range[1] * 1000))
    finally:
        closer.close()


def record_protocol(env, base: ReflexParams, prompter: Prompter, cfg: ProtocolConfig | None = None,
                    say: Callable[[str], None] = print) -> CalibrationRecording:
    """Guide the protocol on a reset :class:`PiperEnv` and return the labelled recording."""
    from tactilereflex_gym.experiments.phase1_calibration import ProtocolRecorder

    cfg = cfg or ProtocolConfig()
    effort = float(cfg.effort if cfg.effort is not None else base.e_init)
    home = env.home_qpos
    grip = {"stroke": env.stroke_range[1], "effort": 0.0}

    def hold() -> np.ndarray:
        return np.concatenate([home, [grip["stroke"], grip["effort"]]]).astype(np.float32)

    rec = ProtocolRecorder(base)
    sess = _Session(env, rec, say, hold, cfg.readout_every_s)
    try:
        # 1. noise floor, gripper open, nothing touching: first half -> tau / n_min, second half
        #    recorded as no-contact frames (the noise side of the f_stop rule)
        prompter.ask("no_contact", "Calibration step 1/5: the gripper is open. Make sure NOTHING touches either "
                     "gel (no object, no fingers); keep the lighting as it will be during use.")
        say(f"recording {cfg.noise_s:.0f} s of no-contact frames ...")
        t0 = time.monotonic()
        while time.monotonic() - t0 < cfg.noise_s / 2:
            rec.add_noise_frame(*sess.frames())
        params = rec.start()
        say(f"noise floor: tau = {params.tau:g} grey levels, n_min = {params.n_min} px "
            f"(P{rec.noise[0].percentile:g} over {sum(nf.n_frames for nf in rec.noise)} frames)")
        sess.run(cfg.noise_s / 2, "none", "no contact")

        # 2. closing onto the object on its support
        prompter.ask("place_object", "Step 2/5: place the object ON ITS SUPPORT between the fingers, centred on "
                     f"both gels. The gripper will then close slowly at effort {effort:.0f} and hold.")
        sess.episode += 1
        close_until_stall(env, sess, params, grip, effort, cfg.close_timeout_s)
        grip["stroke"] = float(env.gripper_state()[0])
        say(f"holding at {grip['stroke'] * 1000:.1f} mm, effort {effort:.0f}")
        # the gel keeps indenting for a moment after the stall: not part of the static statistics
        sess.run(cfg.settle_s, "settle", "settle")

        # 3. static hold
        say(f"Step 3/5: static hold for {cfg.static_s:.0f} s: do not touch the robot or the object.")
        n0 = len(rec)
        sess.run(cfg.static_s, "static", "static hold")
        support = rec.recording().support[n0:]
        lost = float(np.mean((support < params.n_min).any(axis=1))) if len(support) else 1.0
        if lost > 0.5:
            raise RuntimeError(ERR_CONTACT_LOST.format(what="static hold", frac=lost, n_min=params.n_min))

        # 4. unloads (liftoff): slip events
        for k in range(cfg.unloads):
            prompter.ask("remove_support", f"Step 4/5 (unload {k + 1}/{cfg.unloads}): REMOVE the support now, in "
                         "one quick move, then keep your hands off (catch the object if it slides out).")
            sess.episode += 1
            sess.run(cfg.unload_window_s, "liftoff", f"unload {k + 1}", slip_until=cfg.slip_window_s)
            prompter.ask("replace_support", "Put the support back under the object (touching it, not lifting it).")
            sess.episode += 1
            # putting the support back is itself a load change: not part of the static-hold statistics
            sess.run(min(1.0, cfg.unload_window_s), "settle", "re-settle")

        # 5. presses (load decreases): CoP release events
        for k in range(cfg.presses):
            prompter.ask("remove_support", f"Step 5/5 (press {k + 1}/{cfg.presses}): remove the support so that "
                         "the grip carries the object.")
            sess.episode += 1
            sess.run(1.0, "liftoff", "carry")
            prompter.ask("press", "PRESS the object gently upwards from below and keep pressing.")
            sess.run(cfg.press_window_s, "release", f"press {k + 1}")
            prompter.ask("end_press", "Let go of the object and put the support back under it.")
            sess.run(0.5, "settle", "re-settle")

        prompter.ask("done", "Recording done. Hold the object: the gripper will open.")
        grip.update(stroke=env.stroke_range[1], effort=0.0)
        for _ in range(int(env.control_hz)):
            env.step(hold())
        return rec.recording()
    finally:
        rec.close()


def write_calibration(recording: CalibrationRecording, base: ReflexParams, out: Path, meta: dict | None = None,
                      say: Callable[[str], None] = print) -> dict:
    """Thresholds and report from ``recording`` with the Phase 1 writer (same code as the simulated runs)."""
    from tactilereflex_gym.experiments.phase1_calibration import calibrate_and_write

    result, paths = calibrate_and_write(recording, out, cup=None, base=base, meta=meta)
    v = result.heldout
    say(f"calibration written to {out}: {', '.join(str(p) for p in paths.values())}")
    say(f"theta_s = {result.params.theta_s:.4g}: held-out TPR {v.tpr}, FPR {v.fpr} "
        f"({v.n_events} slip events, {v.n_frames} non-slip frames)")
    return paths


def add_real_calibration_args(p: argparse.ArgumentParser) -> None:
    """Options of ``calibrate --real`` that cli/calibrate.py does not define itself."""
    p.add_argument("--dry-run", action="store_true",
                   help="with --real: run the protocol against the simulated Piper with scripted prompts")
    p.add_argument("--unloads", type=int, default=None, help="with --real: support removals (default --episodes)")
    p.add_argument("--presses", type=int, default=None, help="with --real: presses from below (default 2)")
    p.add_argument("--effort", type=float, default=None, help="with --real: holding effort (default e_init)")
    p.add_argument("--base-params", default=None, help="with --real: preset or file for what is not calibrated")


def _arg(args: Any, name: str, default: Any) -> Any:
    value = getattr(args, name, None)
    return default if value is None else value


def _config_from_args(args: Any) -> ProtocolConfig:
    """ProtocolConfig from our option names, or from cli/calibrate.py's (--episodes x --static-hold-s)."""
    values = {f.name: getattr(args, f.name) for f in fields(ProtocolConfig) if getattr(args, f.name, None) is not None}
    episodes = getattr(args, "episodes", None)
    if "static_s" not in values and getattr(args, "static_hold_s", None) is not None:
        # the simulated protocol holds static_hold_s per trial; here one hold as long as all trials
        values["static_s"] = float(args.static_hold_s) * max(1, int(episodes or 1))
    if "unloads" not in values and episodes is not None:
        values["unloads"] = int(episodes)
    return ProtocolConfig(**values)


def _cameras_from_args(args: Any) -> tuple:
    cams = getattr(args, "cameras", None)
    if cams:
        return tuple(cams)
    return _arg(args, "left_camera", "0"), _arg(args, "right_camera", "1")


def _size_from_args(args: Any) -> tuple[int, int]:
    if getattr(args, "tactile_size", None) is not None:
        return tuple(int(v) for v in args.tactile_size)
    if getattr(args, "resolution", None) is not None:
        w, h = args.resolution  # calibrate's --resolution is W x H
        return int(h), int(w)
    return 480, 640


def run_real_calibration(args: argparse.Namespace, prompter: Prompter | None = None,
                         say: Callable[[str], None] = print, watchdog=None) -> int:
    """Entry point of ``tactilereflex calibrate --real``; returns the exit code.

    ``prompter`` replaces the console prompts; ``watchdog`` (a WatchdogConfig) the default limits.
    """
    from tactilereflex_gym.envs.piper_env import PiperEnv

    out = Path(_arg(args, "out", "results/calibration_real"))
    base = ReflexParams.resolve(_arg(args, "base_params", None) or ReflexParams())
    if getattr(args, "flow_backend", None):
        base = base.replace(flow_backend=args.flow_backend)
    cfg = _config_from_args(args)
    size = _size_from_args(args)
    hz = float(_arg(args, "control_hz", 12.0))
    node = None
    if getattr(args, "dry_run", False):
        env, node, scene = _dry_run_env(size, hz, watchdog)
        prompter = prompter or ScenePrompter(scene, say)
    else:
        env = PiperEnv(can_channel=_arg(args, "can_channel", None) or _arg(args, "can", "can0"),
                       can_bustype="socketcan", cameras=_cameras_from_args(args), tactile_size=size,
                       control_hz=hz, max_episode_s=3600.0, watchdog=watchdog)
        prompter = prompter or ConsolePrompter()
    say(f"real-robot calibration: static hold {cfg.static_s:.0f} s, {cfg.unloads} unloads, {cfg.presses} presses, "
        f"tactile {size[1]}x{size[0]} at {hz:g} Hz -> {out}")
    try:
        with env:
            env.reset()
            recording = record_protocol(env, base, prompter, cfg, say=say)
        meta = {"protocol": "static-hold-and-unload (real robot)" + (" dry run" if node is not None else ""),
                "config": asdict(cfg), "tactile_size": list(size), "control_hz": hz,
                "cup": getattr(args, "cup", None)}
        write_calibration(recording, base, out, meta=meta, say=say)
    finally:
        if node is not None:
            node.stop()
    return 0


class ScenePrompter:
    """Answers the prompts by acting on a :class:`SyntheticGraspScene` (dry runs and tests)."""

    def __init__(self, scene, say: Callable[[str], None] = print, press_n: float = 0.8) -> None:
        """``press_n``: the press from below as a fraction of the object's weight."""
        self.scene, self.say, self.press_n = scene, say, press_n
        self.steps: list[str] = []

    def ask(self, step: str, text: str) -> None:
        self.steps.append(step)
        self.say(f">>> {text}  [dry run: done automatically]")
        if step == "remove_support":
            self.scene.liftoff()
        elif step in ("replace_support", "done"):
            self.scene.press(0.0)
            self.scene.support()
        elif step == "press":
            self.scene.press(self.press_n * self.scene.mass_kg * 9.81)
        elif step == "end_press":
            self.scene.press(0.0)
            self.scene.support()


def _dry_run_env(size: tuple[int, int], control_hz: float, watchdog=None):
    from tactilereflex_gym.envs.piper_env import DEFAULT_HOME, PiperEnv
    from tactilereflex_gym.hardware.frames import RenderedSource
    from tactilereflex_gym.testing.grasp_scene import SyntheticGraspScene
    from tactilereflex_gym.testing.sim_node import SimulatedPiperNode

    channel = f"tactilereflex-calib-{uuid.uuid4().hex[:8]}"
    node = SimulatedPiperNode(channel, initial_q=np.asarray(DEFAULT_HOME)).start()
    # a light object: at e_init the grip carries it through the unloads (only the liftoff jolt slips)
    scene = SyntheticGraspScene(node, shape=size, seed=0, mass_kg=DRY_RUN_MASS_KG)
    cams = (RenderedSource("left", scene.render_left), RenderedSource("right", scene.render_right))
    try:
        env = PiperEnv(can_channel=channel, can_bustype="virtual", cameras=cams, tactile_size=size,
                       control_hz=control_hz, max_episode_s=3600.0, watchdog=watchdog)
    except Exception:
        node.stop()
        raise
    return env, node, scene
