"""robosuite demos: the scripted joint-level experts recorded as action-free videos, built into flow datasets.

:func:`record_robosuite_demo` runs a task's expert (:mod:`ecflow_opt.sim.robosuite_experts`) from the seeded
start at 1 kHz and keeps a frame every ``every_ticks`` ticks, with the simulator's truth beside it (as
:func:`ecflow_opt.sim.demos.record_demo` does for Meta-World). :func:`collect_robosuite` builds the videos into
a flow dataset; the kinematic mask and the ``lk+kinematic`` tracker use the Panda as the simulator has it.
"""

from __future__ import annotations

import dataclasses
import numbers
import time
from collections.abc import Sequence
from pathlib import Path

from ..data.build import BuildConfig, EpisodeBuilder
from ..data.store import FlowDataset
from ..data.video import Video, read_video, save_video
from ..errors import InvalidInputError
from .collect import Workers, run_collection
from .demos import DemoRecorder, demo_name
from .joint_control import JointController
from .robosuite_env import ROBOSUITE_TASKS
from .robosuite_experts import EXPERTS, run_legs
from .robosuite_scene import RobosuiteScene
from .robosuite_tasks import robosuite_task

DEMO_EVERY_TICKS = 20
"""50 frames per second: Lucas-Kanade loses the hand in a 10 fps Lift video (the ``lk+kinematic`` tracks of the
five training videos 21 px off the simulator's on moving points, median; 4.5 px at 50 fps; docs/robosuite.md)."""
DEMO_EXTRA_TICKS = 300  # held still after the expert's last leg


def record_robosuite_demo(task: str, seed: int, camera: str = "agentview", width: int = 320, height: int = 240,
                          every_ticks: int = DEMO_EVERY_TICKS, extra_ticks: int = DEMO_EXTRA_TICKS) -> Video:
    """The expert's episode as a video of every ``every_ticks``-th tick and the last one; ``meta`` holds the
    task, seed, success (the task's own check) and the tick of each frame."""
    with RobosuiteScene(robosuite_task(task).name, seed, camera, width, height) as scene:
        return _record(scene, every_ticks, extra_ticks)[0]


def _record(scene: RobosuiteScene, every_ticks: int, extra_ticks: int) -> tuple[Video, object]:
    rec, control = DemoRecorder(scene), JointController(scene)
    rec.keep()
    control.on_tick = lambda c: rec.keep() if c.tracking.ticks % every_ticks == 0 else None
    run_legs(control, EXPERTS[scene.task.name](scene))
    control.hold(extra_ticks, control.opening_c if control.opening_c is not None else 0.08)
    if rec.last_step != scene.steps:
        rec.keep()
    video = rec.video(scene.physics_hz / every_ticks, control.success or scene.success(),
                      "robosuite scripted joint-level expert")
    return video, scene.robot


def _collect_one(job: tuple) -> tuple[str, float, int]:
    task, seed, camera, out, config, record_options, videos_dir = job
    t0 = time.perf_counter()
    opts = dict(record_options)
    kept = opts.pop("from_videos", None)
    with RobosuiteScene(task, seed, camera, opts.pop("width", 320),
                        opts.pop("height", 240)) as scene:
        if kept is None:
            video, robot = _record(scene, opts.pop("every_ticks", DEMO_EVERY_TICKS), opts.pop("extra_ticks",
                                                                                             DEMO_EXTRA_TICKS))
        else:  # rebuilt from a kept recording: the same task's Panda (its base is placed per task)
            video, robot = read_video(Path(kept) / f"{demo_name(task, seed, camera)}.npz"), scene.robot
    if videos_dir is not None and kept is None:
        save_video(video, Path(videos_dir) / f"{video.name}.npz")
    FlowDataset(out, config.small_size).add(EpisodeBuilder(dataclasses.replace(config, robot=robot))(video))
    return video.name, time.perf_counter() - t0, video.n_frames


def collect_robosuite(tasks: Sequence[str], seeds: Sequence[int], out: str | Path, config: BuildConfig | None = None,
                      workers: int = 1, videos_dir: str | Path | None = None, progress: bool = True,
                      command: str | None = None, executor: str = "local", ray_address: str | None = None,
                      **record_options) -> FlowDataset:
    """Record the expert on every (task, seed) and build the episodes into dataset ``out`` (resumes; see
    :func:`ecflow_opt.sim.collect.collect_metaworld`). A config's kinematic robot is the simulator's Panda.
    ``from_videos=DIR`` (a record option) builds from the recordings kept there (``videos_dir`` of an earlier
    collection) instead of recording again."""
    camera = record_options.pop("camera", "agentview")
    every = record_options.get("every_ticks", DEMO_EVERY_TICKS)
    if not isinstance(every, numbers.Integral) or every < 1:
        raise InvalidInputError(f"every_ticks must be a positive whole number of ticks, got {every!r}")
    names = [(robosuite_task(t).name, int(s), camera) for t in tasks for s in seeds]
    return run_collection(_collect_one, names, out, config, Workers(workers, executor, ray_address), videos_dir,
                          progress, command, record_options)


__all__ = ["ROBOSUITE_TASKS", "collect_robosuite", "record_robosuite_demo"]
