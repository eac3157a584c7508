"""Running evaluation episodes: in worker processes, each record appended to a JSON-lines file as it ends.

Each finished episode is appended at once (flushed and fsynced); a rerun with the same settings skips the
episodes already there, and a torn last line from an interrupted run is closed first. Workers are fresh
every few episodes: MuJoCo's offscreen contexts do not return all their memory.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..parallel import JOBS_PER_WORKER, check_executor, map_jobs
from ..provenance import code_version
from .results import read_results, setting_of

EPISODES_PER_WORKER = JOBS_PER_WORKER


@contextmanager
def recorded_episode(record: dict, opened: list) -> Iterator[None]:
    """Around one episode's work: an exception becomes a recorded failure with its message (never a success),
    whatever was appended to ``opened`` (scenes, twins; None is skipped) is closed, and the record gets the
    episode's ``wall_s`` and the worker's ``peak_rss_mb``."""
    t0 = time.perf_counter()
    try:
        yield
    except Exception as exc:
        record.update(success=False, status=f"error: {type(exc).__name__}: {exc}",
                      error=traceback.format_exc(limit=5))
    finally:
        for thing in reversed(opened):
            if thing is not None:
                thing.close()
        record["wall_s"] = time.perf_counter() - t0
        record["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_episodes(out: Path, settings: dict, episodes: list[tuple[str, int]], run_episode: Callable[[tuple], dict],
                 workers: int = 1, desc: str = "episodes", extra: Callable[[int], object] | None = None,
                 episodes_per_worker: int = EPISODES_PER_WORKER, executor: str = "local",
                 ray_address: str | None = None) -> list[dict]:
    """Run the ``(task, seed)`` episodes not yet in ``out`` with these settings; returns every record of these
    settings in ``out`` (old and new). ``run_episode`` gets ``(task, seed, settings, extra(i))`` and must not
    raise; ``extra`` gives the i-th new job's extra argument (default None); a worker process is replaced
    after ``episodes_per_worker`` episodes. ``executor``/``ray_address``: :func:`ecflow_opt.parallel.map_jobs`
    (an episode whose Ray worker died three times is recorded once, as an error)."""
    check_executor(executor, ray_address)
    mine = [r for r in read_results(out) if all(setting_of(r, k) == v for k, v in settings.items())]
    done = {(r["task"], r["seed"]) for r in mine}
    todo = [e for e in episodes if e not in done]
    jobs = [(t, s, settings, extra(i) if extra else None) for i, (t, s) in enumerate(todo)]
    print(f"{len(episodes)} episodes, {len(episodes) - len(todo)} already in {out}, running {len(todo)} on "
          f"{workers} worker(s) ({executor})", file=sys.stderr)
    if not jobs:
        return mine
    from tqdm import tqdm

    out.parent.mkdir(parents=True, exist_ok=True)
    torn = out.exists() and out.stat().st_size > 0 and not out.read_bytes().endswith(b"\n")
    with open(out, "a") as f:
        if torn:
            f.write("\n")
        bar = tqdm(total=len(jobs), unit="episode", desc=desc)
        try:
            for _, record in map_jobs(run_episode, jobs, workers, executor, ray_address, episodes_per_worker,
                                      lost=_lost_episode):
                f.write(json.dumps(record) + "\n")
                f.flush()
                os.fsync(f.fileno())
                mine.append(record)
                bar.update()
                bar.set_postfix(success=f"{np.mean([r['success'] for r in mine]):.2f}")
        finally:
            bar.close()
    return mine


def _lost_episode(job: tuple, message: str) -> dict:
    """The record of an episode whose worker process never came back (a failure, never a success)."""
    task, seed, settings, _ = job
    return {"task": task, "seed": seed, **settings, "success": False, "code_version": code_version(),
            "status": f"error: {message}"}
