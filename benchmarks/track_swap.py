"""Which tracked points cost success: a tracker's tracks on an oracle dataset's own query points, per-link errors,
and datasets whose tracks are the oracle's with one part swapped for the tracker's (issue 19's attribution).

    python benchmarks/track_swap.py tracks --data data/metaworld --out data/swap/tracks --workers 2
    python benchmarks/track_swap.py errors --data data/metaworld --tracks data/swap/tracks [--json F]
    python benchmarks/track_swap.py build --data data/metaworld --tracks data/swap/tracks --variant V --out data/swap/V

Variants (the rest of each track is the oracle's): ``tracked`` (the tracker's u, v and visibility),
``tracked_uv`` (its u, v; the oracle's visibility), ``tracked_vis`` (its visibility only), ``oracle_bad``
(the tracker's, but the oracle's tracks for points whose p90 error over their seen frames exceeds 3 px),
``oracle_hand``, ``oracle_wrist``, ``oracle_fingers`` (the tracker's, but the oracle's on those links). Replaying
the nearest demo of each (``python -m ecflow_opt.eval.metaworld --flow nearest --train-data data/swap/V``) needs
no training: it measures what the tracks alone cost a plan. A built dataset links the oracle dataset's other
arrays (symbolic links) and writes its own tracks.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import zarr
from flow_data import _blind_video

from ecflow_opt import load_robot
from ecflow_opt.data import kinematic_mask, open_dataset
from ecflow_opt.data.kinematic_tracker import KinematicRefinedTracker
from ecflow_opt.data.store import _write_array
from ecflow_opt.provenance import code_version

BAD_P90_PX = 3.0  # oracle_bad: a point whose tracked p90 error exceeds this gets the oracle's track
LINK_GROUPS = {"wrist": ("right_l6", "right_hand", "hand"), "fingers": ("rightpad", "leftpad")}  # the Sawyer's
VARIANTS = ("tracked", "tracked_uv", "tracked_vis", "oracle_bad", "oracle_hand", "oracle_wrist", "oracle_fingers")


def _track_one(data: str, name: str, out: str) -> str:
    path = Path(out) / f"{name}.npz"
    if not path.exists():  # resumable: an episode's tracks are written whole, then renamed
        ep = open_dataset(data).load(name)
        tracks = KinematicRefinedTracker(load_robot("sawyer")).track(_blind_video(ep, name), ep.tracks[:, 0, :2])
        np.savez(path.with_suffix(".tmp.npz"), tracks=tracks)
        os.replace(path.with_suffix(".tmp.npz"), path)
    return name


def groups(ep) -> np.ndarray:
    """Each query point's link group at frame 0 ('arm', 'wrist', 'fingers' or 'none'), from the kinematic render."""
    robot = load_robot("sawyer")
    _, labels = kinematic_mask(robot, ep.camera, ep.q0, ep.gripper0)
    uv0 = np.rint(ep.tracks[:, 0, :2]).astype(int)
    lab = labels[np.clip(uv0[:, 1], 0, labels.shape[0] - 1), np.clip(uv0[:, 0], 0, labels.shape[1] - 1)]
    names = np.array([link.name for link in robot.links] + ["none"])[lab]
    out = np.where(lab < 0, "none", "arm").astype(object)
    for group, links in LINK_GROUPS.items():
        out[np.isin(names, links)] = group
    return out


def swapped(variant: str, oracle: np.ndarray, tracked: np.ndarray, group: np.ndarray) -> np.ndarray:
    """The oracle's tracks (N, F, 3) with the variant's part taken from the tracker's."""
    new = oracle.copy()
    if variant == "tracked":
        new = tracked.copy()
    elif variant == "tracked_uv":
        new[..., :2] = tracked[..., :2]
    elif variant == "tracked_vis":
        new[..., 2] = tracked[..., 2]
    else:
        new = tracked.copy()
        if variant == "oracle_bad":
            err = np.linalg.norm(tracked[:, 1:, :2] - oracle[:, 1:, :2], axis=-1)
            seen = oracle[:, 1:, 2] > 0.5
            p90 = np.array([np.percentile(e[s], 90) if s.any() else 0.0 for e, s in zip(err, seen, strict=True)])
            take = p90 > BAD_P90_PX
        else:
            take = np.isin(group, {"oracle_hand": ("wrist", "fingers"), "oracle_wrist": ("wrist",),
                                   "oracle_fingers": ("fingers",)}[variant])
        new[take] = oracle[take]
    new[..., 2] = np.clip(new[..., 2], 0.0, 1.0)
    return new


def _tracks_path(tracks: str, name: str) -> Path:
    path = Path(tracks) / f"{name}.npz"
    if not path.exists():
        raise SystemExit(f"{path} is missing: run `python benchmarks/track_swap.py tracks --out {tracks}` first")
    return path


