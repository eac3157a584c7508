"""Flow-data quality on a Meta-World dataset built with the oracle tracker and simulator masks.

Per task: the Lucas-Kanade tracker, and with --refine its refinement through the robot's kinematics
(``lk+kinematic``, given the camera and the frame-0 joint state only), against the oracle on the same query points
(median pixel error of the points the oracle sees, over frames 1..F-1 and at the last frame; visibility
agreement), and the kinematic mask of frame 0 against the simulator's segmentation (IoU). The oracle is the
baseline; figures are ratios to it by construction (errors relative to the oracle's tracks).

    python benchmarks/flow_data.py --data data/metaworld [--refine] [--per-task K] [--json results/flow_data.json]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

import numpy as np

from ecflow_opt import load_robot
from ecflow_opt.data import LucasKanadeTracker, Video, iou, kinematic_mask, open_dataset
from ecflow_opt.data.kinematic_tracker import KinematicRefinedTracker
from ecflow_opt.provenance import code_version


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default="data/metaworld")
    p.add_argument("--refine", action="store_true", help="also the lk+kinematic tracker")
    p.add_argument("--per-task", type=int, help="only the first K episodes of each task")
    p.add_argument("--json", help="also write the figures here")
    args = p.parse_args()
    ds, version = open_dataset(args.data), code_version()  # the code that ran, read before it runs
    robot = load_robot("sawyer")
    trackers = {"": LucasKanadeTracker()} | ({"refined_": KinematicRefinedTracker(robot)} if args.refine else {})
    rows: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for name in ds.names:
        ep = ds.load(name)
        r = rows[ep.meta["task"]]
        if args.per_task and len(r["frames"]) >= args.per_task:
            continue
        oracle = ep.tracks
        seen = oracle[:, 1:, 2] > 0.5
        for prefix, tracker in trackers.items():
            t0 = time.perf_counter()
            tracks = tracker.track(_blind_video(ep, name), oracle[:, 0, :2])
            r[prefix + "seconds"].append(time.perf_counter() - t0)
            err = np.linalg.norm(tracks[:, 1:, :2] - oracle[:, 1:, :2], axis=-1)
            r[prefix + "median_px"].append(float(np.median(err[seen])))
            r[prefix + "p90_px"].append(float(np.percentile(err[seen], 90)))
            r[prefix + "last_frame_median_px"].append(float(np.median(err[:, -1][seen[:, -1]])))
            r[prefix + "visibility_agreement"].append(float(((tracks[:, 1:, 2] > 0.5) == seen).mean()))
            print(f"{name} {tracker.name}: median {r[prefix + 'median_px'][-1]:.2f} px, p90 "
                  f"{r[prefix + 'p90_px'][-1]:.2f} px, visibility {r[prefix + 'visibility_agreement'][-1]:.3f}, "
                  f"{r[prefix + 'seconds'][-1]:.0f} s", flush=True)
        mask, _ = kinematic_mask(robot, ep.camera, ep.q0, ep.gripper0)
        r["kinematic_mask_iou"].append(iou(mask, ep.mask0))
        r["frames"].append(ep.n_frames)
    table = {task: {k: float(np.mean(v)) for k, v in r.items()} | {"episodes": len(r["frames"])}
             for task, r in sorted(rows.items())}
    keys = [p + k for p in trackers for k in ("median_px", "p90_px", "last_frame_median_px", "visibility_agreement")]
    keys.append("kinematic_mask_iou")
    table["mean"] = {k: float(np.mean([t[k] for t in table.values()])) for k in keys}
    for prefix, tracker in trackers.items():
        print(f"\n{tracker.name} against the oracle\n")
        print("| task | median err (px) | p90 (px) | last frame median (px) | visibility agreement | mask IoU |")
        print("|---|---|---|---|---|---|")
        for task, t in table.items():
            print(f"| {task} | {t[prefix + 'median_px']:.2f} | {t[prefix + 'p90_px']:.2f} | "
                  f"{t[prefix + 'last_frame_median_px']:.2f} | {t[prefix + 'visibility_agreement']:.3f} | "
                  f"{t['kinematic_mask_iou']:.3f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"dataset": str(ds.path), "episodes": len(ds), "code_version": version,
                       "per_task": table}, f, indent=1)


def _blind_video(ep, name: str) -> Video:
    """The episode as a tracker of real videos gets it: frames, camera, and the joint and gripper state of frame 0
    only (NaN afterwards: later joint states would be actions)."""
    q = np.full((ep.n_frames, len(ep.q0)), np.nan)
    g = np.full((ep.n_frames, len(ep.gripper0)), np.nan)
    q[0], g[0] = ep.q0, ep.gripper0
    return Video(np.asarray(ep.frames), ep.fps, name=name, camera=ep.camera, q=q, gripper=g)


if __name__ == "__main__":
    main()
