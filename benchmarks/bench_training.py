"""End-to-end breakdown of PPO training steps behind the reflex, and training throughput.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_training.py [--steps 2048] [--obs lowdim] [--workers 1 2]
        [--envs-per-worker K]

One training run per worker count (``examples/train_pour.py``'s ``train()``, PPO, reflex on, 160x120
frames with the calibration made at that size, one env per worker, no evaluation or checkpoints
inside the timed part). With one worker (DummyVecEnv, everything in this process) the wall time
of a training step is split by timing the layers where they are called:

    physics        SimWorld.step (MuJoCo, 42 substeps at 12 Hz, the world's Python)
    tactile render TactileSensorModel.render (both pads)
    env other      the rest of the env's step (rewards, info, observation)
    proxies        TactileProxies.update (both sensors: dI, masks, moments, Farneback)
    wrapper        the reflex wrapper's own work (supervisor, controller, info record)
    obs/action     the learning wrappers, Monitor and DummyVecEnv around the reflex wrapper
    policy forward the policy's forward pass while collecting rollouts
    SB3 update     PPO.train (epochs of minibatch gradient steps)
    SB3 rest       rollout buffer, callbacks, tensor conversion

and it prints the CPU time spent in the compiled calls no Python speed-up can remove while the
physics and the images stay the same (ENGINE_CALLS: mj_step, mj_multiRay, Farneback), with the
bound that puts on a faster single-core step.

With more workers (SubprocVecEnv, ``--workers 2``) it prints the steps/s and the scaling
efficiency (steps/s with N workers / (N x steps/s with one)). ``--envs-per-worker K`` gives each
worker process K envs stepped in turn (``policies/grouped_vec_env.py``; one worker: K envs in this
process), so N workers train N x K envs. Figures vary with the machine's load:
compare two trees only back to back (``--compare-tree DIR`` runs the same measurement on another
checkout in a subprocess, alternating with this one).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

DEFAULT_PARAMS = "tactilereflex_gym/data/calibrated_soft_160x120.json"


def _timed(cls, name: str, bucket: str, acc: dict[str, float]) -> None:
    fn = getattr(cls, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[bucket] += time.perf_counter() - t0

    setattr(cls, name, wrapper)


def _cpu_clock(acc: dict[str, float]) -> None:
    """CPU seconds of this process (all its threads) inside ``PPO.learn``: with one worker the whole
    training step runs here, and CPU time is far less sensitive to a shared machine's load than wall time."""
    from stable_baselines3 import PPO

    fn = PPO.learn

    def learn(*args, **kwargs):
        t0 = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            acc["learn_cpu"] += time.process_time() - t0

    PPO.learn = learn


ENGINE_CALLS = (("mujoco", "mj_step"), ("mujoco", "mj_multiRay"), ("cv2", "calcOpticalFlowFarneback"))
"""The compiled calls a training step cannot do without while the physics and the images stay the
same: MuJoCo's physics, the tactile rays, the paper's S_y flow."""


def _time_engine(acc: dict[str, float]) -> None:
    """Time every ENGINE_CALLS call, in whichever thread it runs (Farneback runs in the proxies'
    worker thread too): their summed durations are the CPU time one core would spend in them."""
    import importlib
    import threading

    lock = threading.Lock()
    for module, name in ENGINE_CALLS:
        mod = importlib.import_module(module)
        fn = getattr(mod, name)

        def wrapper(*args, _fn=fn, _key=f"engine:{name}", **kwargs):
            t0 = time.perf_counter()
            try:
                return _fn(*args, **kwargs)
            finally:
                with lock:
                    acc[_key] += time.perf_counter() - t0

        setattr(mod, name, wrapper)


