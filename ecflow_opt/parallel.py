"""Independent jobs (episodes, demo videos) in worker processes: a local process pool or a Ray cluster.

``map_jobs(fn, jobs, ...)`` yields ``(i, fn(jobs[i]))`` as each job ends, in completion order; callers write each
result as it comes (so an interrupted run resumes) and keep the order they need. Workers are replaced after
``fresh_every`` jobs (MuJoCo's offscreen contexts do not return all their memory).

``executor="ray"``: ``ray_address`` None starts a Ray instance on this machine bound to 127.0.0.1 with
``workers`` CPUs; ``"auto"`` or ``HOST:PORT`` joins a running cluster. Each job takes one CPU. A job whose worker
process dies (killed, out of memory) is retried on another worker at most ``RAY_RETRIES`` times, then handed to
``lost(job, message)`` (when given; else :class:`ExecutorError`): its result is yielded exactly once. Workers run
in the driver's working directory, so relative paths (checkpoints, datasets) mean the same there: on a cluster,
the project and its data must sit at the same path on every node (a shared file system).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from collections.abc import Callable, Iterator, Sequence

from .errors import ExecutorError, InvalidInputError, MissingDependencyError

EXECUTORS = ("local", "ray")
RAY_RETRIES = 2  # re-runs of a job whose worker process died
JOBS_PER_WORKER = 8  # the usual fresh_every: a worker replaced after this many jobs (MuJoCo's contexts keep memory)
# Ray reads this at import (ray_constants.ENABLE_RAY_CLUSTER): off, a node takes the loopback address instead of
# its network one (ray.init maps an explicit 127.0.0.1 back to the network address), so a local instance started
# here listens on 127.0.0.1 only
RAY_MULTI_NODE_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def add_executor_arguments(parser, workers: int = 1) -> None:
    """``--workers``, ``--executor local|ray`` and ``--ray-address`` on an argparse parser."""
    parser.add_argument("--workers", type=int, default=workers, help="worker processes (Ray: CPUs of a new local "
                                                                     "instance)")
    parser.add_argument("--executor", choices=EXECUTORS, default="local",
                        help="local: a process pool on this machine; ray: Ray tasks (one CPU each)")
    parser.add_argument("--ray-address", dest="ray_address", default=None,
                        help="with --executor ray: 'auto' or HOST:PORT joins a running cluster (default: start "
                             "one on this machine, bound to 127.0.0.1)")


def check_executor(executor: str, ray_address: str | None) -> None:
    """Refuse an unknown executor, or a Ray address without Ray."""
    if executor not in EXECUTORS:
        raise InvalidInputError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    if ray_address is not None and executor != "ray":
        raise InvalidInputError("--ray-address needs --executor ray")


def map_jobs(fn: Callable, jobs: Sequence, workers: int = 1, executor: str = "local",
             ray_address: str | None = None, fresh_every: int | None = None,
             lost: Callable[[object, str], object] | None = None) -> Iterator[tuple[int, object]]:
    """Yield ``(i, fn(jobs[i]))`` for every job as it ends (see the module docstring)."""
    check_executor(executor, ray_address)
    if int(workers) != workers or workers < 1:
        raise InvalidInputError(f"workers must be a positive integer, got {workers!r}")
    if not jobs:
        return iter(())
    if executor == "ray":
        return _ray_map(fn, jobs, int(workers), ray_address, fresh_every, lost)
    return _local_map(fn, jobs, int(workers), fresh_every)


def _indexed(item: tuple[int, Callable, object]) -> tuple[int, object]:
    i, fn, job = item
    return i, fn(job)


def _local_map(fn: Callable, jobs: Sequence, workers: int, fresh_every: int | None) -> Iterator[tuple[int, object]]:
    if workers == 1 and (fresh_every is None or len(jobs) <= fresh_every):
        yield from enumerate(map(fn, jobs))  # in this process
        return
    with mp.get_context("spawn").Pool(workers, maxtasksperchild=fresh_every) as pool:
        yield from pool.imap_unordered(_indexed, [(i, fn, job) for i, job in enumerate(jobs)])


def _in_directory(directory: str, fn: Callable, job: object) -> object:
    os.chdir(directory)
    return fn(job)


def start_ray(workers: int, address: str | None):
    """The ``ray`` module, initialised: a new local instance on 127.0.0.1 (``address`` None) or a cluster."""
    if address is None and "ray" not in sys.modules:
        os.environ.setdefault(RAY_MULTI_NODE_ENV, "0")
    try:
        import ray
    except ImportError as exc:
        raise MissingDependencyError("ray", "ray") from exc
    if not ray.is_initialized():
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    return ray


def _ray_map(fn: Callable, jobs: Sequence, workers: int, address: str | None, fresh_every: int | None,
             lost: Callable[[object, str], object] | None) -> Iterator[tuple[int, object]]:
    ray = start_ray(workers, address)
    options = {"num_cpus": 1, "max_retries": RAY_RETRIES, "retry_exceptions": False}
    if fresh_every is not None:
        options["max_calls"] = fresh_every
    remote = ray.remote(**options)(_in_directory)
    fn_ref, cwd = ray.put(fn), os.getcwd()
    pending = {remote.remote(cwd, fn_ref, job): i for i, job in enumerate(jobs)}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            i = pending.pop(done[0])
            try:
                yield i, ray.get(done[0])
            except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                    ray.exceptions.OutOfMemoryError) as exc:
                message = f"worker lost {RAY_RETRIES + 1} times: {type(exc).__name__}"
                if lost is None:
                    raise ExecutorError(f"job {i}: {message}") from exc
                yield i, lost(jobs[i], message)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
