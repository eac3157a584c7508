"""Held-out accuracy and speed of a trained flow model, against two baselines measured in the same run.

On episodes whose initial states are not in training (Meta-World seeds 0-2 here; training used 100-104), for
the episode's own query points (400, spread over links) and T+1 frames uniformly spaced through the expert's
episode, the mean endpoint error (pixels, over points and frames 1..T) of:
  - the model (DDIM, --steps-main steps, seed 0), and the mean of 4 samples drawn in one batch,
  - zero motion (every point stays put),
  - the nearest training demo of the same task and camera (by first image), its flow replayed at the query points,
  - with --upright: the model given the image turned right side up (180°, as ``ecflow_opt.display`` shows it)
    and the queries turned with it, its prediction turned back: what the model would make of images that
    entered the library upright.
Then the model's error and sampling time (400 points x 8 frames, whole predict call) per number of DDIM steps;
with episodes from several cameras (AVDC's protocol), the errors per camera too.

    python benchmarks/flow_model.py --model models/metaworld_shift/model.pt --train data/metaworld \
        --heldout data/metaworld_heldout --json results/flow_model.json
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

import numpy as np
import torch

from ecflow_opt.data import open_dataset
from ecflow_opt.display import upright_uv
from ecflow_opt.learn import FlowPredictor
from ecflow_opt.learn.nearest import NearestDemoFlow, zero_motion_flow
from ecflow_opt.provenance import code_version


def endpoint_error(flow_uv: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    err = np.linalg.norm(flow_uv[:, 1:] - truth[:, 1:], axis=-1)
    return float(err.mean()), float(err[:, -1].mean())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="models/metaworld_shift/model.pt")
    p.add_argument("--train", default="data/metaworld")
    p.add_argument("--heldout", default="data/metaworld_heldout")
    p.add_argument("--steps", default="1,2,5,10,20,50", help="DDIM steps to sweep")
    p.add_argument("--steps-main", type=int, default=5)
    p.add_argument("--upright", action="store_true", help="also: the model on images turned right side up")
    p.add_argument("--json")
    args = p.parse_args()
    torch.set_num_threads(2)
    pred = FlowPredictor.from_checkpoint(args.model)
    T = pred.horizon
    nearest = NearestDemoFlow(args.train, T)
    held = open_dataset(args.heldout)
    per_task: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    per_camera: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    sweep = [int(s) for s in args.steps.split(",")]
    by_steps: dict[int, dict[str, list]] = {s: defaultdict(list) for s in sweep}
    for name in held.names:
        ep = held.load(name, frames=False)
        rgb = np.asarray(ep.frames[0])
        frames = np.round(np.linspace(0, ep.n_frames - 1, T + 1)).astype(int)
        truth = ep.tracks[:, frames, :2].astype(float)
        q = truth[:, 0]
        r, c = per_task[ep.meta["task"]], per_camera[ep.meta.get("camera_name", "corner")]
        rows = []
        if args.upright:
            turned = upright_uv(pred.predict(np.ascontiguousarray(rgb[::-1, ::-1]), ep.instruction,
                                             upright_uv(q, ep.camera), steps=args.steps_main).uv, ep.camera)
            rows.append(("model_upright", turned))
        for label, uv in (*rows, ("model", pred.predict(rgb, ep.instruction, q, steps=args.steps_main).uv),
                          ("model_mean4", pred.predict(rgb, ep.instruction, q, steps=args.steps_main, samples=4).uv),
                          ("zero", zero_motion_flow(q, T).uv),
                          ("nearest", nearest.predict(rgb, ep.instruction, q, camera=ep.camera).uv)):
            mean, last = endpoint_error(uv, truth)
            for group in (r, c):
                group[label].append(mean)
                group[label + "_last"].append(last)
        for s in sweep:
            t0 = time.perf_counter()
            flow = pred.predict(rgb, ep.instruction, q, steps=s)
            by_steps[s]["seconds"].append(time.perf_counter() - t0)
            by_steps[s]["epe"].append(endpoint_error(flow.uv, truth)[0])
            t0 = time.perf_counter()
            flow = pred.predict(rgb, ep.instruction, q, steps=s, samples=4)
            by_steps[s]["seconds4"].append(time.perf_counter() - t0)
            by_steps[s]["epe4"].append(endpoint_error(flow.uv, truth)[0])
    tasks = {t: {k: float(np.mean(v)) for k, v in r.items()} | {"episodes": len(r["model"])}
             for t, r in sorted(per_task.items())}
    keys = ["model", "model_mean4", "zero", "nearest", "model_last", "model_mean4_last", "zero_last", "nearest_last"]
    keys += ["model_upright", "model_upright_last"] if args.upright else []
    tasks["mean"] = {k: float(np.mean([tasks[t][k] for t in per_task])) for k in keys}
    print("| task | model EPE (px) | model, mean of 4 | zero motion | nearest demo | model / nearest | "
          "mean of 4 / nearest | final frame: model | zero | nearest |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for t, v in tasks.items():
        print(f"| {t} | {v['model']:.2f} | {v['model_mean4']:.2f} | {v['zero']:.2f} | {v['nearest']:.2f} | "
              f"{v['model'] / v['nearest']:.2f} | {v['model_mean4'] / v['nearest']:.2f} | {v['model_last']:.2f} | "
              f"{v['zero_last']:.2f} | {v['nearest_last']:.2f} |")
    cameras = {cam: {k: float(np.mean(v)) for k, v in r.items()} | {"episodes": len(r["model"])}
               for cam, r in sorted(per_camera.items())}
    if len(cameras) > 1:
        print("\n| camera | episodes | model EPE (px) | zero motion | nearest demo | model / nearest |")
        print("|---|---|---|---|---|---|")
        for cam, v in cameras.items():
            print(f"| {cam} | {v['episodes']} | {v['model']:.2f} | {v['zero']:.2f} | {v['nearest']:.2f} | "
                  f"{v['model'] / v['nearest']:.2f} |")
    if args.upright:
        m = tasks["mean"]
        print(f"\nimages turned upright: model EPE {m['model_upright']:.2f} px against {m['model']:.2f} px as the "
              f"camera gives them ({m['model_upright'] / m['model']:.1f}x; zero motion {m['zero']:.2f})")
    steps = {s: {"epe": float(np.mean(v["epe"])), "median_seconds": float(np.median(v["seconds"])),
                 "epe_mean4": float(np.mean(v["epe4"])), "median_seconds_mean4": float(np.median(v["seconds4"]))}
             for s, v in by_steps.items()}
    print("\n| DDIM steps | model EPE (px) | time, 400 points x 8 frames (median s) | mean of 4: EPE | time |")
    print("|---|---|---|---|---|")
    for s, v in steps.items():
        print(f"| {s} | {v['epe']:.2f} | {v['median_seconds']:.3f} | {v['epe_mean4']:.2f} | "
              f"{v['median_seconds_mean4']:.3f} |")
    if args.json:
        with open(args.json, "w") as f:
            trained = pred.trained | {"episodes": len(pred.trained.get("episodes", []))}
            json.dump({"model": args.model, "model_sha256": pred.sha256, "code": code_version(), "trained": trained,
                       "heldout": str(held.path), "steps_main": args.steps_main, "per_task": tasks,
                       "per_camera": cameras, "by_steps": steps}, f, indent=1)


if __name__ == "__main__":
    main()
