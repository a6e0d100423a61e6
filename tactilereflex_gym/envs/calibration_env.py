"""``TactileReflex/CalibrationProtocol-v0``: paper Phase 1 protocol for threshold calibration."""

from __future__ import annotations

import math

from tactilereflex_gym.envs.grasp_perturb_env import GraspPerturbEnv
from tactilereflex_gym.sim.protocol import calibration_protocol, protocol_end

ERR_HOLD = "static_hold_s={value!r} must be a finite number of seconds in [1, 600]"


class CalibrationProtocolEnv(GraspPerturbEnv):
    """Static hold (``static_hold_s``), liftoff by unloading the support, pushes and press-releases,
    each labelled in ``info["event"]``; ``info["slip_true"]`` is the privileged slip label."""

    def __init__(self, cup="soft", static_hold_s: float = 120.0, **kwargs) -> None:
        if not (isinstance(static_hold_s, (int, float)) and math.isfinite(static_hold_s) and 1 <= static_hold_s <= 600):
            raise ValueError(ERR_HOLD.format(value=static_hold_s))
        self.static_hold_s = float(static_hold_s)
        kwargs.setdefault("volume_ml", 0.0)
        super().__init__(cup=cup, **kwargs)
        self._init_kwargs["static_hold_s"] = static_hold_s

    def _on_reset(self) -> None:
        self.protocol = calibration_protocol(self.np_random, self.static_hold_s, self.world.spec.height)
        self.world.external_force = self.protocol
        self.episode_s = protocol_end(self.protocol) if self._init_kwargs["episode_s"] is None else self.episode_s
