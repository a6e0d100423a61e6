"""Seeded disturbance timelines: external forces on the cup and removal of the support block.

A press is a downward force on the cup's rim (added load); its release is the end of that force
(a load decrease). Pulls, pushes and presses ramp in and out smoothly (raised cosine) over
``RAMP_S`` so the cup is loaded like by a hand, not hit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

RAMP_S = 0.15
"""Rise/fall time of a disturbance force (s)."""


@dataclass
class ForceEvent:
    t0: float
    t1: float
    force: tuple[float, float, float]
    """World-frame force at full strength (N)."""
    point: tuple[float, float, float]
    """Application point in the cup frame (m)."""
    event: str
    release_label: bool = False
    """Label the ramp-down (and RELEASE_S after it) as ``"release"`` (press-release events)."""


RELEASE_S = 0.5


@dataclass
class Protocol:
    """Timeline of one episode; callable as ``SimWorld.external_force``."""

    events: list[ForceEvent] = field(default_factory=list)
    liftoff_at: float | None = None
    labels: list[tuple[float, float, str]] = field(default_factory=list)

    def __call__(self, t: float):
        total = np.zeros(3)
        torque_point = None
        for ev in self.events:
            s = _envelope(t, ev.t0, ev.t1)
            if s > 0.0:
                total += s * np.asarray(ev.force)
                torque_point = ev.point
        if torque_point is None:
            return None
        return total, np.asarray(torque_point)

    def timeline(self) -> list[tuple[float, float, str]]:
        return list(self.labels)


def _envelope(t: float, t0: float, t1: float) -> float:
    if t <= t0 or t >= t1:
        return 0.0
    r = min(RAMP_S, (t1 - t0) / 2)
    if t < t0 + r:
        return 0.5 - 0.5 * math.cos(math.pi * (t - t0) / r)
    if t > t1 - r:
        return 0.5 - 0.5 * math.cos(math.pi * (t1 - t) / r)
    return 1.0


def _press(t0: float, dur: float, mag: float, height: float, rng: np.random.Generator) -> ForceEvent:
    ang = rng.uniform(0, 2 * math.pi)
    return ForceEvent(t0, t0 + dur, (0.0, 0.0, -mag), (0.02 * math.cos(ang), 0.02 * math.sin(ang), height),
                      "press", release_label=True)


def _label_events(events: list[ForceEvent]) -> list[tuple[float, float, str]]:
    out = []
    for ev in events:
        if ev.release_label:
            out.append((ev.t0, ev.t1 - RAMP_S, ev.event))
            out.append((ev.t1 - RAMP_S, ev.t1 + RELEASE_S, "release"))
        else:
            out.append((ev.t0, ev.t1, ev.event))
    return out


def grasp_perturb_protocol(rng: np.random.Generator, scale: float, cup_height: float) -> Protocol:
    """Paper Phase 2: grasp -> liftoff -> pull downward -> press-release -> push sideways."""
    j = lambda: rng.uniform(-0.2, 0.2)  # noqa: E731  (start-time jitter, s)
    liftoff = 3.0 + j()
    pull_t = 5.0 + j()
    press_t = 7.5 + j()
    push_t = 10.0 + j()
    events = [
        ForceEvent(pull_t, pull_t + rng.uniform(1.0, 1.5), (0.0, 0.0, -scale * rng.uniform(0.6, 1.2)),
                   (0.0, 0.0, 0.0), "pull"),
        _press(press_t, rng.uniform(1.0, 1.5), scale * rng.uniform(0.5, 1.0), cup_height, rng),
        ForceEvent(push_t, push_t + rng.uniform(0.8, 1.2),
                   (scale * rng.choice([-1.0, 1.0]) * rng.uniform(0.4, 0.8), 0.0, 0.0),
                   (0.0, 0.0, cup_height), "push"),
    ]
    labels = [(liftoff, liftoff + 1.0, "liftoff")] + _label_events(events)
    return Protocol(events, liftoff, sorted(labels))


def calibration_protocol(
    rng: np.random.Generator, static_hold_s: float, cup_height: float, n_push: int = 6, n_press: int = 4,
    grasp_s: float = 2.5,
) -> Protocol:
    """Paper Phase 1: static hold (~2 min), liftoff (support unloaded), pushes, press-releases."""
    t = grasp_s
    labels = [(t, t + static_hold_s, "static")]
    t += static_hold_s
    liftoff = t
    labels.append((t, t + 1.0, "liftoff"))
    t += 2.5
    events = []
    for _ in range(n_push):
        ang = rng.uniform(0, 2 * math.pi)
        mag = rng.uniform(0.3, 0.9)
        dur = rng.uniform(0.5, 1.0)
        events.append(ForceEvent(t, t + dur, (mag * math.cos(ang), 0.0, mag * math.sin(ang)),
                                 (0.0, 0.0, cup_height), "push"))
        t += dur + rng.uniform(1.0, 1.5)
    for _ in range(n_press):
        dur = rng.uniform(0.8, 1.2)
        events.append(_press(t, dur, rng.uniform(0.4, 1.0), cup_height, rng))
        t += dur + RELEASE_S + rng.uniform(1.0, 1.5)
    labels += _label_events(events)
    return Protocol(events, liftoff, sorted(labels))


def protocol_end(p: Protocol) -> float:
    ends = [t1 for _, t1, _ in p.labels]
    return max(ends, default=0.0) + 1.0
