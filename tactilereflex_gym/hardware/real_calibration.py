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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from tactilereflex_gym.reflex import ReflexParams, TactileProxies
from tactilereflex_gym.reflex.calibration import CalibrationRecording, estimate_noise_floor

log = logging.getLogger(__name__)

ERR_NO_STALL = (
    "the gripper did not close onto the object within {timeout:.0f} s (measured effort {effort:.0f}, "
    "commanded {cmd:.0f}): is the object between the fingers? Is it narrower than {stroke:.1f} mm?"
)
ERR_CONTACT_LOST = (
    "{what}: a sensor saw no contact in {frac:.0%} of the static-hold frames (support below n_min={n_min}); "
    "re-seat the object so that both gels touch it, then calibrate again"
)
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
    readout_every_s: float = 0.5


class _Recorder:
    def __init__(self, env, proxies: TactileProxies, say: Callable[[str], None], hold: Callable[[], np.ndarray],
                 readout_every_s: float = 0.5):
        self.env, self.proxies, self.say, self.hold = env, proxies, say, hold
        self.readout_every_s = readout_every_s
        self.readings, self.events, self.slip, self.episode = [], [], [], []
        self.ep = 0

    def step(self, action: np.ndarray, event: str, slip: bool = False):
        _, _, terminated, truncated, info = self.env.step(action)
        if terminated:
            raise RuntimeError(f"calibration stopped by the watchdog: {info['reason']}")
        reading = self.proxies.update(*self.env.tactile_frames())
        self.readings.append(reading)
        self.events.append(event)
        self.slip.append(bool(slip))
        self.episode.append(self.ep)
        return reading, info

    def run(self, seconds: float, event: str, label: str, slip_until: float = 0.0) -> None:
        t0 = time.monotonic()
        next_print = t0
        while (now := time.monotonic()) - t0 < seconds:
            r, _ = self.step(self.hold(), event, slip=(now - t0) < slip_until)
            if now >= next_print:
                next_print += max(0.05, self.readout_every_s)
                self.say(f"  [{label}] {now - t0:5.1f}/{seconds:.0f} s  Fn L/R {r.left.fn_raw:7.3f}/{r.right.fn_raw:7.3f}"
                         f"  Sy L/R {r.left.sy_raw:5.3f}/{r.right.sy_raw:5.3f}"
                         f"  support {r.left.support}/{r.right.support}")


