"""The stress suite's conditions: what each one changes against the paper's protocols.

Every condition is the paper's Phase 2 (``GraspPerturb-v0``, hold policy) or Phase 3 (``Pour-v0``,
the shipped demonstration replayed) with one stress applied; the learned-policy conditions replace
the replay with a policy bundle. Values are the issue's (#18); docs/experiments.md lists them.
"""

from __future__ import annotations

from dataclasses import dataclass

POLICIES = ("hold", "demo", "ppo", "bc")
ERR_UNKNOWN_CONDITION = "unknown stress condition(s) {bad}: choose from {choices}"


@dataclass(frozen=True)
class StressCondition:
    """One stress: a protocol and the perturbation laid over it."""

    name: str
    description: str
    protocol: str = "pour"
    """``"perturb"`` (Phase 2: GraspPerturb-v0 held at e_init) or ``"pour"`` (Phase 3)."""
    cup: str = "soft"
    volume_ml: float = 45.0
    speed: float = 1.0
    """Replay speed of the demonstration (1 = as recorded)."""
    jitter_rad: float = 0.0
    """Stationary std of Ornstein-Uhlenbeck noise on the six joint targets (rad), from the first
    step the reflex holds the cup on."""
    jitter_tau_s: float = 0.5
    """Correlation time of that noise (s): the demonstrations' DART noise (docs/learning.md)."""
    jitter_from_phase: str | None = None
    """Start the jitter at this phase of the pour's timeline instead (``"carry"``: the cup is off
    its support and in the air), so the grip alone holds the cup while the arm shakes it."""
    grasp_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The cup's grasp point off the gripper centre (m, world), as ``SimWorld(grasp_offset=)``."""
    wrist_roll_rad: float = 0.0
    """Constant offset on joint 6 (the wrist roll about the approach axis): the pads meet the cup tilted."""
    sensor_noise_factor: float = 1.0
    """Multiplier of the tactile model's pixel noise and gain flicker."""
    light_drift_grey: float = 0.0
    """Brightness drift of the tactile frames over the episode (grey levels, stress_envs)."""
    policy: str = "demo"
    """``hold`` (Phase 2), ``demo`` (replay), ``ppo`` / ``bc`` (a learned policy bundle)."""

    @property
    def needs_bundle(self) -> bool:
        return self.policy in ("ppo", "bc")


CONDITIONS: tuple[StressCondition, ...] = (
    StressCondition("phase2", "Phase 2 protocol: grasp, liftoff, pull, press-release, push (soft cup)",
                    protocol="perturb", volume_ml=0.0, policy="hold"),
    StressCondition("pour45", "Phase 3 protocol: the demonstration at 45 ml"),
    StressCondition("pour90", "Phase 3 protocol: the demonstration at 90 ml", volume_ml=90.0),
    StressCondition("jitter0.01", "arm jitter: OU noise 0.01 rad on the joint targets", jitter_rad=0.01),
    StressCondition("jitter0.025", "arm jitter: OU noise 0.025 rad on the joint targets", jitter_rad=0.025),
    StressCondition("jitter0.05", "arm jitter: OU noise 0.05 rad on the joint targets", jitter_rad=0.05),
    StressCondition("carry0.05", "arm jitter 0.05 rad from the carry on (the cup lifted off its support)",
                    jitter_rad=0.05, jitter_from_phase="carry"),
    StressCondition("speed1.5", "replay at 1.5x speed", speed=1.5),
    StressCondition("speed2", "replay at 2x speed", speed=2.0),
    StressCondition("vol30", "30 ml", volume_ml=30.0),
    StressCondition("vol60", "60 ml", volume_ml=60.0),
    StressCondition("vol120", "120 ml", volume_ml=120.0),
    StressCondition("hard45", "hard cup, 45 ml", cup="hard"),
    StressCondition("offcentre", "grasp 8 mm above the cup's grasp point", grasp_offset_m=(0.0, 0.0, 0.008)),
    StressCondition("tilted", "grasp rolled 0.2 rad about the approach axis", wrist_roll_rad=0.2),
    StressCondition("noise2x", "doubled tactile pixel noise and gain flicker", sensor_noise_factor=2.0),
    StressCondition("lightdrift", "tactile lighting drift of 20 grey levels over the pour", light_drift_grey=20.0),
    StressCondition("ppo", "a PPO checkpoint, sampled actions (the learner as it explores)", policy="ppo"),
    StressCondition("bc", "a behaviour-cloning clone (BC bundle)", policy="bc"),
)
CONDITION_NAMES = tuple(c.name for c in CONDITIONS)


def condition(name: str) -> StressCondition:
    """The condition called ``name`` (``ValueError`` naming the choices otherwise)."""
    for c in CONDITIONS:
        if c.name == name:
            return c
    raise ValueError(ERR_UNKNOWN_CONDITION.format(bad=[name], choices=list(CONDITION_NAMES)))
