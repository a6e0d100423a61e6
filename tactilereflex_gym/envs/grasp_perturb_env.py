"""``TactileReflex/GraspPerturb-v0``: paper Phase 2 (grasp, liftoff, pull, press-release, push)."""

from __future__ import annotations

import math

from tactilereflex_gym.envs.sim_base import TactileReflexSimEnv
from tactilereflex_gym.sim.protocol import (
    GRASP_PERTURB_HOLD_S,
    Protocol,
    grasp_perturb_protocol,
    protocol_end,
)

ERR_SCALE = "perturbation_scale={value!r} must be a finite number in [0, 5]"


class GraspPerturbEnv(TactileReflexSimEnv):
    """The arm stays at its home pose (the arm part of the action is ignored); the policy or the
    reflex closes the gripper; a seeded timeline removes the support and applies external forces.
    Success (paper Phase 2): the cup is neither dropped nor irreversibly deformed."""

    def __init__(self, cup="soft", perturbation_scale: float = 1.0, volume_ml: float = 0.0, **kwargs) -> None:
        if not (isinstance(perturbation_scale, (int, float)) and math.isfinite(perturbation_scale)
                and 0 <= perturbation_scale <= 5):
            raise ValueError(ERR_SCALE.format(value=perturbation_scale))
        self.perturbation_scale = float(perturbation_scale)
        super().__init__(cup=cup, volume_ml=volume_ml, **kwargs)
        self._init_kwargs["perturbation_scale"] = perturbation_scale
        self.protocol = Protocol()

    def _on_reset(self) -> None:
        self.protocol = grasp_perturb_protocol(self.np_random, self.perturbation_scale, self.world.spec.height)
        self.world.external_force = self.protocol
        self.episode_s = protocol_end(self.protocol, GRASP_PERTURB_HOLD_S) if self._init_kwargs["episode_s"] is None else self.episode_s

    def timeline(self):
        return self.protocol.timeline()

    def _before_step(self, t: float) -> None:
        if self.protocol.liftoff_at is not None and t + 1e-9 >= self.protocol.liftoff_at:
            self.world.remove_support()

    def _arm_target_from(self, arm):
        return self.world.arm_target

    def _success(self, state: dict) -> bool:
        return bool(not state["dropped"] and not state["deformed"] and not state["physics_unstable"])

    def _extra_state(self) -> dict:
        return {"protocol": self.protocol, "episode_s": self.episode_s}

    def _set_extra_state(self, st: dict) -> None:
        self.protocol = st["protocol"]
        self.episode_s = st["episode_s"]
        self.world.external_force = self.protocol
