"""``tactilereflex real --dry-run``: the full real-robot stack on a laptop, no hardware.

piper_sdk talks over python-can's virtual bus to :class:`SimulatedPiperNode`; two threaded frame
sources render a :class:`SyntheticGraspScene`; :class:`PiperEnv` with its watchdog runs beneath the
:class:`tactilereflex_gym.wrappers.TactileReflexWrapper`. A scripted policy opens, grasps at the nominal effort, lifts
(the object's weight comes on the grip) and holds; the session ends by itself and reports.
"""

from __future__ import annotations

import logging
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from tactilereflex_gym.apps.real_options import DRY_RUN_RESOLUTION
from tactilereflex_gym.envs.piper_config import PiperConfig
from tactilereflex_gym.envs.piper_env import PiperEnv
from tactilereflex_gym.hardware.frames import RenderedSource
from tactilereflex_gym.testing.grasp_scene import SyntheticGraspScene
from tactilereflex_gym.testing.sim_node import SimulatedPiperNode

log = logging.getLogger(__name__)

DRY_RUN_CONFIG = PiperConfig(tactile_size=DRY_RUN_RESOLUTION[::-1])
"""The dry run's robot: the defaults at the synthetic sensors' frame size (CAN and cameras are replaced)."""
DRY_RUN_PARAMS = f"calibrated_dry_run_{DRY_RUN_RESOLUTION[0]}x{DRY_RUN_RESOLUTION[1]}.json"
"""Shipped calibration of the dry run's synthetic sensors (``tactilereflex_gym/data``), written by the
real-robot protocol on the simulated Piper at the dry run's frame size: ``make dry-run-calibration``."""


def dry_run_params_path() -> Path:
    """Path of the shipped dry-run calibration (:data:`DRY_RUN_PARAMS`)."""
    return Path(str(resources.files("tactilereflex_gym") / "data" / DRY_RUN_PARAMS))


@contextmanager
def simulated_piper(config: PiperConfig = DRY_RUN_CONFIG, mass_kg: float = 0.1, seed: int = 0,
                    fps: float = 30.0, tag: str = "dry") -> Iterator[tuple[PiperEnv, SyntheticGraspScene]]:
    """A :class:`PiperEnv` made from ``config`` on a :class:`SimulatedPiperNode` (fresh virtual CAN
    channel) with two cameras rendering a :class:`SyntheticGraspScene`; env and node closed after."""
    channel = f"tactilereflex-{tag}-{uuid.uuid4().hex[:8]}"
    node = SimulatedPiperNode(channel, initial_q=np.asarray(config.home_qpos)).start()
    env = None
    try:
        scene = SyntheticGraspScene(node, shape=config.tactile_size, seed=seed, mass_kg=mass_kg)
        cams = (RenderedSource("left", scene.render_left, fps=fps), RenderedSource("right", scene.render_right, fps=fps))
        env = PiperEnv(config.replace(can_channel=channel, can_bustype="virtual", cameras=cams))
        yield env, scene
    finally:
        if env is not None:
            env.close()  # idempotent: a wrapper may have closed it already
        node.stop()


@dataclass
class DryRunReport:
    steps: int = 0
    duration_s: float = 0.0
    states: list[tuple[float, str]] = field(default_factory=list)
    """(time, reflex state) at every state change."""
    fired: dict[str, int] = field(default_factory=dict)
    effort_min: float = float("nan")
    effort_max: float = float("nan")
    slide_mm: float = 0.0
    dropped: bool = False
    fault: str | None = None
    loop_overruns: int = 0
    params_source: str = ""
    reflex: bool = True

    @property
    def held(self) -> bool:
        return bool(not self.dropped and any(s == "HOLDING" for _, s in self.states))

    def lines(self) -> list[str]:
        out = [f"dry run: {self.steps} steps in {self.duration_s:.1f} s, reflex {'on' if self.reflex else 'off'}, "
               f"parameters: {self.params_source}"]
        out += [f"  t={t:5.2f} s  reflex -> {s}" for t, s in self.states]
        fired = ", ".join(f"{k} x{v}" for k, v in sorted(self.fired.items())) or "none"
        out.append(f"  channels fired: {fired}")
        out.append(f"  sent effort range: {self.effort_min:.0f} .. {self.effort_max:.0f} counts")
        out.append(f"  object slide: {self.slide_mm:.2f} mm, dropped: {self.dropped}")
        out.append(f"  watchdog fault: {self.fault or 'none'}; control loop overruns: {self.loop_overruns}")
        out.append(f"  result: {'grasp held' if self.held else 'grasp NOT held'}")
        return out


