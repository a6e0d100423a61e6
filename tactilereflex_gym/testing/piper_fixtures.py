"""Helpers for tests of the hardware stack: unique virtual channels and leak checks."""

from __future__ import annotations

import itertools
import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

from tactilereflex_gym.hardware.watchdog import WatchdogConfig

_counter = itertools.count()
CHANNEL_PREFIX = "trtest"
RELAXED_LIVENESS = WatchdogConfig(stale_s=1.0, camera_stale_s=1.0, camera_frozen_s=1.0, frozen_feedback_s=1.0)
"""Liveness limits for tests whose subject is not timing: a starved thread on a loaded 2-core CI
machine must not end the episode early (every other check stays as in production)."""


def unique_channel(tag: str = "") -> str:
    """A virtual CAN channel name no other test uses (piper_sdk keeps one singleton per name)."""
    return f"{CHANNEL_PREFIX}-{os.getpid()}-{next(_counter)}{'-' + tag if tag else ''}"


def live_threads() -> set[threading.Thread]:
    return {t for t in threading.enumerate() if t.is_alive()}


def leaked_threads(before: set[threading.Thread], timeout: float = 2.0) -> list[str]:
    """Names of threads started since ``before`` that are still alive after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        extra = [t.name for t in live_threads() - before]
        if not extra or time.monotonic() > deadline:
            return extra
        time.sleep(0.02)


def sdk_singletons(prefix: str = CHANNEL_PREFIX) -> list[str]:
    """Channels of piper_sdk singletons still registered whose name starts with ``prefix``."""
    from piper_sdk import C_PiperInterface_V2

    return [k for k in C_PiperInterface_V2._instances if str(k).startswith(prefix)]


@contextmanager
def simulated_env(tactile_size: tuple[int, int] = (120, 160), seed: int = 0, fps: float = 30.0,
                  scene_kwargs: dict | None = None, node_kwargs: dict | None = None,
                  **env_kwargs) -> Iterator[tuple]:
    """(PiperEnv, SimulatedPiperNode, SyntheticGraspScene) on a fresh virtual channel; all closed after."""
    import numpy as np

    from tactilereflex_gym.contract import PIPER_HOME_QPOS
    from tactilereflex_gym.envs.piper_env import PiperEnv
    from tactilereflex_gym.hardware.frames import RenderedSource
    from tactilereflex_gym.testing.grasp_scene import SyntheticGraspScene
    from tactilereflex_gym.testing.sim_node import SimulatedPiperNode

    ch = unique_channel("env")
    node = SimulatedPiperNode(ch, initial_q=np.asarray(PIPER_HOME_QPOS), **(node_kwargs or {})).start()
    env = None
    try:
        scene = SyntheticGraspScene(node, shape=tactile_size, seed=seed, **(scene_kwargs or {}))
        cams = (RenderedSource("left", scene.render_left, fps=fps), RenderedSource("right", scene.render_right, fps=fps))
        env = PiperEnv(can_channel=ch, can_bustype="virtual", cameras=cams, tactile_size=tactile_size, **env_kwargs)
        yield env, node, scene
    finally:
        if env is not None:
            env.close()
        node.stop()
