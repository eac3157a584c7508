"""How far the first plan of a predicted flow lands from the oracle's, in metres, per task.

For each task and held-out seed, the first observation's flow from the released model and from the nearest
training demo is solved by the executor's own pipeline (``solve_horizon``, Sawyer, full mode, fingers excluded)
and compared with the plan solved from the oracle flow (the scripted expert's) of the same observation:
  - end-effector error: the distance between the solved hand positions at the same waypoint, mean over
    waypoints 1..T and at the last one;
  - grasp point (grasp tasks): the distance between the flow rule's grasp points (snapped onto the object as
    in the evaluation), and how often a predicted flow closes the gripper when the oracle's does;
  - the fraction of points the point filter removes (not visible, static, invalid depth).
The oracle's flow is itself an estimate of the expert's motion (solve error ~2 mm, see the README), so these
are errors of the prediction as executed, not of the pixels.

    python benchmarks/plan_error.py --seeds 0-9 --json results/plan_error.json
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import numpy as np

from ecflow_opt.eval.selection import parse_seeds, parse_tasks
from ecflow_opt.learn.nearest import NearestDemoFlow
from ecflow_opt.learn.predictor import FlowPredictor
from ecflow_opt.sim.executor import Executor, ExecutorConfig
from ecflow_opt.sim.oracle import OracleFlow
from ecflow_opt.sim.predicted_flow import PredictedFlow
from ecflow_opt.sim.scene import Scene

SOURCES = ("model", "nearest")


def first_plan(scene: Scene, source) -> dict:
    """Hand positions (T, 3) of the first plan's solve and the flow rule's grasp point (or None)."""
    executor = Executor(scene, source, ExecutorConfig())
    flow = source(scene)
    sol = executor._solve(flow)
    closed, seen = executor._gripper_closed(flow, sol, False)
    grasp = executor._grasp_point(sol, closed, seen) if sol.ok else None
    removed = sol.stats["removed"]
    filtered = sum(removed.get(k, 0) for k in ("not_visible", "static", "invalid_depth"))
    return {"ok": sol.ok, "hands": sol.eef_poses[:, :3, 3], "grasp": None if grasp is None else grasp[0],
            "filtered": filtered / flow.n_points}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", default="paper")
    p.add_argument("--seeds", default="0-9")
    p.add_argument("--model", default="models/metaworld_shift/model.pt")
    p.add_argument("--train", default="data/metaworld")
    p.add_argument("--json")
    args = p.parse_args()
    predictors = {"model": FlowPredictor.from_checkpoint(args.model), "nearest": NearestDemoFlow(args.train, 8)}
    rows: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for task in parse_tasks(args.tasks):
        for seed in parse_seeds(args.seeds):
            plans = {}
            with Scene(task, seed) as scene:
                oracle = OracleFlow(scene, seed=seed)
                plans["oracle"] = first_plan(scene, oracle)
                oracle.twin.close()
                for name in SOURCES:
                    plans[name] = first_plan(scene, PredictedFlow(predictors[name], seed=seed))
            truth = plans["oracle"]
            for name in SOURCES:
                plan = plans[name]
                rows[task][f"{name}_ok"].append(plan["ok"])
                rows[task][f"{name}_filtered"].append(plan["filtered"])
                if not (plan["ok"] and truth["ok"]):
                    continue
                err = np.linalg.norm(plan["hands"] - truth["hands"], axis=1)
                rows[task][f"{name}_eef_mm"].append(1000 * err.mean())
                rows[task][f"{name}_last_mm"].append(1000 * err[-1])
                if truth["grasp"] is not None:
                    rows[task][f"{name}_closes"].append(plan["grasp"] is not None)
                    if plan["grasp"] is not None:
                        rows[task][f"{name}_grasp_mm"].append(1000 * np.linalg.norm(plan["grasp"] - truth["grasp"]))
            print(task, seed, {k: round(float(v[-1]), 1) for k, v in rows[task].items() if v}, flush=True)
    summary = {t: {k: float(np.median(v)) if k.endswith("_mm") else float(np.mean(v)) for k, v in r.items() if v}
               for t, r in rows.items()}
    print("\n| task | model: EEF error (mm) | nearest | model: last waypoint | nearest | model: grasp | nearest |")
    print("|---|---|---|---|---|---|---|")
    for t, v in summary.items():
        cells = [v.get(f"{s}_{k}") for k in ("eef_mm", "last_mm", "grasp_mm") for s in SOURCES]
        print(f"| {t} | " + " | ".join("" if c is None else f"{c:.1f}" for c in cells) + " |")
    for s in SOURCES:
        print(f"{s}: point filter removes {np.mean([v[f'{s}_filtered'] for v in summary.values()]):.3f} of the points")
        print(f"{s}: median over tasks of the per-task median EEF error "
              f"{np.median([v[f'{s}_eef_mm'] for v in summary.values()]):.1f} mm")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"seeds": args.seeds, "model": args.model, "train": args.train, "per_task": summary,
                       "values": {t: {k: [float(x) for x in v] for k, v in r.items()} for t, r in rows.items()}},
                      f, indent=1)


if __name__ == "__main__":
    main()
