"""The kinematic renderer, numba against numpy, on a kept robosuite recording: per render, and a whole build.

A dataset build's time goes to the kinematic renders of the robot's meshes (the robosuite Panda's visual
meshes: 167,888 triangles; the mask, the outline fit, the fingers' depth scores, the visibility test:
docs/robosuite.md). Both rasterisers render every sampled frame's joint state here; the fractions of robot
pixels whose mask, link or depth (by more than 1 mm) differ say how far they agree (the two project the
vertices with different float rounding, which moves a triangle's edge across a pixel centre now and then).
With ``--build`` the video is also tracked into an episode both ways (the realistic tools: the kinematic mask
and the ``lk+kinematic`` tracker), the two episodes' tracks compared with each other and with the simulator's.
Seconds and their ratio, in one run.

    python benchmarks/kinematic_render.py data/robosuite_videos50/Lift_seed100.npz --frames 20 --build \
        --json results/speed/kinematic_render.json
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from ecflow_opt.data import masks
from ecflow_opt.data.build import BuildConfig, EpisodeBuilder
from ecflow_opt.data.video import read_video
from ecflow_opt.provenance import code_version

MOVING_PX = 2.0  # a point the simulator moves less than this counts as static (track_quality.py's default)


@contextlib.contextmanager
def rasteriser(compiled: bool):
    """Every kinematic render inside uses numba (True) or numpy (False)."""
    before = masks._HAVE_NUMBA
    masks._HAVE_NUMBA = compiled
    try:
        yield
    finally:
        masks._HAVE_NUMBA = before


def renders(robot, video, frames: np.ndarray) -> dict:
    """Median seconds per render each way over ``frames`` (each rendered once, after one warm-up), and how far
    the two renders disagree (:func:`disagreement`)."""
    out, images = {}, {}
    for name, compiled in (("numpy", False), ("numba", True)):
        masks.kinematic_render(robot, video.camera, video.q[0], video.gripper[0], depth=True, compiled=compiled)
        times, images[name] = [], []
        for f in frames:
            t0 = time.perf_counter()
            images[name].append(masks.kinematic_render(robot, video.camera, video.q[f], video.gripper[f], depth=True,
                                                       compiled=compiled))
            times.append(time.perf_counter() - t0)
        out[f"{name}_s"] = float(np.median(times))
    return {**out, "ratio": out["numpy_s"] / out["numba_s"], **disagreement(images["numpy"], images["numba"])}


def disagreement(reference: list, fast: list) -> dict:
    """Of the robot pixels (either image's), the fractions whose mask, link, or depth by more than 1 mm differ."""
    robot = mask = link = depth = 0
    for (ref_labels, ref_z), (labels, z) in zip(reference, fast, strict=True):
        on = ref_labels >= 0
        robot += int(np.sum(on | (labels >= 0)))
        mask += int(np.sum(on != (labels >= 0)))
        link += int(np.sum(on & (ref_labels != labels)))
        depth += int(np.sum(np.abs(ref_z[on] - z[on]) > 1e-3))
    return {"mask_disagreement": mask / robot, "label_disagreement": link / robot, "depth_off_1mm": depth / robot}


def build(robot, video) -> dict:
    """Seconds to track ``video`` into an episode each way, how far their tracks differ (px), and each one's
    figures against the simulator's tracks (``benchmarks/track_quality.py``)."""
    from track_quality import episode_quality

    config = BuildConfig(tracker="lk+kinematic", mask="kinematic", robot=robot)
    out, tracks = {}, {}
    for name, compiled in (("numpy", False), ("numba", True)):
        with rasteriser(compiled):
            t0 = time.perf_counter()
            episode = EpisodeBuilder(dataclasses.replace(config))(video)
            out[f"{name}_s"] = time.perf_counter() - t0
        tracks[name] = np.asarray(episode.tracks)
        out[f"{name}_quality"] = episode_quality(tracks[name], video, MOVING_PX)
    diff = np.linalg.norm(np.nan_to_num(tracks["numpy"]) - np.nan_to_num(tracks["numba"]), axis=-1)
    return {**out, "ratio": out["numpy_s"] / out["numba_s"], "track_difference_px_median": float(np.median(diff)),
            "track_difference_px_p99": float(np.percentile(diff, 99)), "track_difference_px_max": float(diff.max())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("video", type=Path, help="a kept robosuite recording (<Task>_seed<N>.npz)")
    p.add_argument("--frames", type=int, default=20, help="frames rendered each way")
    p.add_argument("--build", action="store_true", help="also track the whole video each way")
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    from ecflow_opt.sim.robosuite_scene import RobosuiteScene

    video = read_video(args.video)
    task, seed = args.video.stem.split("_seed")
    with RobosuiteScene(task, int(seed)) as scene:  # the task's Panda (its base is placed per task)
        robot = scene.robot
    frames = np.linspace(0, video.n_frames - 1, args.frames).round().astype(int)
    result = {"video": str(args.video), "frames": video.n_frames, "triangles": int(sum(len(link.faces)
                                                                                        for link in robot.links)),
              "code_version": code_version(), "render": renders(robot, video, frames)}
    print("render:", result["render"], flush=True)
    if args.build:
        result["build"] = build(robot, video)
        print("build:", result["build"])
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
