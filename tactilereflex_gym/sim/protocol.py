"""Seeded disturbance timelines: external forces on the cup and removal of the support block.

The forces stand for a hand acting on the held cup (``ForceEvent.hand``: a compliant fingertip
that advances at a finite speed, so a cup that gives way is not flung out by a constant force);
the world stops applying them once the cup has left the gripper (a hand does not chase a dropped
cup).

A press is a downward force on the cup's rim (added load); its release is the end of that force
(a load decrease). Pulls, pushes and presses ramp in and out smoothly (raised cosine over
``ForceEvent.ramp``) so the cup is loaded like by a hand, not hit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

PULL_RAMP_S = 0.8
"""Rise time of a downward pull (s): a hand tugging the cup gradually."""
PRESS_RAMP_S = 0.3
CALIB_PRESS_S = (3.5, 5.0)
"""Duration range of a Phase 1 press (s): a person pressing on the cup and letting go holds for
seconds (the paper's press-release), long enough for the controller's slow CoP reference
(alpha_bg = 0.02 per frame at 12 Hz, time constant ~4 s) to follow the pressed load."""
CALIB_PUSH_N = (0.5, 2.5)
"""Force range of a Phase 1 push (N, the fingertip's cap): from a light touch to a firm shove at
the rim. The paper's pushes are there to make the cup slip in the grip ("manual pushes add 45 slip
events", S_y 0.201-1.45), so they span the grip's slip limit: the soft hold at 2.5 N per pad
resists about 2 mu F - W = 3.5 N of pure translation and far less as a twist from the rim, so
pushes up to 2.5 N range from no slip to gross slip. (Until Dec 2026: 0.3-0.9 N, which stayed
inside the friction cone: 1 slip event in 36 pushes.)"""
PERTURB_PRESS_S = (3.0, 4.0)
"""Duration range of the Phase 2 press (s), same reasoning as CALIB_PRESS_S."""
PERTURB_PUSH_GAP_S = 1.5
"""Quiet time between the end of the Phase 2 press's release and the sideways push (s)."""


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
    hand: bool = False
    """A fingertip push: a spring-damper (HAND_STIFFNESS, HAND_DAMPING) towards a point that advances
    at HAND_SPEED along ``force`` from where the cup was touched, its force capped at |force|.
    A cup that gives way is pushed only as fast as the finger moves, as with a real hand."""
    ramp: float = 0.15
    """Rise/fall time (s) of the force."""
    anchor: tuple[float, float, float] | None = None
    prev: tuple[float, tuple[float, float, float]] | None = None


RELEASE_S = 0.5
HAND_STIFFNESS = 300.0
"""Fingertip stiffness of a push (N/m)."""
HAND_DAMPING = 3.0
"""Fingertip damping of a push (N*s/m)."""
HAND_SPEED = 0.02
"""Speed of the pushing finger (m/s)."""
PRESS_OFFSET = 0.005
"""Largest distance (m) of a press from the cup axis (a fingertip pressing down near the centre)."""


@dataclass
class Protocol:
    """Timeline of one episode; callable as ``SimWorld.external_force``."""

    events: list[ForceEvent] = field(default_factory=list)
    liftoff_at: float | None = None
    labels: list[tuple[float, float, str]] = field(default_factory=list)

    def active(self, t: float) -> list[tuple[ForceEvent, float]]:
        """Events acting at ``t`` with their envelope in (0, 1]."""
        out = []
        for ev in self.events:
            if ev.t0 < t < ev.t1:  # (the envelope is 0 outside; this runs every few physics steps)
                s = _envelope(t, ev.t0, ev.t1, ev.ramp)
                if s > 0.0:
                    out.append((ev, s))
        return out

    def force_on(self, ev: ForceEvent, s: float, t: float, point_world: np.ndarray) -> np.ndarray:
        """World force (N) of ``ev`` at envelope ``s`` on the cup point now at ``point_world``."""
        f = np.asarray(ev.force, dtype=float)
        if not ev.hand:
            return s * f
        fmax = float(np.linalg.norm(f))
        direction = f / max(fmax, 1e-12)
        if ev.anchor is None:
            ev.anchor = tuple(float(x) for x in point_world)
        vel = np.zeros(3)
        if ev.prev is not None and t > ev.prev[0]:
            vel = (point_world - np.asarray(ev.prev[1])) / (t - ev.prev[0])
        ev.prev = (t, tuple(float(x) for x in point_world))
        target = np.asarray(ev.anchor) + direction * HAND_SPEED * (t - ev.t0)
        force = HAND_STIFFNESS * (target - point_world) + HAND_DAMPING * (direction * HAND_SPEED - vel)
        force = max(0.0, float(force @ direction)) * direction  # a finger only pushes
        n = float(np.linalg.norm(force))
        cap = s * fmax
        return force * (cap / n) if n > cap else force

    def timeline(self) -> list[tuple[float, float, str]]:
        return list(self.labels)


def _envelope(t: float, t0: float, t1: float, ramp: float = 0.15) -> float:
    if t <= t0 or t >= t1:
        return 0.0
    r = min(ramp, (t1 - t0) / 2)
    if t < t0 + r:
        return 0.5 - 0.5 * math.cos(math.pi * (t - t0) / r)
    if t > t1 - r:
        return 0.5 - 0.5 * math.cos(math.pi * (t1 - t) / r)
    return 1.0


def _press(t0: float, dur: float, mag: float, height: float, rng: np.random.Generator) -> ForceEvent:
    ang = rng.uniform(0, 2 * math.pi)
    off = PRESS_OFFSET * rng.uniform(0.0, 1.0)
    return ForceEvent(t0, t0 + dur, (0.0, 0.0, -mag), (off * math.cos(ang), off * math.sin(ang), height),
                      "press", release_label=True, ramp=PRESS_RAMP_S, hand=True)


def _label_events(events: list[ForceEvent]) -> list[tuple[float, float, str]]:
    out = []
    for ev in events:
        if ev.release_label:
            out.append((ev.t0, ev.t1 - ev.ramp, ev.event))
            out.append((ev.t1 - ev.ramp, ev.t1 + RELEASE_S, "release"))
        else:
            out.append((ev.t0, ev.t1, ev.event))
    return out


def grasp_perturb_protocol(rng: np.random.Generator, scale: float, cup_height: float) -> Protocol:
    """Paper Phase 2: grasp -> liftoff -> pull downward -> press-release -> push sideways."""
    j = lambda: rng.uniform(-0.2, 0.2)  # noqa: E731  (start-time jitter, s)
    liftoff = 3.0 + j()
    pull_t = 5.0 + j()
    press_t = 7.5 + j()
    press_dur = rng.uniform(*PERTURB_PRESS_S)
    push_t = press_t + press_dur + RELEASE_S + PERTURB_PUSH_GAP_S + j()
    events = [
        ForceEvent(pull_t, pull_t + rng.uniform(1.8, 2.4), (0.0, 0.0, -scale * rng.uniform(1.2, 2.0)),
                   (0.0, 0.0, 0.0), "pull", ramp=PULL_RAMP_S, hand=True),
        _press(press_t, press_dur, scale * rng.uniform(1.0, 2.0), cup_height, rng),
        ForceEvent(push_t, push_t + rng.uniform(0.8, 1.2),
                   (scale * rng.choice([-1.0, 1.0]) * rng.uniform(0.4, 0.8), 0.0, 0.0),
                   (0.0, 0.0, cup_height), "push", hand=True),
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
        mag = rng.uniform(*CALIB_PUSH_N)
        dur = rng.uniform(0.5, 1.0)
        events.append(ForceEvent(t, t + dur, (mag * math.cos(ang), 0.0, mag * math.sin(ang)),
                                 (0.0, 0.0, cup_height), "push", hand=True))
        t += dur + rng.uniform(1.0, 1.5)
    for _ in range(n_press):
        dur = rng.uniform(*CALIB_PRESS_S)
        events.append(_press(t, dur, rng.uniform(0.4, 1.0), cup_height, rng))
        t += dur + RELEASE_S + rng.uniform(1.0, 1.5)
    labels += _label_events(events)
    return Protocol(events, liftoff, sorted(labels))


def protocol_end(p: Protocol, hold_after_s: float = 1.0) -> float:
    ends = [t1 for _, t1, _ in p.labels]
    return max(ends, default=0.0) + hold_after_s


GRASP_PERTURB_HOLD_S = 6.0
"""Holding after the last disturbance of a Phase 2 trial (s): sustained over-grip shows here."""
