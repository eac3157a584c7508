"""Meta-World evaluation: episodes in worker processes, results appended as JSON lines, the paper's table.

    python -m ecflow_opt.eval.metaworld --tasks door-open,hammer --seeds 0-24 --camera corner \\
        --flow oracle --mode full --gripper flow --workers 2 --out results.jsonl
    python -m ecflow_opt.eval.metaworld --tasks avdc --camera avdc ...   # AVDC's 11 tasks x 3 cameras

Each finished episode is appended to ``--out`` at once; a rerun with the same settings skips the episodes
already there (:mod:`ecflow_opt.eval.runner`). Every record names the code that ran it (``code_version``) and,
for a model flow, the checkpoint's SHA-256 (``checkpoint_sha256``). Success means ``info['success']``
within the step limit; an exception is recorded as a failure with its message, never as a success. The
final table lists the success per task and the average beside the published rows; with several cameras
(``--camera corner,corner2,corner3``) every episode runs once per camera (the camera is a setting, so each
camera's episodes resume on their own), and the table has a row per camera and one over all of them.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import InvalidInputError
from ..parallel import add_executor_arguments, check_executor
from ..provenance import code_version
from ..sim.scene import PERCEPTIONS
from .flow_sources import add_flow_arguments, check_flow_arguments, checkpoint_sha256, flow_source
from .report import format_text, measured_row, paper_rows
from .results import SETTINGS, summarize
from .runner import recorded_episode, run_episodes
from .selection import parse_cameras, parse_seeds, parse_tasks


def settings_of(args: argparse.Namespace) -> dict:
    return {k: getattr(args, k) for k in SETTINGS}


def solve_options(settings: dict) -> dict:
    """``solve_horizon`` options an evaluation setting asks for (``point_filter: off`` = the ablation)."""
    if settings.get("point_filter", "on") == "off":
        from ..points import PointFilter

        return {"point_filter": PointFilter.off()}
    return {}


def run_episode(job: tuple[str, int, dict, str | None]) -> dict:
    """Worker: one episode; never raises (a failure is a record with ``error``)."""
    task, seed, settings, media_dir = job
    record = {"task": task, "seed": seed, **settings, "success": False, "code_version": code_version(),
              "checkpoint_sha256": None}
    opened: list = []
    with recorded_episode(record, opened):
        from ..sim.executor import Executor, ExecutorConfig
        from ..sim.recorder import Recorder
        from ..sim.scene import Scene

        scene = Scene(task, seed, settings["camera"], settings["width"], settings["height"],
                      perception=settings["perception"])
        opened.append(scene)
        source = flow_source(settings, scene, seed)
        opened.append(getattr(source, "twin", None))
        record["checkpoint_sha256"] = checkpoint_sha256(settings)
        config = ExecutorConfig(mode=settings["mode"], gripper=settings["gripper"], max_steps=settings["max_steps"],
                                snap_grasp_m=settings.get("snap_grasp", 0.0), solve_options=solve_options(settings))
        recorder = Recorder(scene) if media_dir else None
        executor = Executor(scene, source, config, on_step=recorder)
        record.update(executor.run().to_dict())
        if recorder is not None:
            recorder.save(media_dir, f"{task}_seed{seed}", executor, video_format="gif")
    return record


def format_table(measured: list[tuple[str, dict]], tasks: list[str]) -> str:
    """The paper's layout: one row per method, avg then the tasks; ours first ((label, summary) each), then
    the published rows."""
    return format_text([*(measured_row(label, s, tasks) for label, s in measured), *paper_rows(tasks)], tasks)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m ecflow_opt.eval.metaworld", description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", default="paper",
                   help="comma-separated tasks, 'paper' for the paper's nine or 'avdc' for AVDC's eleven")
    p.add_argument("--seeds", default="0-24", help="e.g. 0-24 or 0,3,5-7 (default 0-24)")
    p.add_argument("--camera", default="corner",
                   help="a Meta-World camera, several (corner,corner2,corner3: each episode once per camera) or avdc")
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    add_flow_arguments(p)
    p.add_argument("--mode", choices=("full", "eef", "per_step"), default="full")
    p.add_argument("--gripper", choices=("flow", "paper"), default="flow")
    p.add_argument("--horizon", type=int, default=8, help="T, future frames per flow")
    p.add_argument("--points", type=int, default=400, help="N, points per flow")
    p.add_argument("--sampling", choices=("links", "uniform"), default="links",
                   help="oracle point sampling on the robot mask: sqrt-area share per body, or uniform")
    p.add_argument("--point-filter", dest="point_filter", choices=("on", "off"), default="on",
                   help="off: keep every point with valid depth (the ablation without point filtering)")
    p.add_argument("--snap-grasp", dest="snap_grasp", type=float, default=0.08,
                   help="flow gripper rule: move a grasp point within this many metres of the object onto it (0: off)")
    p.add_argument("--perception", choices=PERCEPTIONS, default="ideal",
                   help="ideal: the simulator's segmentation and depth; realistic: a depth sensor model and the "
                        "robot's kinematic mask, no segmentation (what a real robot has)")
    p.add_argument("--max-steps", dest="max_steps", type=int, default=500)
    add_executor_arguments(p)
    p.add_argument("--out", type=Path, default=Path("results.jsonl"))
    p.add_argument("--media", type=int, default=0, help="save a GIF rollout and a flow overlay for this many episodes")
    p.add_argument("--media-dir", type=Path, default=Path("media"))
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of the table")
    return p


def _run_camera(args: argparse.Namespace, tasks: list[str], seeds: list[int], camera: str) -> list[dict]:
    """Every (task, seed) episode from one camera, run or read back from ``--out``."""
    settings = {**settings_of(args), "camera": camera}
    media = str(args.media_dir)
    mine = run_episodes(args.out, settings, [(t, s) for t in tasks for s in seeds], run_episode, args.workers,
                        f"meta-world {camera}", lambda i: media if i < args.media else None,
                        executor=args.executor, ray_address=args.ray_address)
    return [r for r in mine if r["task"] in tasks and r["seed"] in seeds]


def _print_summary(args: argparse.Namespace, tasks: list[str], by_camera: dict[str, list[dict]]) -> None:
    """The table (a row per camera and one over all when there are several) or, with ``--json``, the summary."""
    summaries = {camera: summarize(records, tasks) for camera, records in by_camera.items()}
    overall = summarize([r for records in by_camera.values() for r in records], tasks)
    several = len(by_camera) > 1
    if args.json:
        settings = {**settings_of(args), "camera": ",".join(by_camera)}
        print(json.dumps({"settings": settings, **overall, **({"per_camera": summaries} if several else {})},
                         indent=1))
        return
    label = f"ours ({args.flow}, {args.mode}, {args.gripper})"
    rows = [(f"{label} {camera}" if several else label, s) for camera, s in summaries.items()]
    print(format_table(rows + ([(f"{label} all cameras", overall)] if several else []), tasks))
    print(f"\n{overall['episodes']} episodes, {overall['errors']} with errors; "
          f"{overall['wall_s_per_episode']:.1f} s per episode; peak worker memory {overall['peak_rss_mb']:.0f} MB")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        tasks, seeds, cameras = parse_tasks(args.tasks), parse_seeds(args.seeds), parse_cameras(args.camera)
        if args.workers < 1:
            raise InvalidInputError("--workers must be >= 1")
        check_executor(args.executor, args.ray_address)
        check_flow_arguments(args)
    except InvalidInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    by_camera = {camera: _run_camera(args, tasks, seeds, camera) for camera in cameras}
    _print_summary(args, tasks, by_camera)
    return 0


if __name__ == "__main__":
    sys.exit(main())
