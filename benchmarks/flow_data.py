"""Flow-data quality on a Meta-World dataset built with the oracle tracker and simulator masks.

Per task: the Lucas-Kanade tracker against the oracle on the same query points (median pixel error of the
points the oracle sees, over frames 1..F-1 and at the last frame; visibility agreement), and the kinematic
mask of frame 0 against the simulator's segmentation (IoU). The oracle is the baseline; figures are ratios
to it by construction (errors relative to the oracle's tracks).

    python benchmarks/flow_data.py --data data/metaworld [--json results/flow_data.json]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

import numpy as np

from ecflow_opt import load_robot
from ecflow_opt.data import LucasKanadeTracker, Video, iou, kinematic_mask, open_dataset


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default="data/metaworld")
    p.add_argument("--json", help="also write the figures here")
    args = p.parse_args()
    ds = open_dataset(args.data)
    robot = load_robot("sawyer")
    lk = LucasKanadeTracker()
    rows: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for name in ds.names:
        ep = ds.load(name)
        oracle = ep.tracks
        t0 = time.perf_counter()
        tracks = lk.track(Video(ep.frames, ep.fps, name=name), oracle[:, 0, :2])
        seconds = time.perf_counter() - t0
        seen = oracle[:, 1:, 2] > 0.5
        err = np.linalg.norm(tracks[:, 1:, :2] - oracle[:, 1:, :2], axis=-1)
        mask, _ = kinematic_mask(robot, ep.camera, ep.q0, ep.gripper0)
        r = rows[ep.meta["task"]]
        r["median_px"].append(float(np.median(err[seen])))
        r["p90_px"].append(float(np.percentile(err[seen], 90)))
        r["last_frame_median_px"].append(float(np.median(err[:, -1][seen[:, -1]])))
        r["visibility_agreement"].append(float(((tracks[:, 1:, 2] > 0.5) == seen).mean()))
        r["kinematic_mask_iou"].append(iou(mask, ep.mask0))
        r["lk_seconds"].append(seconds)
        r["frames"].append(ep.n_frames)
    table = {task: {k: float(np.mean(v)) for k, v in r.items()} | {"episodes": len(r["frames"])}
             for task, r in sorted(rows.items())}
    keys = ["median_px", "p90_px", "last_frame_median_px", "visibility_agreement", "kinematic_mask_iou"]
    table["mean"] = {k: float(np.mean([t[k] for t in table.values()])) for k in keys}
    print("| task | LK median err (px) | p90 (px) | last frame median (px) | visibility agreement | mask IoU |")
    print("|---|---|---|---|---|---|")
    for task, t in table.items():
        print(f"| {task} | {t['median_px']:.2f} | {t['p90_px']:.2f} | {t['last_frame_median_px']:.2f} | "
              f"{t['visibility_agreement']:.3f} | {t['kinematic_mask_iou']:.3f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"dataset": str(ds.path), "episodes": len(ds), "per_task": table}, f, indent=1)


if __name__ == "__main__":
    main()