def record_protocol(env, base: ReflexParams, prompter: Prompter, cfg: ProtocolConfig | None = None,
                    say: Callable[[str], None] = print) -> CalibrationRecording:
    """Guide the protocol on a reset :class:`PiperEnv` and return the labelled recording."""
    cfg = cfg or ProtocolConfig()
    effort = float(cfg.effort if cfg.effort is not None else base.e_init)
    home = env.home_qpos
    grip = {"stroke": env.stroke_range[1], "effort": 0.0}

    def hold() -> np.ndarray:
        return np.concatenate([home, [grip["stroke"], grip["effort"]]]).astype(np.float32)

    # 1. noise floor, gripper open, nothing touching
    prompter.ask("no_contact", "Calibration step 1/5: the gripper is open. Make sure NOTHING touches either gel "
                 "(no object, no fingers), keep the lighting as it will be during use.")
    say(f"recording {cfg.noise_s:.0f} s of no-contact frames ...")
    noise_l, noise_r = [], []
    t0 = time.monotonic()
    while time.monotonic() - t0 < cfg.noise_s:
        env.step(hold())
        left, right = env.tactile_frames()
        noise_l.append(left.copy())
        noise_r.append(right.copy())
    ref_l, ref_r = noise_l[0], noise_r[0]
    floors = [estimate_noise_floor(noise_l[1:], ref_l, base), estimate_noise_floor(noise_r[1:], ref_r, base)]
    tau, n_min = max(f.tau for f in floors), max(f.n_min for f in floors)
    params = base.replace(tau=tau, n_min=n_min)
    say(f"noise floor: tau = {tau:g} grey levels, n_min = {n_min} px (P{floors[0].percentile:g} over "
        f"{sum(f.n_frames for f in floors)} frames)")
    proxies = TactileProxies(params)
    proxies.set_reference(ref_l, ref_r)
    rec = _Recorder(env, proxies, say, hold, cfg.readout_every_s)
    for left, right in zip(noise_l[1:], noise_r[1:], strict=True):
        rec.readings.append(proxies.update(left, right))
        rec.events.append("none")
        rec.slip.append(False)
        rec.episode.append(0)

    # 2. closing onto the object on its support
    prompter.ask("place_object", "Step 2/5: place the object ON ITS SUPPORT between the fingers, centred on both "
                 f"gels. The gripper will then close slowly at effort {effort:.0f} and hold.")
    rec.ep += 1
    stroke = float(env.gripper_state()[0])
    t0 = time.monotonic()
    while True:
        stroke = max(stroke - base.close_step, env.stroke_range[0])
        grip.update(stroke=stroke, effort=effort)
        rec.step(hold(), "closing")
        _, measured_e = env.gripper_state()
        if measured_e >= 0.8 * effort:
            break
        if time.monotonic() - t0 > cfg.close_timeout_s:
            raise RuntimeError(ERR_NO_STALL.format(timeout=cfg.close_timeout_s, effort=measured_e, cmd=effort,
                                                   stroke=env.stroke_range[1] * 1000))
    grip["stroke"] = float(env.gripper_state()[0])
    say(f"holding at {grip['stroke'] * 1000:.1f} mm, effort {effort:.0f}")

    # 3. static hold
    say(f"Step 3/5: static hold for {cfg.static_s:.0f} s: do not touch the robot or the object.")
    rec.run(cfg.static_s, "static", "static hold")
    static_support = np.array([(r.left.support, r.right.support) for r, e in zip(rec.readings, rec.events, strict=True)
                               if e == "static"])
    lost = float(np.mean((static_support < n_min).any(axis=1))) if len(static_support) else 1.0
    if lost > 0.5:
        raise RuntimeError(ERR_CONTACT_LOST.format(what="static hold", frac=lost, n_min=n_min))

    # 4. unloads (liftoff): slip events
    for k in range(cfg.unloads):
        prompter.ask("remove_support", f"Step 4/5 (unload {k + 1}/{cfg.unloads}): REMOVE the support now, in one "
                     "quick move, then keep your hands off (catch the object if it slides out).")
        rec.ep += 1
        rec.run(cfg.unload_window_s, "liftoff", f"unload {k + 1}", slip_until=cfg.slip_window_s)
        prompter.ask("replace_support", "Put the support back under the object (touching it, not lifting it).")
        rec.ep += 1
        rec.run(min(1.0, cfg.unload_window_s), "static", "re-settle")

    # 5. presses (load decreases): CoP release events
    for k in range(cfg.presses):
        prompter.ask("remove_support", f"Step 5/5 (press {k + 1}/{cfg.presses}): remove the support so that the "
                     "grip carries the object.")
        rec.ep += 1
        rec.run(1.0, "liftoff", "carry")
        prompter.ask("press", "PRESS the object gently upwards from below and keep pressing.")
        rec.run(cfg.press_window_s, "release", f"press {k + 1}")
        prompter.ask("end_press", "Let go of the object and put the support back under it.")
        rec.run(0.5, "static", "re-settle")

    prompter.ask("done", "Recording done. Hold the object: the gripper will open.")
    grip.update(stroke=env.stroke_range[1], effort=0.0)
    for _ in range(int(env.control_hz)):
        env.step(hold())
    return CalibrationRecording.from_readings(rec.readings, rec.events, rec.slip, params, episode=rec.episode,
                                              noise=floors)