def _instrument(acc: dict[str, float]) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.vec_env import DummyVecEnv

    try:  # the trainer's own VecEnv where it has one (this benchmark also runs on older trees)
        from tactilereflex_gym.policies.vec_env import LeanDummyVecEnv as DummyVecEnv  # noqa: F811
    except ImportError:
        pass

    from tactilereflex_gym.envs.sim_base import TactileReflexSimEnv
    from tactilereflex_gym.reflex.proxies import TactileProxies
    from tactilereflex_gym.sim.tactile import TactileSensorModel
    from tactilereflex_gym.sim.world import SimWorld
    from tactilereflex_gym.wrappers import TactileReflexWrapper

    for cls, name, bucket in ((SimWorld, "step", "physics"), (TactileSensorModel, "render", "render"),
                              (TactileReflexSimEnv, "step", "env"), (TactileProxies, "update", "proxies"),
                              (TactileReflexWrapper, "step", "reflex_wrapper"), (DummyVecEnv, "step_wait", "vec"),
                              (ActorCriticPolicy, "forward", "forward"), (PPO, "train", "update")):
        _timed(cls, name, bucket, acc)


def _args(steps: int, workers: int, obs: str, out: str, envs_per_worker: int = 1):
    from tactilereflex_gym.policies.rl_training import add_arguments

    grouping = ["--envs-per-worker", str(envs_per_worker)] if envs_per_worker > 1 else []
    argv = ["--reflex", "on", "--obs", obs, "--params", DEFAULT_PARAMS, "--tactile-resolution", "120", "160",
            "--n-envs", str(workers * envs_per_worker), *grouping,
            "--vec", "dummy" if workers == 1 else "subproc", "--total-timesteps", str(steps),
            "--eval-freq", "100000000", "--checkpoint-freq", "100000000", "--no-progress", "--no-tensorboard",
            "--out", out]
    return add_arguments(argparse.ArgumentParser()).parse_args(argv)


def measure(steps: int, workers: int, obs: str, breakdown: bool, envs_per_worker: int = 1) -> dict:
    """One training run; steps/s from ``train()``'s own clock (learning only), and the breakdown."""
    import tempfile

    from tactilereflex_gym.policies.rl_training import train

    acc: dict[str, float] = defaultdict(float)
    _cpu_clock(acc)
    if breakdown:
        _instrument(acc)
        _time_engine(acc)
    with tempfile.TemporaryDirectory() as out:
        summary = train(_args(steps, workers, obs, out, envs_per_worker))
    res = {"workers": workers, "envs_per_worker": envs_per_worker, "steps": summary["total_timesteps"], "wall_s": summary["wall_s"],
           "steps_per_s": summary["steps_per_s"]}
    if workers == 1:  # SubprocVecEnv workers' CPU time is not this process's
        res["steps_per_cpu_s"] = summary["total_timesteps"] / acc["learn_cpu"]
    if breakdown:
        n = summary["total_timesteps"]
        ms = {k: 1000.0 * v / n for k, v in acc.items()}
        parts = {
            "physics": ms["physics"],
            "tactile render": ms["render"],
            "env other": ms["env"] - ms["physics"] - ms["render"],
            "proxies": ms["proxies"],
            "wrapper": ms["reflex_wrapper"] - ms["env"] - ms["proxies"],
            "obs/action/Monitor/VecEnv": ms["vec"] - ms["reflex_wrapper"],
            "policy forward": ms["forward"],
            "SB3 update": ms["update"],
        }
        parts["SB3 rest"] = 1000.0 * summary["wall_s"] / n - sum(parts.values())
        res["ms_per_step"] = parts
        res["engine_ms_per_step"] = {name: ms[f"engine:{name}"] for _, name in ENGINE_CALLS}
        res["cpu_ms_per_step"] = 1000.0 * acc["learn_cpu"] / n
    return res


