"""A dataset's tracks against the simulator's truth on the same query points, from its kept videos.

For a dataset built from simulated videos kept beside it (``--keep-videos``: body poses, depth, segmentation), the
oracle tracker (:class:`ecflow_opt.data.trackers.OracleTracker`) follows the dataset's own frame-0 query points;
the dataset's tracks (``lk+kinematic`` or any other) are compared with it per task: the share of queries that are
on the robot at frame 0, the pixel error over the frames where both see a point, for all points and for the moving
ones (the oracle moves them more than ``--moving-px`` over the episode: a robot's base is most of the points and
never moves), for the points on the fingers (bodies named ``*finger*``: their closing is the grasp), and the
visibility agreement; the JSON holds each episode's figures too. The oracle is the baseline; errors are relative
to it.

    python benchmarks/track_quality.py --data data/robosuite --videos data/robosuite_videos [--json F]
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import numpy as np

from ecflow_opt.data import open_dataset
from ecflow_opt.data.trackers import OracleTracker
from ecflow_opt.data.video import read_video
from ecflow_opt.provenance import code_version


def finger_spread_error(mine: np.ndarray, truth: np.ndarray, names: np.ndarray, both: np.ndarray) -> float:
    """Median over frames of |s_mine − s_truth|, px, s the distance between the mean image positions of the
    left and the right finger's points seen in both (the closing of the fingers; NaN where never seen)."""
    left = np.char.find(names, "leftfinger") >= 0
    right = np.char.find(names, "rightfinger") >= 0
    errors = []
    for t in range(mine.shape[1]):
        a, b = left & both[:, t], right & both[:, t]
        if a.sum() >= 2 and b.sum() >= 2:
            errors.append(abs(np.linalg.norm(mine[a, t].mean(0) - mine[b, t].mean(0))
                              - np.linalg.norm(truth[a, t].mean(0) - truth[b, t].mean(0))))
    return float(np.median(errors)) if errors else float("nan")


def episode_quality(tracks: np.ndarray, video, moving_px: float) -> dict:
    """Figures of one episode's ``tracks`` (N, F, 3) against the oracle's on ``video``."""
    h, w = video.frames.shape[1:3]
    pix = np.clip(np.rint(tracks[:, 0, :2]).astype(int), 0, [w - 1, h - 1])
    on = video.body_index[0][pix[:, 1], pix[:, 0]] >= 0
    mine, truth = tracks[on], OracleTracker().track(video, tracks[on, 0, :2].astype(float))
    both = (truth[:, 1:, 2] > 0.5) & (mine[:, 1:, 2] > 0.5)
    err = np.linalg.norm(truth[:, 1:, :2] - mine[:, 1:, :2], axis=-1)
    moving = np.linalg.norm(truth[:, 1:, :2] - truth[:, :1, :2], axis=-1).max(axis=1) > moving_px
    moved = both & moving[:, None]
    names = np.array([video.body_names[b].lower() for b in video.body_index[0][pix[on, 1], pix[on, 0]]])
    finger = both & (np.char.find(names, "finger") >= 0)[:, None]
    spread = finger_spread_error(mine[:, 1:, :2], truth[:, 1:, :2], names, both)
    return {"on_robot": float(on.mean()), "median_px": float(np.median(err[both])),
            "p90_px": float(np.percentile(err[both], 90)),
            "moving_median_px": float(np.median(err[moved])) if moved.any() else float("nan"),
            "moving_p90_px": float(np.percentile(err[moved], 90)) if moved.any() else float("nan"),
            "finger_median_px": float(np.median(err[finger])) if finger.any() else float("nan"),
            "finger_p90_px": float(np.percentile(err[finger], 90)) if finger.any() else float("nan"),
            "finger_spread_median_px": spread,
            "visibility_agreement": float(np.mean((truth[:, 1:, 2] > 0.5) == (mine[:, 1:, 2] > 0.5)))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True)
    p.add_argument("--videos", required=True, help="the folder of the dataset's kept .npz videos")
    p.add_argument("--moving-px", type=float, default=2.0)
    p.add_argument("--json")
    args = p.parse_args()
    ds = open_dataset(args.data)
    per_task: dict[str, list[dict]] = defaultdict(list)
    per_episode = {}
    for name in ds.names:
        ep = ds.load(name)
        per_episode[name] = episode_quality(ep.tracks, read_video(f"{args.videos}/{name}.npz"), args.moving_px)
        per_task[ep.instruction].append(per_episode[name])
    summary = {task: {k: float(np.nanmean([r[k] for r in rows])) for k in rows[0]} | {"episodes": len(rows)}
               for task, rows in per_task.items()}
    out = {"data": args.data, "tracker": ds.load(ds.names[0]).tracker, "code_version": code_version(),
           "per_task_mean_over_episodes": summary}
    print(json.dumps(out, indent=1))
    out["per_episode"] = per_episode
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
