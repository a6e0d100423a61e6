"""Multi-seed learning sweeps: K seeds x {reflex on, off} x {PPO, SAC} (and BC), aggregated over seeds.

Every run is one job on a :mod:`~tactilereflex_gym.experiments.executor` backend (this machine's
processes or Ray tasks, locally or on a cluster), writes its own folder ``out/<algo>_reflex_<on|off>_seed<k>/``
(``tb/`` TensorBoard log, ``training_episodes.csv``, ``eval/``, ``summary.json``: what
``examples/train_pour.py`` writes) and is skipped when a restarted sweep finds its ``summary.json``
(an unfinished folder is cleared and rerun). Aggregation (:func:`aggregate`) reads only those
folders: per arm the interquartile mean over seeds and its bootstrap 95 % interval of training
success, damage episodes (a deformation or a drop) and final evaluation success, a table and
learning curves with bands.

BC runs (``algo="bc"``) clone a recorded Minari dataset (``examples/record_demos.py``) with seed k
and evaluate the clone with the reflex on or off.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import shutil
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from tactilereflex_gym.experiments import sweep_stats
from tactilereflex_gym.experiments.executor import JobFailed, make_executor

logger = logging.getLogger(__name__)

ALGOS = ("ppo", "sac", "bc")
REFLEX = ("on", "off")
SUMMARY = "summary.json"
SHIPPED_160X120 = str(resources.files("tactilereflex_gym") / "data" / "calibrated_soft_160x120.json")
DEFAULT_TRAIN_ARGS = (
    "--obs", "lowdim", "--params", SHIPPED_160X120,
    "--tactile-resolution", "120", "160", "--n-envs", "1", "--vec", "dummy", "--eval-episodes", "5",
)
"""The README's learning set-up: low-dimensional observation, 160x120 frames with the calibration
made at that size, one env per run (one CPU per run)."""

ERR_ALGO = "unknown algorithm(s) {bad}: choose from {choices}"
ERR_SEEDS = "--seeds must be a positive integer, got {seeds!r}"
ERR_BC_DATA = "algo 'bc' needs --bc-data DIR (a Minari dataset from examples/record_demos.py)"
ERR_RUN_FAILED = "sweep run {name} (seed {seed}) failed: {exc!r}"
ERR_NO_RUNS = "{out} holds no finished sweep run (no */" + SUMMARY + ")"


@dataclass(frozen=True)
class SweepRun:
    """One learning run of a sweep (picklable: a worker process or Ray task runs it)."""

    algo: str
    reflex: str
    seed: int
    out: str
    timesteps: int
    train_args: tuple[str, ...] = DEFAULT_TRAIN_ARGS
    bc: dict = field(default_factory=dict)

    @property
    def arm(self) -> str:
        return f"{self.algo}_reflex_{self.reflex}"

    @property
    def name(self) -> str:
        return f"{self.arm}_seed{self.seed}"

    @property
    def folder(self) -> Path:
        return Path(self.out) / self.name


def plan(out: str | Path, seeds: int, algos: Sequence[str] = ("ppo", "sac"), timesteps: int = 20_000,
         train_args: Sequence[str] = DEFAULT_TRAIN_ARGS, bc: dict | None = None,
         first_seed: int = 0) -> list[SweepRun]:
    """Every run of the sweep, seed-major (a partial sweep has all arms at its first seeds)."""
    bad = [a for a in algos if a not in ALGOS]
    if bad:
        raise ValueError(ERR_ALGO.format(bad=bad, choices=ALGOS))
    if not isinstance(seeds, int) or seeds < 1:
        raise ValueError(ERR_SEEDS.format(seeds=seeds))
    if "bc" in algos and not (bc or {}).get("data"):
        raise ValueError(ERR_BC_DATA)
    return [SweepRun(algo=a, reflex=r, seed=first_seed + k, out=str(out), timesteps=int(timesteps),
                     train_args=tuple(train_args), bc=dict(bc or {}) if a == "bc" else {})
            for k in range(seeds) for a in algos for r in REFLEX]


def is_finished(run: SweepRun) -> bool:
    return (run.folder / SUMMARY).is_file()


def run_one(run: SweepRun) -> dict[str, Any]:
    """Train (or skip, when finished) one run; returns its summary (worker entry point)."""
    if is_finished(run):
        return json.loads((run.folder / SUMMARY).read_text())
    if run.folder.exists():  # an interrupted run: start it again with a clean TensorBoard log
        shutil.rmtree(run.folder)
    if run.algo == "bc":
        return _run_bc(run)
    import argparse

    from tactilereflex_gym.policies.rl_training import add_arguments, train

    argv = [*run.train_args, "--algo", run.algo, "--reflex", run.reflex, "--seed", str(run.seed),
            "--total-timesteps", str(run.timesteps), "--out", str(run.folder), "--no-progress"]
    args = add_arguments(argparse.ArgumentParser()).parse_args(argv)
    summary = train(args)  # writes summary.json last: the run counts as finished only then
    return summary


def _run_bc(run: SweepRun) -> dict[str, Any]:
    import torch

    from tactilereflex_gym.policies.bc import BCPolicy, save_bc_bundle, train_bc
    from tactilereflex_gym.policies.demos import dataset_summary, load_demonstrations
    from tactilereflex_gym.policies.evaluation import evaluate_policy
    from tactilereflex_gym.policies.learning_env import LearningEnvConfig

    torch.set_num_threads(1)
    bc = run.bc
    dataset = load_demonstrations(bc["data"], bc.get("dataset_id", "tactilereflex/pour-replay-v0"))
    cfg = LearningEnvConfig.from_dict(dataset_summary(dataset)["env_config"])
    t0 = time.perf_counter()
    net, codec, losses = train_bc(dataset, int(bc.get("epochs", 20)), 64, 1e-3, seed=run.seed)
    bundle = save_bc_bundle(run.folder / "bc", net, codec, cfg)
    eval_cfg = LearningEnvConfig.from_dict(dict(cfg.to_dict(), reflex=run.reflex == "on"))
    res = evaluate_policy(BCPolicy(bundle), eval_cfg, n_episodes=int(bc.get("eval_episodes", 10)),
                          seed=run.seed * 1000 + 50_000)
    episodes = res["episodes"]
    summary = {"algo": "bc", "seed": run.seed, "reflex": run.reflex, "wall_s": time.perf_counter() - t0,
               "losses": losses, "total_timesteps": int(dataset.total_steps),
               "eval": {"success_rate": [res["success_rate"]]},
               "training": {"episodes": len(episodes),
                            "success_rate": res["success_rate"],
                            "deformed_or_dropped_episodes": sum(bool(e["deformed"] or e["dropped"]) for e in episodes)}}
    run.folder.mkdir(parents=True, exist_ok=True)
    (run.folder / SUMMARY).write_text(json.dumps(summary, indent=2, default=float))
    return summary


def run_sweep(runs: Sequence[SweepRun], backend: str = "process", workers: int | None = 1,
              address: str | None = None, progress: bool = True) -> list[str]:
    """Run every unfinished run of ``runs``; returns the names of those that failed (each logged
    with its seed: one diverged run must not cost the others)."""
    from tqdm.auto import tqdm

    todo = [r for r in runs if not is_finished(r)]
    failed: list[str] = []
    if not todo:
        return failed
    out = Path(todo[0].out)
    out.mkdir(parents=True, exist_ok=True)
    # the plan of every sweep run into this folder (e.g. PPO and SAC at their own budgets), by run name
    plan_file = out / "sweep.json"
    known = {d["algo"] + d["reflex"] + str(d["seed"]): d for d in
             (json.loads(plan_file.read_text()) if plan_file.is_file() else [])}
    known.update({r.algo + r.reflex + str(r.seed): asdict(r) for r in runs})
    plan_file.write_text(json.dumps(list(known.values()), indent=2))
    bar = tqdm(total=len(runs), initial=len(runs) - len(todo), desc="sweep", unit="run", disable=not progress)
    remaining = list(todo)
    with make_executor(backend, workers, address) as ex:
        while remaining:
            try:
                for i, _ in ex.run(run_one, remaining):
                    bar.update(1)
                    remaining[i] = None
                remaining = []
            except JobFailed as exc:
                bad = remaining[exc.index]
                logger.error(ERR_RUN_FAILED.format(name=bad.name, seed=bad.seed, exc=exc.error))
                failed.append(ERR_RUN_FAILED.format(name=bad.name, seed=bad.seed, exc=exc.error))
                remaining[exc.index] = None
                # the others go on (finished ones are skipped by their summary.json)
                remaining = [r for r in remaining if r is not None and not is_finished(r)]
    bar.close()
    return failed


# ---------------------------------------------------------------------- aggregation
def _episodes(folder: Path) -> dict[str, np.ndarray]:
    path = folder / "training_episodes.csv"
    if not path.is_file():
        return {}
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in (rows[0] if rows else ())}


def run_metrics(folder: Path) -> dict[str, Any]:
    """The per-run figures the sweep aggregates (from what the run wrote)."""
    s = json.loads((folder / SUMMARY).read_text())
    tr = s.get("training", {})
    ev = s.get("eval", {}).get("success_rate") or [math.nan]
    ep = _episodes(folder)
    if ep and ep.get("success") is not None and ep["success"].size:
        n = int(ep["success"].size)
        success = float(np.nanmean(ep["success"]))
        damage = int(np.logical_or(ep["deformed"] > 0, ep["dropped"] > 0).sum())
    else:
        n = int(tr.get("episodes", 0))
        success = float(tr.get("success_rate", math.nan))
        damage = int(tr.get("deformed_or_dropped_episodes", 0))
    return {"run": folder.name, "algo": s.get("algo"), "seed": s.get("seed"),
            "reflex": "on" if "reflex_on" in folder.name else "off",
            "timesteps": int(s.get("total_timesteps", 0)), "episodes": n, "success": success,
            "damage_episodes": damage, "damage_per_100": 100.0 * damage / n if n else math.nan,
            "eval_success_last": float(ev[-1]), "wall_s": float(s.get("wall_s", math.nan)),
            "steps_per_s": float(s.get("steps_per_s", math.nan))}


METRICS = (("success", "training success", True), ("damage_episodes", "damage episodes", False),
           ("damage_per_100", "damage per 100 episodes", False), ("eval_success_last", "final eval success", True))


def aggregate(out: str | Path, png: bool = True) -> dict[str, Path]:
    """``results.csv`` (one row per finished run), ``table.md`` (IQM [95 % CI] per arm) and
    ``curves.png`` (training success and cumulative damage over env steps, IQM with bands)."""
    out = Path(out)
    rows = [run_metrics(f.parent) for f in sorted(out.glob(f"*/{SUMMARY}"))]
    if not rows:
        raise FileNotFoundError(ERR_NO_RUNS.format(out=out))
    files = {"csv": out / "results.csv", "table": out / "table.md"}
    with files["csv"].open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    files["table"].write_text(results_table(rows))
    if png and any((f.parent / "training_episodes.csv").is_file() for f in out.glob(f"*/{SUMMARY}")):
        files["curves"] = curves_figure(out, out / "curves.png")  # RL runs only: BC has no training curve
    return files


def arms(rows: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(f"{r['algo']}_reflex_{r['reflex']}", []).append(r)
    return dict(sorted(groups.items()))


def results_table(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown: per arm the seeds, the budget and each metric's IQM [bootstrap 95 % CI]."""
    head = ["arm", "seeds", "env steps / run", "episodes / run", *[m[1] for m in METRICS]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for arm, rs in arms(rows).items():
        cells = [arm, str(len(rs)), f"{int(np.median([r['timesteps'] for r in rs])):,}",
                 f"{np.median([r['episodes'] for r in rs]):.0f}"]
        for key, _, pct in METRICS:
            x = np.array([r[key] for r in rs], float)
            cells.append(sweep_stats.format_interval(sweep_stats.iqm(x[np.isfinite(x)]) if np.isfinite(x).any()
                                                     else math.nan, sweep_stats.bootstrap_ci(x), pct=pct))
        lines.append("| " + " | ".join(cells) + " |")
    note = (f"\nIQM over seeds [percentile bootstrap {100 * sweep_stats.CONFIDENCE:.0f} % interval, "
            f"{sweep_stats.BOOTSTRAP_REPS} resamples of the seeds]. Damage episodes: training episodes with a "
            "deformation or a drop (BC: evaluation episodes).\n")
    return "\n".join(lines) + "\n" + note


def curves_figure(out: Path, png: Path, points: int = 50) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tactilereflex_gym.policies.learning_report import ROLLING_EPISODES, _rolling

    folders = [f.parent for f in sorted(out.glob(f"*/{SUMMARY}")) if (f.parent / "training_episodes.csv").is_file()]
    groups: dict[str, list[dict[str, np.ndarray]]] = {}
    for f in folders:
        groups.setdefault(f.name.rsplit("_seed", 1)[0], []).append(_episodes(f))
    algos = sorted({a.split("_reflex_")[0] for a in groups}) or ["-"]
    fig, axes = plt.subplots(len(algos), 2, figsize=(12, 3.6 * len(algos)), squeeze=False)
    for row, algo in zip(axes, algos, strict=True):
        for arm, eps in sorted(groups.items()):
            if not arm.startswith(algo + "_") or not eps:
                continue
            t_max = max(float(e["timesteps"][-1]) for e in eps if e.get("timesteps") is not None and e["timesteps"].size)
            grid = np.linspace(0, t_max, points)
            succ = np.array([_on_grid(e, _rolling(e["success"], ROLLING_EPISODES), grid) for e in eps])
            # no episode finished yet: no damage yet (whereas a success rate is unknown then)
            dmg = np.array([_on_grid(e, np.cumsum(np.logical_or(e["deformed"] > 0, e["dropped"] > 0)), grid, 0.0)
                            for e in eps])
            for ax, curves in zip(row, (succ, dmg), strict=True):
                mid, lo, hi = sweep_stats.band(curves)
                ax.plot(grid, mid, label=f"{arm} (n={len(eps)})")
                ax.fill_between(grid, lo, hi, alpha=0.25)
        row[0].set(title=f"{algo}: training success (rolling {ROLLING_EPISODES} episodes), IQM, 95 % CI",
                   xlabel="env steps", ylim=(-0.05, 1.05))
        row[1].set(title=f"{algo}: cumulative damage episodes, IQM, 95 % CI", xlabel="env steps")
        for ax in row:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return png


def _on_grid(ep: dict[str, np.ndarray], y: np.ndarray, grid: np.ndarray, before: float = math.nan) -> np.ndarray:
    """A per-episode series at the env steps of ``grid`` (step-wise: the value of the last episode
    ended by then; ``before`` before the first). After a run's last finished episode its value holds: the
    runs of an arm share one budget, only their last, unfinished episodes differ."""
    t = ep["timesteps"]
    idx = np.searchsorted(t, grid, side="right") - 1
    return np.where(idx >= 0, y[np.clip(idx, 0, None)], before)


def report_rows(path: str | Path) -> list[dict[str, str]]:
    """The rows of a sweep's ``results.csv``."""
    with Path(path).open() as fh:
        return list(csv.DictReader(fh))