def write_calibration(recording: CalibrationRecording, base: ReflexParams, out: Path,
                      say: Callable[[str], None] = print) -> dict:
    """Thresholds and report from ``recording`` with the Phase 1 writer (same code as the simulated runs)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    recording.save(out / "recording.npz")
    try:
        from tactilereflex_gym.experiments.phase1_calibration import calibrate_and_write
    except ImportError:  # the Phase 1 module is not in this build: same core code, without its extras
        from tactilereflex_gym.reflex.calibration import calibrate_thresholds

        result = calibrate_thresholds(recording, base=base)
        paths = result.write(out)
    else:
        paths = calibrate_and_write(recording, base=base, out=out)
    say(f"calibration written to {out}: " + ", ".join(str(p) for p in (paths or {}).values()))
    return paths


def add_real_calibration_args(p: argparse.ArgumentParser) -> None:
    """Options of ``calibrate --real`` (for cli/calibrate.py)."""
    g = p.add_argument_group("real robot (--real)")
    g.add_argument("--can", default="can0", help="CAN interface (default can0)")
    g.add_argument("--left-camera", default="0", help="left tactile camera: index, /dev/videoN or video file")
    g.add_argument("--right-camera", default="1", help="right tactile camera")
    g.add_argument("--tactile-size", type=int, nargs=2, default=(480, 640), metavar=("H", "W"))
    g.add_argument("--static-s", type=float, default=120.0, help="static hold duration (s)")
    g.add_argument("--unloads", type=int, default=3, help="support removals (slip events)")
    g.add_argument("--presses", type=int, default=2, help="presses from below (load decreases)")
    g.add_argument("--effort", type=float, default=None, help="holding effort (counts; default e_init)")
    g.add_argument("--base-params", default=None, help="preset or parameters file for everything not calibrated")
    g.add_argument("--dry-run", action="store_true",
                   help="run the protocol against the simulated Piper with scripted prompts (no hardware)")


def _arg(args: Any, name: str, default: Any) -> Any:
    value = getattr(args, name, None)
    return default if value is None else value


def run_real_calibration(args: argparse.Namespace, prompter: Prompter | None = None,
                         say: Callable[[str], None] = print) -> int:
    """Entry point of ``tactilereflex calibrate --real``; returns the exit code."""
    from tactilereflex_gym.envs.piper_env import PiperEnv

    out = Path(_arg(args, "out", "results/calibration_real"))
    base = ReflexParams.resolve(_arg(args, "base_params", None) or ReflexParams())
    cfg = ProtocolConfig(static_s=float(_arg(args, "static_s", 120.0)), unloads=int(_arg(args, "unloads", 3)),
                         presses=int(_arg(args, "presses", 2)), effort=getattr(args, "effort", None))
    size = tuple(_arg(args, "tactile_size", (480, 640)))
    node = None
    if getattr(args, "dry_run", False):
        env, node, scene = _dry_run_env(size, float(_arg(args, "control_hz", 12.0)))
        prompter = prompter or ScenePrompter(scene, say)
        cfg.effort = cfg.effort if cfg.effort is not None else 1500.0
    else:
        env = PiperEnv(can_channel=_arg(args, "can", "can0"), can_bustype="socketcan",
                       cameras=(_arg(args, "left_camera", "0"), _arg(args, "right_camera", "1")),
                       tactile_size=size, control_hz=float(_arg(args, "control_hz", 12.0)), max_episode_s=3600.0)
        prompter = prompter or ConsolePrompter()
    try:
        with env:
            env.reset()
            recording = record_protocol(env, base, prompter, cfg, say=say)
        write_calibration(recording, base, out, say=say)
    finally:
        if node is not None:
            node.stop()
    return 0


class ScenePrompter:
    """Answers the prompts by acting on a :class:`SyntheticGraspScene` (dry runs and tests)."""

    def __init__(self, scene, say: Callable[[str], None] = print, press_n: float = 0.4) -> None:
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
            self.scene.press(self.press_n)
        elif step == "end_press":
            self.scene.press(0.0)
            self.scene.support()


def _dry_run_env(size: tuple[int, int], control_hz: float):
    from tactilereflex_gym.envs.piper_env import DEFAULT_HOME, PiperEnv
    from tactilereflex_gym.hardware.frames import RenderedSource
    from tactilereflex_gym.hardware.grasp_scene import SyntheticGraspScene
    from tactilereflex_gym.hardware.sim_node import SimulatedPiperNode

    channel = f"tactilereflex-calib-{uuid.uuid4().hex[:8]}"
    node = SimulatedPiperNode(channel, initial_q=np.asarray(DEFAULT_HOME)).start()
    scene = SyntheticGraspScene(node, shape=size, seed=0)
    cams = (RenderedSource("left", scene.render_left), RenderedSource("right", scene.render_right))
    try:
        env = PiperEnv(can_channel=channel, can_bustype="virtual", cameras=cams, tactile_size=size,
                       control_hz=control_hz, max_episode_s=3600.0)
    except Exception:
        node.stop()
        raise
    return env, node, scene