def scripted_action(t: float, grasp_s: float, e_nominal: float, home: np.ndarray, lift_s: float) -> np.ndarray:
    """Open until ``grasp_s``, then ask to close at ``e_nominal``; from ``lift_s`` raise joint 2 a little."""
    q = home.copy()
    if t >= lift_s:
        q[1] += min(0.1, 0.2 * (t - lift_s))
    stroke, effort = (0.07, 0.0) if t < grasp_s else (0.0, e_nominal)
    return np.concatenate([q, [stroke, effort]]).astype(np.float32)


def run_grasp_session(
    wrapped,
    grasp_s: float = 0.4,
    lift_s: float = 2.0,
    e_nominal: float = 1200.0,
    on_lift: Callable[[], None] | None = None,
    say: Callable[[str], None] = print,
    seed: int | None = None,
) -> DryRunReport:
    """Scripted grasp-lift-hold on a (wrapped) PiperEnv until it truncates or faults."""
    env = wrapped.unwrapped
    report = DryRunReport(reflex=bool(getattr(wrapped, "enabled", False)))
    report.params_source = str(getattr(getattr(wrapped, "params", None), "source", "none"))
    _, info = wrapped.reset(seed=seed)
    home = env.home_qpos
    lifted = False
    last_state = None
    efforts = []
    while True:
        t = info["time"]
        if t >= lift_s and not lifted:
            lifted = True
            say(f"  t={t:5.2f} s  lift")
            if on_lift is not None:
                on_lift()
        _, _, terminated, truncated, info = wrapped.step(scripted_action(t, grasp_s, e_nominal, home, lift_s))
        r = info.get("reflex", {})
        state = r.get("state")
        if state != last_state:
            report.states.append((float(info["time"]), str(state)))
            last_state = state
        for name in r.get("fired", ()) or ():
            report.fired[name] = report.fired.get(name, 0) + 1
        sent = r.get("sent_cmd")
        if sent is not None:
            efforts.append(float(sent[1]))
        report.steps += 1
        if terminated or truncated:
            break
    report.duration_s = float(info["time"])
    report.fault = info["reason"]
    report.loop_overruns = int(info["loop_overruns"])
    if efforts:
        report.effort_min, report.effort_max = min(efforts), max(efforts)
    return report


def run_dry_run(
    config: PiperConfig = DRY_RUN_CONFIG,
    duration_s: float = 5.0,
    params: Any = None,
    reflex: bool = True,
    seed: int = 0,
    grasp_s: float = 0.4,
    lift_s: float = 2.0,
    e_nominal: float = 1200.0,
    mass_kg: float = 0.1,
    say: Callable[[str], None] = print,
) -> DryRunReport:
    """Run one scripted grasp-and-hold session of ``duration_s`` on the simulated Piper made from
    ``config`` (its CAN channel and cameras are replaced); returns what happened.

    ``params``: anything the wrapper takes; None is the shipped dry-run calibration, made at
    :data:`~tactilereflex_gym.apps.real_options.DRY_RUN_RESOLUTION`.
    """
    from tactilereflex_gym.wrappers import TactileReflexWrapper

    if params is None:
        params = dry_run_params_path()
    h, w = config.tactile_size
    with simulated_piper(config.replace(max_episode_s=duration_s), mass_kg=mass_kg, seed=seed) as (env, scene):
        wrapped = TactileReflexWrapper(env, params=params, enabled=reflex)
        try:
            say(f"dry run on virtual CAN channel {env.link.channel}: simulated Piper, synthetic tactile cameras "
                f"{w}x{h}, object {scene.width * 1000:.0f} mm / {mass_kg * 1000:.0f} g")
            report = run_grasp_session(wrapped, grasp_s, lift_s, e_nominal, on_lift=scene.liftoff, say=say,
                                       seed=seed)
        finally:
            wrapped.close()  # the reflex's worker threads, then the env's safe close
        st = scene.state()
        report.slide_mm, report.dropped = st["slide_mm"], st["dropped"]
    for line in report.lines():
        say(line)
    return report
