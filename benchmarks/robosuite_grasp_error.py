"""Where the executor's first plan grasps, against where the scripted expert grasps (robosuite, per task).

For each task and seed, the episode's first plan is made as ``python -m ecflow_opt.eval.robosuite`` makes it
(the source's flow from the first image, realistic perception, ``solve_horizon``, the fingers' reading); where
it closes the gripper, its grasp estimate (:func:`~ecflow_opt.sim.plan_grasp.grasp_estimate`) and the grasp
placed on the object the depth shows (``--grasp-search-m``) are compared with the expert's first closing target
from the same start, simulator truth: the yardstick. Per episode:
  - ``closes``: the first plan closes the gripper (1) or not (0);
  - ``grasp_cm``: the estimate's distance from the expert's grasp point (NaN where it does not close);
  - ``placed_cm``: the same after the placement on the object.
The timing of a flow does not enter these (unlike ``robosuite_flow_error.py``'s frame-by-frame figures): a demo
replayed on its own seed reads the expert's grasp to its tracks' and its solve's error. A source is
``name=model:CHECKPOINT`` or ``name=nearest:DATASET``; choices made from these belong on validation seeds (25-49)
or training data.

    python benchmarks/robosuite_grasp_error.py --seeds 25-34 \
        release=model:models/robosuite_50fps_dfit/model.pt nearest=nearest:data/robosuite_50fps_dfit --json F
"""

from __future__ import annotations

import json

import numpy as np
from robosuite_sources import gather, parse_sources, source_parser

from ecflow_opt.eval.selection import parse_robosuite_tasks, parse_seeds
from ecflow_opt.provenance import code_version

SETTINGS = {"ddim_steps": 5, "samples": 1, "select": "mean", "mode": "full", "camera": "agentview", "width": 320,
            "height": 240, "horizon": 8, "points": 400, "perception": "realistic"}
"""The learned rows' settings (``python -m ecflow_opt.eval.robosuite`` defaults, one sample)."""


def expert_grasp(scene) -> np.ndarray:
    """The target (m, world) of the scripted expert's first leg that closes the fingers, from the scene's state."""
    from ecflow_opt.sim.robosuite_experts import CLOSED_M, EXPERTS

    return next(leg.target for leg in EXPERTS[scene.task.name](scene) if leg.opening == CLOSED_M)


def one(job: tuple[str, int, dict[str, str], float]) -> tuple[str, int, dict[str, dict[str, float]]]:
    """Worker: every source's first plan of (task, seed) and its grasp against the expert's."""
    from ecflow_opt.eval.flow_sources import flow_source
    from ecflow_opt.sim.joint_executor import JointExecutor, JointExecutorConfig
    from ecflow_opt.sim.plan_grasp import grasp_begins, grasp_estimate
    from ecflow_opt.sim.robosuite_scene import RobosuiteScene

    task, seed, sources, search_m = job
    out = {}
    for name, spec in sources.items():
        kind, path = spec.split(":", 1)
        settings = {**SETTINGS, "flow": kind, "checkpoint": path if kind == "model" else None,
                    "train_data": path if kind == "nearest" else None}
        with RobosuiteScene(task, seed, perception="realistic") as scene:
            truth = expert_grasp(scene)
            executor = JointExecutor(scene, flow_source(settings, scene, seed),
                                     JointExecutorConfig(after_grasp="follow", grasp_search_m=search_m))
            planned = executor.plan()
            row = {"closes": 0.0, "grasp_cm": float("nan"), "placed_cm": float("nan")}
            if planned is not None and grasp_begins(planned[2]):
                _, point, way_in, _ = grasp_estimate(scene.robot, planned[1].waypoints, planned[2], planned[3])
                placed = executor.on_object(point, way_in)[0]
                row = {"closes": 1.0, "grasp_cm": 100.0 * float(np.linalg.norm(point - truth)),
                       "placed_cm": 100.0 * float(np.linalg.norm(placed - truth))}
            out[name] = row
    return task, seed, out


def main() -> None:
    p = source_parser(__doc__.splitlines()[0])
    p.add_argument("--grasp-search-m", type=float, default=0.06, help="the release's placement search (m)")
    args = p.parse_args()
    sources = parse_sources(args.sources)
    jobs = [(t, s, sources, args.grasp_search_m) for t in parse_robosuite_tasks(args.tasks)
            for s in parse_seeds(args.seeds)]
    rows = gather(one, jobs, args.workers,
                  lambda f: (f["closes"], round(f["grasp_cm"], 1), round(f["placed_cm"], 1)))
    print("\n| task | source | closes | grasp, median cm | placed, median cm | placed within 2 cm |\n"
          "|---|---|---|---|---|---|")
    for task, per in rows.items():
        for name, fig in per.items():
            placed = np.array(fig["placed_cm"])
            print(f"| {task} | {name} | {int(sum(fig['closes']))}/{len(fig['closes'])} | "
                  f"{np.nanmedian(fig['grasp_cm']):.1f} | {np.nanmedian(placed):.1f} | {int(np.sum(placed < 2.0))} |")
    if args.json:
        from ecflow_opt.learn.checkpoint import file_sha256

        with open(args.json, "w") as f:
            hashes = {n: file_sha256(s.split(":", 1)[1]) for n, s in sources.items() if s.startswith("model:")}
            json.dump({"seeds": args.seeds, "sources": sources, "grasp_search_m": args.grasp_search_m,
                       "code_version": code_version(), "checkpoint_sha256": hashes,
                       "values": {t: {n: dict(v) for n, v in r.items()} for t, r in rows.items()}}, f, indent=1)


if __name__ == "__main__":
    main()
