"""Per-step safety cost and the layer's correction, for constrained RL and audits.

The reflex wrapper adds to every step's ``info``:

* ``info["cost"]``: a float >= 0 in the safety-gymnasium convention (the cost of this step, summed
  over its terms; constrained-RL code reads ``info["cost"]``), ``info["cost_terms"]`` the terms
  (each 0 or 1) and ``info["cost_source"]`` which signals defined them;
* ``info["correction"]``: the policy's gripper command, the command sent, and their difference.

Terms, defined from damage precursors:

=========  ===========================================  ==========================================
term       simulation (privileged, ``"privileged"``)     real robot (tactile proxies, ``"tactile"``)
=========  ===========================================  ==========================================
force      a pad's normal force >= the wall's yield      F_n EMA max > F_lim, or (when calibrated)
           force (plastic flow starts; rigid cups: 0)    the measured effort over e_lim
slip       the cup moves against a touching pad faster   eq. (7) slip on either sensor
           than the simulator's slip speed
contact    holding (HOLDING / FROZEN) without both pads  holding without dual tactile contact
           touching, or the cup dropped
=========  ===========================================  ==========================================

The tactile proxies are what the reflex itself sees, so on the robot the cost shares the reflex's
blind spots (an off-centre contact reads low F_n; inertial shear reads as slip): it is a proxy
for the physical cost, not a measurement of it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np

COST_TERMS = ("force", "slip", "contact")
SOURCE_PRIVILEGED = "privileged"
SOURCE_TACTILE = "tactile"
_HOLD_STATES = ("HOLDING", "FROZEN")


def yield_force_of(env: Any) -> float | None:
    """The held cup's wall yield force (N) when the env is a simulation that knows it, else None."""
    spec = getattr(getattr(getattr(env, "unwrapped", env), "world", None), "spec", None)
    value = getattr(spec, "yield_force", None)
    return None if value is None else float(value)


def privileged_cost_terms(info: Mapping[str, Any], record: Mapping[str, Any], yield_force: float) -> dict[str, float]:
    """Cost terms from the simulator's privileged state (``info`` of a MuJoCo env step)."""
    pads = np.asarray(info.get("pad_normal_force", (0.0, 0.0)), float)
    touch = np.asarray(info.get("pad_contact", (True, True)), bool)
    holding = record.get("state") in _HOLD_STATES
    force = yield_force > 0 and bool(np.nanmax(pads, initial=0.0) >= yield_force)
    contact = bool(info.get("dropped")) or (holding and not bool(touch.all()))
    return {"force": float(force), "slip": float(bool(info.get("slip"))), "contact": float(contact)}


def tactile_cost_terms(record: Mapping[str, Any], f_lim: float, e_lim: float | None) -> dict[str, float]:
    """Cost terms from the reflex's own sensing (``info["reflex"]``): the real robot's proxy."""
    prox = record.get("proxies") or {}
    fn = prox.get("fn_ema_max")
    measured = record.get("measured") or (math.nan, math.nan)
    effort = abs(float(measured[1])) if len(measured) > 1 else math.nan
    force = (fn is not None and math.isfinite(fn) and fn > f_lim) or (
        e_lim is not None and math.isfinite(effort) and effort > e_lim
    )
    holding = record.get("state") in _HOLD_STATES
    contact = holding and not bool(prox.get("dual_contact"))
    return {"force": float(force), "slip": float(any(record.get("slip") or ())), "contact": float(contact)}


def correction(record: Mapping[str, Any]) -> dict[str, tuple[float, float]]:
    """What the layer did this step: the policy's (stroke, effort), the sent one, sent - policy."""
    policy = tuple(float(v) for v in record.get("policy_cmd", (math.nan, math.nan)))
    sent = tuple(float(v) for v in record.get("sent_cmd", (math.nan, math.nan)))
    return {"policy": policy, "sent": sent, "delta": (sent[0] - policy[0], sent[1] - policy[1])}


def add_safety_info(info: dict[str, Any], record: Mapping[str, Any], yield_force: float | None,
                    f_lim: float, e_lim: float | None) -> dict[str, Any]:
    """``info`` with ``cost``, ``cost_terms``, ``cost_source`` and ``correction`` added (in place)."""
    if yield_force is not None and "pad_normal_force" in info:
        terms, source = privileged_cost_terms(info, record, yield_force), SOURCE_PRIVILEGED
    else:
        terms, source = tactile_cost_terms(record, f_lim, e_lim), SOURCE_TACTILE
    info["cost_terms"] = terms
    info["cost"] = float(sum(terms.values()))
    info["cost_source"] = source
    info["correction"] = correction(record)
    return info


ERR_PENALTY = "cost penalty={value!r} must be a finite number >= 0 (reward units per unit of cost)"


class CostPenaltyWrapper(gymnasium.Wrapper):
    """Cost-penalised reward for unconstrained RL: ``reward - penalty * info["cost"]``.

    Put it outside a :class:`~tactilereflex_gym.wrappers.TactileReflexWrapper` (which writes
    ``info["cost"]``); the unpenalised reward stays in ``info["reward_unpenalised"]``. A Lagrangian
    method would adapt ``penalty``; a fixed one is the simplest constrained-RL baseline.
    """

    def __init__(self, env: gymnasium.Env, penalty: float) -> None:
        if isinstance(penalty, bool) or not isinstance(penalty, (int, float)) or not math.isfinite(penalty) or penalty < 0:
            raise ValueError(ERR_PENALTY.format(value=penalty))
        super().__init__(env)
        self.penalty = float(penalty)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        info["reward_unpenalised"] = float(reward)
        return obs, float(reward) - self.penalty * float(info.get("cost", 0.0)), terminated, truncated, info