def _tracked(tracks: str, name: str) -> np.ndarray:
    return np.load(_tracks_path(tracks, name))["tracks"].astype(float)


def build(data: str, tracks: str, variant: str, out: str) -> None:
    src, dst = Path(data), Path(out)
    ds = open_dataset(src)
    for name in ds.names:  # every episode's tracks there, before anything is written
        _tracks_path(tracks, name)
    (dst / "episodes").mkdir(parents=True, exist_ok=True)
    shutil.copy(src / "zarr.json", dst / "zarr.json")
    for name in ds.names:
        final, tmp = dst / "episodes" / name, dst / "episodes" / f"{name}.tmp"
        if final.exists():
            continue
        ep = ds.load(name, frames=False)
        new = swapped(variant, ep.tracks.astype(float), _tracked(tracks, name), groups(ep))
        shutil.rmtree(tmp, ignore_errors=True)
        subprocess.run(["cp", "-as", str((src / "episodes" / name).resolve()), str(tmp)], check=True)
        shutil.rmtree(tmp / "tracks")
        (tmp / "zarr.json").unlink()  # its own group metadata, not a link to the oracle's
        shutil.copy(src / "episodes" / name / "zarr.json", tmp / "zarr.json")
        _write_array(zarr.open_group(tmp, mode="r+"), "tracks", new.astype(np.float32), new.shape)
        os.replace(tmp, final)


def errors(data: str, tracks: str) -> dict:
    """Per task and link group: median and p90 error (px) of the tracked displacement uv(k) − uv(0) against
    the oracle's at the 8 frames a nearest-demo replay reads (uniform over the video), where the oracle sees
    the point; and under ``all`` issue 19's measure over every point and frame: the error of uv(k) itself where
    the oracle sees the point, and the agreement of the visibility with the oracle's."""
    ds = open_dataset(data)
    rows: dict = {}
    for name in ds.names:
        ep = ds.load(name, frames=False)
        oracle, tracked = ep.tracks.astype(float), _tracked(tracks, name)
        frames = np.round(np.linspace(0, oracle.shape[1] - 1, 9)).astype(int)[1:]
        moved = tracked[:, frames, :2] - tracked[:, :1, :2]
        err = np.linalg.norm(moved - (oracle[:, frames, :2] - oracle[:, :1, :2]), axis=-1)
        seen = oracle[:, frames, 2] > 0.5
        group, row = groups(ep), rows.setdefault(ep.meta["task"], {})
        for g in ("arm", "wrist", "fingers"):
            row.setdefault(g, []).extend(err[group == g][seen[group == g]])
        seen_all = oracle[:, 1:, 2] > 0.5
        row.setdefault("all", []).extend(np.linalg.norm(tracked[:, 1:, :2] - oracle[:, 1:, :2], axis=-1)[seen_all])
        row.setdefault("agreement", []).append(float(((tracked[:, 1:, 2] > 0.5) == seen_all).mean()))
    return {task: {g: {"median_px": float(np.median(v)), "p90_px": float(np.percentile(v, 90)), "n": len(v)}
                   for g, v in r.items() if g != "agreement"} | {"visibility_agreement": float(np.mean(r["agreement"]))}
            for task, r in sorted(rows.items())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("step", choices=("tracks", "errors", "build"))
    p.add_argument("--data", default="data/metaworld", help="a dataset built with the oracle tracker")
    p.add_argument("--tracks", default="data/swap/tracks", help="the lk+kinematic tracks, one .npz per episode")
    p.add_argument("--out", help="tracks: where to write them; build: the new dataset")
    p.add_argument("--variant", choices=VARIANTS)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--json")
    args = p.parse_args()
    if args.step == "tracks":
        if not args.out:
            p.error("tracks needs --out")
        Path(args.out).mkdir(parents=True, exist_ok=True)
        names = open_dataset(args.data).names
        with ProcessPoolExecutor(args.workers) as pool:
            for name in pool.map(_track_one, [args.data] * len(names), names, [args.out] * len(names)):
                print(name, flush=True)
    elif args.step == "build":
        if not (args.variant and args.out):
            p.error("build needs --variant and --out")
        build(args.data, args.tracks, args.variant, args.out)
    else:
        table = errors(args.data, args.tracks)
        print("| task | arm median / p90 (px) | wrist | fingers | all, every frame | visibility agreement |\n"
              "|---|---|---|---|---|---|")
        for task, r in table.items():
            print(f"| {task} | " + " | ".join(f"{r[g]['median_px']:.2f} / {r[g]['p90_px']:.2f}"
                                             for g in ("arm", "wrist", "fingers", "all"))
                  + f" | {r['visibility_agreement']:.3f} |")
        if args.json:
            Path(args.json).write_text(json.dumps({"code_version": code_version(), "data": args.data,
                                                    "tracks": args.tracks, "per_task": table}, indent=1))


if __name__ == "__main__":
    main()
