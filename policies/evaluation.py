"""Run any policy (``reset``/``act(obs, info)``) for a few seeded episodes on the deploy env."""

from __future__ import annotations

from typing import Any

from tactilereflex_gym.contract import episode_success, success_rate

from .learning_env import LearningEnvConfig, make_deploy_env

ERR_EPISODES = "n_episodes must be a positive integer; got {n!r}"


def evaluate_policy(
    policy: Any, cfg: LearningEnvConfig, n_episodes: int = 5, seed: int = 0, max_steps: int = 10_000
) -> dict[str, Any]:
    """Success rate, deformations and drops of ``policy`` behind the reflex as ``cfg`` says.

    An episode whose success the env cannot know (``info["is_success"]`` None, a real episode
    nobody labelled) has ``success`` None; ``success_rate`` is over the known ones (NaN if none),
    ``unlabelled`` counts the others."""
    if not isinstance(n_episodes, int) or n_episodes < 1:
        raise ValueError(ERR_EPISODES.format(n=n_episodes))
    env = make_deploy_env(cfg)
    rows = []
    try:
        for ep in range(n_episodes):
            obs, info = env.reset(seed=seed + ep)
            policy.reset(seed=seed + ep)
            ret, steps, done = 0.0, 0, False
            while not done and steps < max_steps:
                obs, reward, terminated, truncated, info = env.step(policy.act(obs, info))
                ret += float(reward)
                steps += 1
                done = terminated or truncated
            reflex = info.get("reflex") or {}
            rows.append(
                {
                    "seed": seed + ep,
                    "success": episode_success(info),
                    "deformed": bool(info.get("deformed", False)),
                    "dropped": bool(info.get("dropped", False)),
                    "return": ret,
                    "steps": steps,
                    "water_poured_ml": float(info.get("water_poured_ml", 0.0) or 0.0),
                    "permanent_set_mm": float(info.get("permanent_set_mm", 0.0) or 0.0),
                    "n_slip": int(reflex.get("n_slip", 0) or 0),
                    "n_protect": int(reflex.get("n_protect", 0) or 0),
                }
            )
    finally:
        env.close()
    return {
        "episodes": rows,
        "success_rate": success_rate(r["success"] for r in rows),
        "unlabelled": sum(r["success"] is None for r in rows),
        "deformed": int(sum(r["deformed"] for r in rows)),
        "dropped": int(sum(r["dropped"] for r in rows)),
    }
