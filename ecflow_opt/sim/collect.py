"""Simulated demos built into a flow dataset: the scripted expert recorded as action-free videos, then the
dataset tools (:mod:`ecflow_opt.data`) mask, sample and track them, in worker processes, resumably."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..data.build import BuildConfig, builder_for
from ..data.store import FlowDataset
from ..data.video import save_video
from ..parallel import JOBS_PER_WORKER, map_jobs
from .demos import demo_name, record_demo
from .tasks import task_info


def _collect_one(job: tuple) -> tuple[str, float, int]:
    task, seed, camera, out, config, record_options, videos_dir = job
    t0 = time.perf_counter()
    video = record_demo(task, seed, camera, **record_options)
    if videos_dir is not None:
        save_video(video, Path(videos_dir) / f"{video.name}.npz")
    FlowDataset(out, config.small_size).add(builder_for(config)(video))
    return video.name, time.perf_counter() - t0, video.n_frames


def collect_metaworld(tasks: Sequence[str], seeds: Sequence[int], out: str | Path, config: BuildConfig | None = None,
                      workers: int = 1, videos_dir: str | Path | None = None, progress: bool = True,
                      command: str | None = None, executor: str = "local", ray_address: str | None = None,
                      cameras: Sequence[str] = ("corner",), **record_options) -> FlowDataset:
    """Record the scripted expert on every (task, seed, camera) and build the episodes into dataset ``out``
    (named by :func:`ecflow_opt.sim.demos.demo_name`).

    Episodes already in ``out`` are skipped (an interrupted collection resumes). ``record_options`` go to
    :func:`ecflow_opt.sim.record_demo` (width, height, every, ...); ``videos_dir`` also keeps the videos.
    The default config tracks with the oracle and masks with the simulator's segmentation. ``executor`` and
    ``ray_address``: :func:`ecflow_opt.parallel.map_jobs`.
    """
    names = [(task_info(t).name, int(s), c) for t in tasks for c in cameras for s in seeds]
    return run_collection(_collect_one, names, out, config, Workers(workers, executor, ray_address), videos_dir,
                          progress, command, record_options)


@dataclass(frozen=True)
class Workers:
    """Where jobs run: how many worker processes, on which executor (:mod:`ecflow_opt.parallel`)."""

    count: int = 1
    executor: str = "local"
    ray_address: str | None = None


def run_collection(worker, names: list[tuple[str, int, str]], out: str | Path, config: BuildConfig | None,
                   workers: Workers, videos_dir, progress: bool, command: str | None,
                   record_options: dict) -> FlowDataset:
    """Run ``worker((task, seed, camera, out, config, record_options, videos_dir))`` for every (task, seed,
    camera) not yet in dataset ``out`` on ``workers``, with a progress bar; then the dataset's card. Workers are
    replaced every 8 episodes; an episode is written by the worker that finishes it, atomically."""
    from tqdm import tqdm

    config = config or BuildConfig(tracker="oracle", mask="simulator")
    ds = FlowDataset.create(out, config.small_size)
    jobs = [(t, s, c, str(out), config, record_options, None if videos_dir is None else str(videos_dir))
            for t, s, c in names if demo_name(t, s, c) not in ds]
    bar = tqdm(total=len(names), initial=len(names) - len(jobs), unit="episode", desc="collect", disable=not progress)
    for _ in map_jobs(worker, jobs, workers.count, workers.executor, workers.ray_address,
                      fresh_every=JOBS_PER_WORKER):
        bar.update()
    bar.close()
    ds.write_card(command)
    return ds
