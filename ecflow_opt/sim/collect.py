"""Simulated demos built into a flow dataset: the scripted expert recorded as action-free videos, then the
dataset tools (:mod:`ecflow_opt.data`) mask, sample and track them, in worker processes, resumably."""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Sequence
from pathlib import Path

from ..data.build import BuildConfig, EpisodeBuilder
from ..data.store import FlowDataset
from ..data.video import save_video
from .demos import demo_name, record_demo
from .tasks import task_info


def _collect_one(job: tuple) -> tuple[str, float, int]:
    task, seed, out, config, record_options, videos_dir = job
    t0 = time.perf_counter()
    video = record_demo(task, seed, **record_options)
    if videos_dir is not None:
        save_video(video, Path(videos_dir) / f"{video.name}.npz")
    FlowDataset(out, config.small_size).add(EpisodeBuilder(config)(video))
    return video.name, time.perf_counter() - t0, video.n_frames


def collect_metaworld(tasks: Sequence[str], seeds: Sequence[int], out: str | Path, config: BuildConfig | None = None,
                      workers: int = 1, videos_dir: str | Path | None = None, progress: bool = True,
                      command: str | None = None, **record_options) -> FlowDataset:
    """Record the scripted expert on every (task, seed) and build the episodes into dataset ``out``.

    Episodes already in ``out`` are skipped (an interrupted collection resumes). ``record_options`` go to
    :func:`ecflow_opt.sim.record_demo` (camera, width, height, every, ...); ``videos_dir`` also keeps the videos.
    The default config tracks with the oracle and masks with the simulator's segmentation.
    """
    names = [(task_info(t).name, int(s)) for t in tasks for s in seeds]
    return run_collection(_collect_one, names, out, config, workers, videos_dir, progress, command, record_options)


def run_collection(worker, names: list[tuple[str, int]], out: str | Path, config: BuildConfig | None, workers: int,
                   videos_dir, progress: bool, command: str | None, record_options: dict) -> FlowDataset:
    """Run ``worker((task, seed, out, config, record_options, videos_dir))`` for every (task, seed) not yet in
    dataset ``out``, in ``workers`` processes, with a progress bar; then the dataset's card."""
    from tqdm import tqdm

    config = config or BuildConfig(tracker="oracle", mask="simulator")
    ds = FlowDataset.create(out, config.small_size)
    jobs = [(t, s, str(out), config, record_options, None if videos_dir is None else str(videos_dir))
            for t, s in names if demo_name(t, s) not in ds]
    bar = tqdm(total=len(names), initial=len(names) - len(jobs), unit="episode", desc="collect", disable=not progress)
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            worker(job)
            bar.update()
    else:
        with mp.get_context("spawn").Pool(workers, maxtasksperchild=8) as pool:
            for _ in pool.imap_unordered(worker, jobs):
                bar.update()
    bar.close()
    ds.write_card(command)
    return ds
