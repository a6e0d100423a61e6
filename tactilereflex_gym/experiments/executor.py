"""Where trials run: the one seam between the trial runners and the machines that execute them.

A runner hands a picklable function and a list of picklable jobs to a :class:`TrialExecutor` and
gets ``(index, result)`` pairs back as the jobs finish. Two implementations:

* :class:`ProcessExecutor` (``--backend process``, the default): the calling process for one
  worker, else a pool of spawned processes on this machine (MuJoCo/EGL are not fork-safe);
* :class:`RayExecutor` (``--backend ray [--address ADDR]``): Ray tasks on a local Ray instance
  started for the run, or on an existing cluster. Ray is imported only here, only when asked for.

Every runner (``calibrate``, ``ablation``, ``pour``, ``fidelity``'s liftoff trials, and any later
one) goes through :func:`make_executor`, so a backend added here serves all of them.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

BACKENDS = ("process", "ray")
ERR_BACKEND = "--backend must be one of {choices}, got {backend!r}"
ERR_RAY_MISSING = (
    "--backend ray needs Ray, which is not installed ({exc}): pip install \"tactilereflex-gym[scale]\" "
    "(or pip install \"ray>=2.9\")"
)
ERR_ADDRESS_WITHOUT_RAY = "--address {address!r} names a Ray cluster: use it with --backend ray"
ERR_WORKERS = "--workers must be a positive integer, got {workers!r}"

JobFn = Callable[[Any], Any]


class JobFailed(Exception):
    """A job raised (or its worker died); ``index`` says which, ``__cause__`` holds the error."""

    def __init__(self, index: int, error: BaseException) -> None:
        super().__init__(index, error)
        self.index = index
        self.error = error


class TrialExecutor(ABC):
    """Runs ``fn(job)`` for every job and yields ``(index, result)`` in completion order."""

    name: str = ""

    @abstractmethod
    def run(self, fn: JobFn, jobs: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, fn(jobs[index]))`` as jobs finish. A job that raises ends the iteration
        with :class:`JobFailed` for it (no job is dropped without an error saying which)."""

    def close(self) -> None:  # noqa: B027 - a no-op unless the backend started something
        """Release what the executor started (worker processes, a local Ray instance)."""

    def __enter__(self) -> TrialExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def check_workers(workers: Any) -> int:
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ValueError(ERR_WORKERS.format(workers=workers))
    return workers


class ProcessExecutor(TrialExecutor):
    """This machine: in the calling process for ``workers == 1``, else ``workers`` spawned processes."""

    name = "process"

    def __init__(self, workers: int = 1) -> None:
        self.workers = check_workers(workers)

    def run(self, fn: JobFn, jobs: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        if self.workers == 1 or len(jobs) <= 1:
            for i, job in enumerate(jobs):
                try:
                    result = fn(job)
                except Exception as exc:
                    raise JobFailed(i, exc) from exc
                yield i, result
            return
        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(self.workers, len(jobs)), mp_context=ctx) as pool:
            futures = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
            pending = set(futures)
            try:
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        try:
                            result = fut.result()
                        except Exception as exc:
                            raise JobFailed(futures[fut], exc) from exc
                        yield futures[fut], result
            finally:
                for fut in pending:
                    fut.cancel()


class RayExecutor(TrialExecutor):
    """Ray tasks, one CPU each: on ``address`` (an existing cluster: ``"auto"``, ``"ray://host:10001"``,
    ``"host:6379"``), or on a local instance of ``num_cpus`` CPUs started here and stopped in
    :meth:`close`. ``max_in_flight`` caps the tasks submitted at once (None: all of them; Ray queues
    them on the cluster's CPUs)."""

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None,
                 max_in_flight: int | None = None) -> None:
        self.ray = import_ray()
        self.address = address
        self.max_in_flight = None if max_in_flight is None else check_workers(max_in_flight)
        self._started = False
        if not self.ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True}
            if address is None:
                # a local instance sees this machine's files: its workers get the driver's import path,
                # so a job function or env defined outside the installed package (a test, a script) imports
                kwargs.update(num_cpus=num_cpus, runtime_env={"env_vars": _local_env_vars()})
                # Ray lowers its workers' priority by 15 below the driver's; on a shared machine the
                # trials then starve behind everyone else's work. They keep the priority the run was
                # started with (`nice -n 10 tactilereflex ...` still applies to them).
                os.environ.setdefault("RAY_worker_niceness", "0")
            else:
                kwargs["address"] = address
            self.ray.init(**kwargs)
            self._started = True

    def run(self, fn: JobFn, jobs: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        ray = self.ray
        task = ray.remote(num_cpus=1, max_retries=0)(_call)  # a plain function: fn may be a partial
        cap = len(jobs) if self.max_in_flight is None else self.max_in_flight
        queued = list(enumerate(jobs))
        refs: dict[Any, int] = {}
        try:
            while queued or refs:
                while queued and len(refs) < cap:
                    i, job = queued.pop(0)
                    refs[task.remote(fn, job)] = i
                done, _ = ray.wait(list(refs), num_returns=1)
                for ref in done:
                    i = refs.pop(ref)
                    try:
                        result = ray.get(ref)
                    except Exception as exc:  # RayTaskError (re-raises the job's own type) or a dead worker
                        raise JobFailed(i, _cause(exc)) from exc
                    yield i, result
        finally:
            for ref in refs:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._started:
            self.ray.shutdown()
            self._started = False


def _call(fn: JobFn, job: Any) -> Any:
    return fn(job)


def _cause(exc: BaseException) -> BaseException:
    """The job's own exception inside a RayTaskError (it names the remote traceback too)."""
    cause = getattr(exc, "cause", None)
    return cause if isinstance(cause, BaseException) else exc


def _local_env_vars() -> dict[str, str]:
    paths = [p for p in sys.path if p and os.path.isdir(p)]
    env = {"PYTHONPATH": os.pathsep.join(paths)}
    if "MUJOCO_GL" in os.environ:
        env["MUJOCO_GL"] = os.environ["MUJOCO_GL"]
    return env


def import_ray():
    """``import ray``, or a RuntimeError with the install hint."""
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError(ERR_RAY_MISSING.format(exc=exc)) from exc
    return ray


def check_backend(backend: str, address: str | None = None) -> None:
    """Refuse a bad ``--backend`` / ``--address`` (and a Ray backend without Ray installed) before
    a runner starts any work."""
    if backend not in BACKENDS:
        raise ValueError(ERR_BACKEND.format(choices=BACKENDS, backend=backend))
    if backend == "process":
        if address is not None:
            raise ValueError(ERR_ADDRESS_WITHOUT_RAY.format(address=address))
        return
    import_ray()


def make_executor(backend: str = "process", workers: int | None = None, address: str | None = None) -> TrialExecutor:
    """The executor for ``--backend``: ``workers`` processes (default 1) for ``process``; for ``ray``
    at most ``workers`` trials in flight (default: as many as the cluster has CPUs for)."""
    check_backend(backend, address)
    if backend == "process":
        return ProcessExecutor(1 if workers is None else workers)
    if workers is not None:
        check_workers(workers)
    return RayExecutor(address=address, num_cpus=workers if address is None else None, max_in_flight=workers)
