"""robosuite evaluation with the Franka Panda, executed at the joint level: episodes in worker processes,
results appended as JSON lines, a per-task table.

    python -m ecflow_opt.eval.robosuite --tasks Lift,Door,Stack,PickPlaceCan --seeds 0-24 --flow oracle \
        --workers 2 --out results.jsonl
    python -m ecflow_opt.eval.robosuite ... --flow model --checkpoint models/robosuite/model.pt --perception realistic
    python -m ecflow_opt.eval.robosuite ... --flow nearest --train-data data/robosuite

Each episode: the flow from the scene's camera, ``solve_horizon`` for the Panda, TOPP-RA, and computed torque
at 1 kHz through the arm's torque actuators (:mod:`ecflow_opt.sim.joint_executor`). A record holds the
success (the task's own check), the plans, the simulated seconds, the tracking error per joint
(``tracking_rms_rad``, ``tracking_max_rad``), the refused commands and the ticks whose torque saturated, the
code version, and the settings; a rerun skips the episodes already recorded (:mod:`ecflow_opt.eval.runner`).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError
from ..gripper import FINGER_READINGS
from ..parallel import add_executor_arguments, check_executor
from ..provenance import code_version
from ..sim.joint_executor_config import AFTER_GRASP, APPROACH_SCALE
from ..sim.mujoco_scene import PERCEPTIONS
from ..sim.robosuite_env import ROBOSUITE_TASKS
from .flow_sources import add_flow_arguments, check_flow_arguments, checkpoint_sha256, flow_source
from .results import ROBOSUITE_SETTINGS, summarize
from .runner import recorded_episode, run_episodes
from .selection import parse_robosuite_tasks, parse_seeds

EPISODES_PER_WORKER = 1
"""A fresh worker per episode: a robosuite episode builds two environments (the agent's and the oracle's twin)
that do not return all their memory (1.2 GB after one episode, 1.6 GB after three, measured)."""


def run_episode(job: tuple[str, int, dict, object]) -> dict:
    """Worker: one episode; never raises (a failure is a record with ``error``)."""
    task, seed, settings, _ = job
    record = {"task": task, "seed": seed, **settings, "success": False, "code_version": code_version(),
              "checkpoint_sha256": None, "suite": "robosuite"}
    opened: list = []
    with recorded_episode(record, opened):
        from ..sim.joint_executor import JointExecutor, JointExecutorConfig
        from ..sim.robosuite_scene import RobosuiteScene

        scene = RobosuiteScene(task, seed, settings["camera"], settings["width"], settings["height"],
                               perception=settings["perception"])
        opened.append(scene)
        source = flow_source(settings, scene, seed)
        opened.append(getattr(source, "twin", None))
        record["checkpoint_sha256"] = checkpoint_sha256(settings)
        config = JointExecutorConfig(**{f.name: settings[f.name] for f in fields(JointExecutorConfig)
                                        if f.name in settings})  # the executor's own options, by name
        record.update(JointExecutor(scene, source, config).run())
    return record


def tracking_summary(records: list[dict]) -> dict:
    """Over episodes: the median and max of each episode's worst-joint RMS and max tracking error (rad), the
    refused commands, saturated ticks, reflexes and ticks with the measured state outside the limits in all."""
    rms = [max(r["tracking_rms_rad"]) for r in records if r.get("tracking_rms_rad")]
    peak = [max(r["tracking_max_rad"]) for r in records if r.get("tracking_max_rad")]
    return {"median_rms_rad": float(np.median(rms)) if rms else float("nan"),
            "max_error_rad": float(np.max(peak)) if peak else float("nan"),
            "refused_commands": int(sum(r.get("refused_commands", 0) for r in records)),
            "state_violations": int(sum(r.get("state_violations", 0) for r in records)),
            "reflexes": int(sum(r.get("reflexes", 0) for r in records)),
            "saturated_ticks": int(sum(r.get("saturated_ticks", 0) for r in records))}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m ecflow_opt.eval.robosuite", description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", default="Lift", help=f"comma-separated, of {', '.join(ROBOSUITE_TASKS)}")
    p.add_argument("--seeds", default="0-24", help="e.g. 0-24 or 0,3,5-7 (default 0-24)")
    p.add_argument("--camera", default="agentview")
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    add_flow_arguments(p)
    p.add_argument("--mode", choices=("full", "eef", "per_step"), default="full")
    p.add_argument("--horizon", type=int, default=8, help="T, future frames per flow")
    p.add_argument("--points", type=int, default=400, help="N, points per flow")
    p.add_argument("--perception", choices=PERCEPTIONS, default="ideal")
    p.add_argument("--max-seconds", dest="max_seconds", type=float, default=20.0, help="simulated time limit, s")
    p.add_argument("--max-plans", dest="max_plans", type=int, default=3)
    p.add_argument("--after-grasp", dest="after_grasp", choices=AFTER_GRASP, default="replan",
                   help="after a grasp, plan afresh (replan) or first run the rest of the plan (follow)")
    p.add_argument("--grasp-search-m", dest="grasp_search_m", type=float, default=0.0,
                   help="grasp from above: the nearest object the depth shows within this distance (m) where "
                        "none stands under the grasp point (default 0: none)")
    p.add_argument("--free-space", dest="free_space", action="store_true",
                   help="hold each plan's visible points in front of the surfaces the depth image shows "
                        "(ecflow_opt.free_space)")
    p.add_argument("--grasp-ray", dest="grasp_ray", action="store_true",
                   help="grasp from above: move the grasp estimate along the camera's ray to the surface the "
                        "depth image shows there first")
    p.add_argument("--side-grasp", dest="side_grasp", action="store_true",
                   help="grasp from the side: move the grasp across the way in onto the centre of the face the "
                        "depth image shows ahead of the hand")
    p.add_argument("--finger-reading", dest="finger_reading", choices=FINGER_READINGS, default="absolute",
                   help="the gripper closed where the flow's finger separation lies below a level (absolute) or "
                        "has fallen from the widest it showed (relative; relative-gap: and opens again by a share "
                        "of the gap left to full opening, not a fixed change)")
    p.add_argument("--clip-opening", dest="clip_opening", action="store_true",
                   help="clip the flow's finger separations to the full opening before reading them")
    p.add_argument("--own-frame", dest="own_frame", action="store_true",
                   help="relative readings: a frame flips the gripper only where its own separation, not only its "
                        "3-frame median, has moved by the change")
    p.add_argument("--close-ratio", dest="close_ratio", type=float, default=0.8,
                   help="the gripper closes where the flow's finger separation lies below this share of the full "
                        "opening (absolute) or has fallen by 1 minus it (relative readings; default 0.8)")
    p.add_argument("--release-ratio", dest="release_ratio", type=float, default=None,
                   help="relative-gap: a closed gripper opens where the separation rises by this share of the gap "
                        "left to full opening (default: 1 minus --close-ratio)")
    p.add_argument("--retry-missed", dest="retry_missed", action="store_true",
                   help="after a grasp that closed on nothing, back out, return to the start and plan again")
    p.add_argument("--retry-lost", dest="retry_lost", action="store_true",
                   help="where a plan starts with the gripper closed on nothing (what it held slipped out), open, "
                        "return to the start and plan again")
    p.add_argument("--approach-scale", dest="approach_scale", type=float, default=APPROACH_SCALE,
                   help=f"the fraction of the limits for a grasp's last 10 cm and its way back out (default "
                        f"{APPROACH_SCALE})")
    p.add_argument("--frame-interval-s", dest="frame_interval_s", type=float, default=None,
                   help="the longest time between two flow frames in the training demos (s; ecflow_opt.data."
                        "training.longest_frame_interval_s): plans are cut before a joint step no demo could make")
    p.add_argument("--retry-stopped", dest="retry_stopped", action="store_true",
                   help="after a plan that failed with the fingers open (a stopped move, a failed solve), return to "
                        "the start and plan again")
    p.add_argument("--retreat-up", dest="retreat_up", action="store_true",
                   help="a retry after a lost grip or a stopped plan first raises the hand 10 cm straight up")
    p.add_argument("--release-on-stop", dest="release_on_stop", action="store_true",
                   help="a plan stopped with the fingers closed just before the waypoint where the flow opens them "
                        "opens them where it stopped")
    p.add_argument("--retry-as-started", dest="retry_as_started", action="store_true",
                   help="a retry also returns the fingers to the separation they began at (half open), as the demos "
                        "begin")
    p.add_argument("--saturation-reflex", dest="saturation_reflex", action="store_true",
                   help="the reflex also stops a plan where a motor saturates with the tracking error past 0.006 rad")
    p.add_argument("--release-past-held", dest="release_past_held", action="store_true",
                   help="fingers holding something open only where the flow shows them opening past what they hold")
    p.add_argument("--hold-stiffness", dest="hold_stiffness", type=float, default=1.0,
                   help="with the fingers commanded closed, the joint impedance at this share of its stiffness, "
                        "the reflexes scaled alike (default 1: as in free space)")
    add_executor_arguments(p)
    p.add_argument("--out", type=Path, default=Path("results_robosuite.jsonl"))
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of the table")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        tasks = parse_robosuite_tasks(args.tasks)
        seeds = parse_seeds(args.seeds)
        if args.workers < 1:
            raise InvalidInputError("--workers must be >= 1")
        check_executor(args.executor, args.ray_address)
        check_flow_arguments(args)
    except InvalidInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    settings = {k: getattr(args, k) for k in ROBOSUITE_SETTINGS}
    mine = run_episodes(args.out, settings, [(t, s) for t in tasks for s in seeds], run_episode, args.workers,
                        "robosuite", episodes_per_worker=EPISODES_PER_WORKER, executor=args.executor,
                        ray_address=args.ray_address)
    wanted = [r for r in mine if r["task"] in tasks and r["seed"] in seeds]
    summary = {**summarize(wanted, tasks), "tracking": tracking_summary(wanted)}
    if args.json:
        print(json.dumps({"settings": settings, **summary}, indent=1))
    else:
        print("| flow | avg | " + " | ".join(tasks) + " |")
        print("|---|---|" + "---|" * len(tasks))
        print(f"| {args.flow} | {summary['average']:.3f} | "
              + " | ".join(f"{summary['per_task'][t]['success']:.2f}" for t in tasks) + " |")
        tr = summary["tracking"]
        print(f"\n{summary['episodes']} episodes, {summary['errors']} with errors; "
              f"{summary['wall_s_per_episode']:.1f} s per episode; peak worker memory {summary['peak_rss_mb']:.0f} MB; "
              f"tracking: median RMS {tr['median_rms_rad']:.2e} rad, max {tr['max_error_rad']:.2e} rad; "
              f"{tr['refused_commands']} refused commands, {tr['saturated_ticks']} saturated ticks, "
              f"{tr['reflexes']} reflexes, {tr['state_violations']} ticks with the measured state outside the limits")
    return 0


if __name__ == "__main__":
    sys.exit(main())
