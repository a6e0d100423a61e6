"""Physics and env-step speed of the full scene (prints figures; no assertions).

Run: MUJOCO_GL=egl .venv/bin/python benchmarks/bench_sim.py
"""

import time

import mujoco
import numpy as np

from tactilereflex_gym.envs.grasp_perturb_env import GraspPerturbEnv
from tactilereflex_gym.sim.world import grasped_hold


def main() -> None:
    w = grasped_hold("soft", 45.0)
    m, d = w.model, w.data
    n = 20000
    t = time.perf_counter()
    mujoco.mj_step(m, d, nstep=n)
    print(f"physics step, full scene, grasped cup: {n / (time.perf_counter() - t):,.0f} steps/s")
    env = GraspPerturbEnv(tactile=None)
    env.reset(seed=0)
    a = np.concatenate([env.home_arm_action(), [0.045, 1200.0]]).astype(np.float32)
    k = 120
    t = time.perf_counter()
    for _ in range(k):
        env.step(a)
    print(f"env step (1/12 s, no tactile rendering): {k / (time.perf_counter() - t):,.0f} steps/s")


if __name__ == "__main__":
    main()
