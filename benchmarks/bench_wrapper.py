"""Per-step overhead of TactileReflexWrapper over the bare env (issue 5 speed target).

The wrapped env runs a scripted grasp first; the bare env then replays exactly the actions the
wrapper sent, so both see the same physics and the difference is the wrapper's own cost. For
reference, the reflex core cycle alone (TactileProxies.update + ReflexController.step) is timed on
the frames of the same run. Prints figures; asserts nothing.

    .venv/bin/python benchmarks/bench_wrapper.py                 # synthetic env, 640x480, + MuJoCo if present
    .venv/bin/python benchmarks/bench_wrapper.py --env synthetic --steps 200 --shape 480 640
    .venv/bin/python benchmarks/bench_wrapper.py --env grasp_perturb --shape 120 160 \
        --params tactilereflex_gym/data/calibrated_soft_160x120.json    # the RL resolution
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from tactilereflex_gym.reflex import ReflexController, ReflexParams, TactileProxies  # noqa: E402
from tactilereflex_gym.wrappers import TactileReflexWrapper  # noqa: E402
from tactilereflex_gym.wrappers.synthetic_env import SyntheticGraspEnv  # noqa: E402


def _make(kind: str, shape: tuple[int, int]):
    if kind == "synthetic":
        return SyntheticGraspEnv(frame_shape=shape, duration_s=60.0)
    import gymnasium

    from tactilereflex_gym.envs import register_envs
    from tactilereflex_gym.sim.tactile import TactileConfig

    register_envs()
    h, w = shape
    return gymnasium.make("TactileReflex/GraspPerturb-v0", cup="soft", disable_env_checker=True,
                          tactile=TactileConfig(width=w, height=h))


def _ms(samples: list[float]) -> str:
    return (
        f"median {1e3 * statistics.median(samples):7.2f} ms  mean {1e3 * statistics.fmean(samples):7.2f} ms"
    )


def _time_proxies(env: TactileReflexWrapper) -> list[float]:
    """Time the supervisor's own TactileProxies.update calls (instance attribute shim, benchmark only)."""
    samples: list[float] = []
    proxies = env.supervisor.proxies
    update = proxies.update

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        out = update(*args, **kwargs)
        samples.append(time.perf_counter() - t0)
        return out

    proxies.update = timed
    return samples


def bench(kind: str, params: ReflexParams, steps: int, shape: tuple[int, int], seed: int) -> None:
    # lockstep: each wrapped step is followed by the bare twin stepping the action the wrapper sent,
    # so that load from other processes hits both alike
    env = TactileReflexWrapper(_make(kind, shape), params=params, channels="D")
    bare = _make(kind, shape)
    obs, _ = env.reset(seed=seed)
    bare.reset(seed=seed)
    in_situ = _time_proxies(env)
    arm = np.asarray(obs["arm_qpos"], np.float32).copy()
    wrapped_t, bare_t, frames, measured, states = [], [], [], [], []
    for k in range(steps):
        a = np.concatenate([arm, np.float32([0.07 if k < 3 else 0.0, params.e_init])])
        frames.append(tuple(f.copy() for f in env.unwrapped.tactile_frames()))
        measured.append(env.unwrapped.gripper_state()[0])
        t0 = time.perf_counter()
        _, _, term, trunc, info = env.step(a)
        wrapped_t.append(time.perf_counter() - t0)
        r = info["reflex"]
        states.append(r["state"])
        sent = np.concatenate([arm, np.float32(r["sent_cmd"])])
        t0 = time.perf_counter()
        bare.step(sent)
        bare_t.append(time.perf_counter() - t0)
        if term or trunc:
            break
    counts = {s: states.count(s) for s in dict.fromkeys(states)}
    env.close()
    bare.close()

    proxies, ctrl = TactileProxies(params), ReflexController(params, "D")
    proxies.set_reference(*frames[0])
    core_t = []
    for (left, right), p in zip(frames, measured, strict=True):
        t0 = time.perf_counter()
        reading = proxies.update(left, right)
        ctrl.step(reading, p, grasp=True)
        core_t.append(time.perf_counter() - t0)
    proxies.close()

    h, w = frames[0][0].shape
    overhead = [wt - bt for wt, bt in zip(wrapped_t, bare_t, strict=True)]
    print(
        f"\n== {kind}: {len(wrapped_t)} steps, tactile {w}x{h}, flow {params.flow_backend}, steps per state {counts}"
    )
    print(f"bare env step      {_ms(bare_t)}")
    print(f"wrapped env step   {_ms(wrapped_t)}")
    print(f"wrapper overhead   {_ms(overhead)}   (per-step difference, lockstep)")
    print(f"  of which proxies {_ms(in_situ[1:])}   (TactileProxies.update inside the wrapped steps)")
    print(f"reflex core cycle  {_ms(core_t)}   (proxies + controller on the same frames, back to back)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", choices=("synthetic", "grasp_perturb", "all"), default="all")
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--shape", type=int, nargs=2, default=(480, 640), metavar=("H", "W"))
    ap.add_argument("--params", default="soft", help="preset name or parameters file")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    params = ReflexParams.resolve(args.params)
    kinds = ["synthetic", "grasp_perturb"] if args.env == "all" else [args.env]
    for kind in kinds:
        try:
            bench(kind, params, args.steps, tuple(args.shape), args.seed)
        except (ImportError, ModuleNotFoundError) as exc:
            print(f"\n== {kind}: skipped ({exc})")


if __name__ == "__main__":
    main()