def _print(res: dict, label: str = "") -> None:
    tag = f"[{label}] " if label else ""
    cpu = f", {res['steps_per_cpu_s']:.1f} steps per CPU second" if "steps_per_cpu_s" in res else ""
    group = f" x {res['envs_per_worker']} envs" if res.get("envs_per_worker", 1) > 1 else ""
    print(f"{tag}{res['workers']} worker(s){group}: {res['steps']} steps in {res['wall_s']:.1f} s = "
          f"{res['steps_per_s']:.1f} steps/s{cpu}")
    if "ms_per_step" in res:
        total = sum(res["ms_per_step"].values())
        for k, v in res["ms_per_step"].items():
            print(f"{tag}  {k:<28} {v:6.2f} ms  {100 * v / total:5.1f} %")
        print(f"{tag}  {'total':<28} {total:6.2f} ms")
    if "engine_ms_per_step" in res:
        eng, cpu = res["engine_ms_per_step"], res["cpu_ms_per_step"]
        floor = sum(eng.values())
        calls = ", ".join(f"{k} {v:.2f}" for k, v in eng.items())
        print(f"{tag}engine calls, CPU ms per step: {calls} = {floor:.2f} of {cpu:.2f} ms; with every other part "
              f"free, one core would train at most {cpu / floor:.2f}x faster")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=2048, help="env steps per measurement (per worker count)")
    p.add_argument("--obs", choices=("lowdim", "tactile"), default="lowdim")
    p.add_argument("--workers", type=int, nargs="+", default=[1], help="worker (env process) counts to measure")
    p.add_argument("--envs-per-worker", type=int, default=1,
                   help="envs per worker process (GroupedSubprocVecEnv; one worker: that many envs in-process)")
    p.add_argument("--no-breakdown", action="store_true", help="steps/s only (no timers in the loop)")
    p.add_argument("--repeat", type=int, default=1, help="alternating rounds (with --compare-tree)")
    p.add_argument("--compare-tree", default=None, metavar="DIR",
                   help="another checkout (e.g. a `git worktree` of the commit before) measured back to back")
    p.add_argument("--json", action="store_true", help="print one JSON line per measurement (for --compare-tree)")
    args = p.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    if args.compare_tree:
        return _compare(args)
    rate = {}
    for w in args.workers:
        res = measure(args.steps, w, args.obs, breakdown=(w == 1 and not args.no_breakdown),
                      envs_per_worker=args.envs_per_worker)
        rate[w] = res["steps_per_s"]
        print(json.dumps(res)) if args.json else _print(res)
    if 1 in rate and not args.json:
        for w in (w for w in rate if w > 1):
            print(f"scaling 1 -> {w} workers: {rate[w] / (w * rate[1]):.0%}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    """Alternate this tree and ``--compare-tree`` (each in a fresh interpreter) and print the ratio."""
    here = Path(__file__).resolve().parents[1]
    trees = {"this": here, "other": Path(args.compare_tree).resolve()}
    script = Path(__file__).resolve()
    rates: dict[str, dict[int, list[float]]] = {k: defaultdict(list) for k in trees}
    cpu_rates: dict[str, list[float]] = {k: [] for k in trees}
    for rnd in range(args.repeat):
        for name, tree in (trees.items() if rnd % 2 == 0 else reversed(trees.items())):
            cmd = [sys.executable, str(script), "--steps", str(args.steps), "--obs", args.obs, "--json",
                   "--no-breakdown", "--workers", *map(str, args.workers)]
            env = dict(os.environ, PYTHONPATH=str(tree))
            out = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=True).stdout
            for line in out.splitlines():
                if line.startswith("{"):
                    r = json.loads(line)
                    rates[name][r["workers"]].append(r["steps_per_s"])
                    cpu = r.get("steps_per_cpu_s")
                    if cpu:
                        cpu_rates[name].append(cpu)
                    print(f"round {rnd} {name:<5} {r['workers']} worker(s): {r['steps_per_s']:.1f} steps/s"
                          + (f", {cpu:.1f} steps per CPU second" if cpu else ""), flush=True)
    for w in args.workers:
        a, b = max(rates["this"][w]), max(rates["other"][w])
        print(f"{w} worker(s): this tree {a:.1f} steps/s, other {b:.1f} (best of {args.repeat}): {a / b:.2f}x")
    if cpu_rates["this"] and cpu_rates["other"]:
        a, b = max(cpu_rates["this"]), max(cpu_rates["other"])
        print(f"1 worker, per CPU second: this tree {a:.1f} steps, other {b:.1f} (best of {args.repeat}): {a / b:.2f}x")
    if 1 in args.workers and len(args.workers) > 1:
        for name in trees:
            one = max(rates[name][1])
            for w in args.workers:
                if w > 1:
                    print(f"{name}: scaling 1 -> {w} workers: {max(rates[name][w]) / (w * one):.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
