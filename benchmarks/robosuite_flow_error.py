"""How far predicted robosuite flows land from the expert's, in pixels, per task and source.

For each task and seed, the first observation's oracle flow (the scripted expert's motion from the seeded start,
simulator truth: the yardstick) fixes N query points; every source then predicts the same points' tracks from the
same image (realistic perception: the RGB image and the calibrated camera). Compared with the oracle's over frames
1..T where both see a point:
  - ``hand_px``: the mean pixel error of the points on the hand (bodies named ``gripper*``), mean over frames;
  - ``hand_last_px``: the same at frame T (where the task ends);
  - ``moving_px``: the mean error of the points the oracle moves more than ``MOVING_PX``;
  - ``hand_cm``: ``hand_px`` at the hand's frame-0 depth (z · px / f), centimetres;
  - ``tcp3d_cm``: each flow solved as the executor solves its first plan (``solve_horizon``, full mode, the
    fingers left out), the distance between its tool centre point and the oracle plan's at waypoints 1..T, mean
    (the image-plane figures cannot see an error along the camera's ray); NaN where a solve fails;
  - ``tcp3d_free_cm``: the same with the free-space term (``solve_horizon(..., free_space=)``: the visible
    points held in front of the surfaces the depth image shows, :mod:`ecflow_opt.free_space`), and
    ``oracle_free_cm``, the oracle plan's own shift under that term (what it costs a true flow).
A source is ``name=model:CHECKPOINT`` or ``name=nearest:DATASET``. Choices made from these figures belong on
validation seeds (25-49).

    python benchmarks/robosuite_flow_error.py --seeds 25-34 \
        release=model:models/robosuite_50fps/model.pt nearest5=nearest:data/robosuite_50fps --json F
"""

from __future__ import annotations

import json

import numpy as np
from robosuite_sources import gather, parse_sources, source_parser

from ecflow_opt.eval.selection import parse_robosuite_tasks, parse_seeds
from ecflow_opt.provenance import code_version

MOVING_PX = 5.0  # a point the oracle moves less than this over the horizon counts as static
HORIZON = 8
POINTS = 400
_SOURCES: dict[str, object] = {}  # per worker: each predictor loads once


def _predictor(spec: str):
    if spec not in _SOURCES:
        kind, path = spec.split(":", 1)
        if kind == "model":
            import torch

            from ecflow_opt.learn.predictor import FlowPredictor

            torch.set_num_threads(1)
            _SOURCES[spec] = FlowPredictor.from_checkpoint(path)
        elif kind == "nearest":
            from ecflow_opt.learn.nearest import NearestDemoFlow

            _SOURCES[spec] = NearestDemoFlow(path, HORIZON)
        else:
            raise SystemExit(f"a source is model:PATH or nearest:DATASET, got {spec!r}")
    return _SOURCES[spec]


def errors(truth_uv: np.ndarray, truth_vis: np.ndarray, uv: np.ndarray, vis: np.ndarray, hand: np.ndarray,
           z_hand: float, fx: float) -> dict[str, float]:
    """The figures of one predicted flow (N, T+1, 2) against the oracle's, frames 1..T (see the module)."""
    both = (truth_vis[:, 1:] > 0.5) & (vis[:, 1:] > 0.5)
    err = np.linalg.norm(uv[:, 1:] - truth_uv[:, 1:], axis=-1)
    moving = np.linalg.norm(truth_uv - truth_uv[:, :1], axis=-1).max(axis=1) > MOVING_PX

    def mean_over_frames(points: np.ndarray, frames) -> float:
        per_frame = [err[both[:, f] & points, f].mean() for f in frames if (both[:, f] & points).any()]
        return float(np.mean(per_frame)) if per_frame else float("nan")

    last = err.shape[1] - 1
    hand_px = mean_over_frames(hand, range(last + 1))
    return {"hand_px": hand_px, "hand_last_px": mean_over_frames(hand, [last]),
            "moving_px": mean_over_frames(moving, range(last + 1)), "hand_cm": 100.0 * hand_px * z_hand / fx}


def tcp_path(flow, robot, fingers: tuple[str, ...], surface: np.ndarray | None = None) -> np.ndarray | None:
    """The tool centre point's positions (T+1, 3) of the flow's first-plan solve (with the free-space term
    where a ``surface`` is given), or None where it fails."""
    from ecflow_opt.kinematics import frame_poses
    from ecflow_opt.sim.robosuite_experts import TCP_FRAME
    from ecflow_opt.solve import solve_horizon

    sol = solve_horizon(flow, robot, mode="full", exclude_links=fingers, free_space=surface)
    return frame_poses(robot, sol.waypoints, [TCP_FRAME])[:, 0, :3, 3] if sol.ok else None


def path_error_cm(path: np.ndarray | None, truth: np.ndarray | None) -> float:
    """The mean distance (cm) of two tool-centre-point paths over waypoints 1..T; NaN where either is None."""
    return float("nan") if path is None or truth is None else 100.0 * float(
        np.linalg.norm(path[1:] - truth[1:], axis=1).mean())


def one(job: tuple[str, int, dict[str, str]]) -> tuple[str, int, dict[str, dict[str, float]]]:
    """Worker: the oracle flow of (task, seed)'s first observation and every source's prediction of it."""
    import mujoco

    from ecflow_opt.free_space import surface_depth
    from ecflow_opt.gripper import finger_names
    from ecflow_opt.sim.oracle import OracleFlow
    from ecflow_opt.sim.robosuite_scene import RobosuiteScene

    task, seed, sources = job
    with RobosuiteScene(task, seed, perception="realistic") as scene:
        oracle = OracleFlow(scene, horizon=HORIZON, n_points=POINTS, seed=seed)
        try:
            truth = oracle(scene)
        finally:
            oracle.twin.close()
        ideal = scene.observe(rgb=False, perception="ideal")
        obs = scene.observe(rgb=True)
        q0 = truth.uv[:, 0]
        u, v = np.round(q0).astype(int).T
        names = [mujoco.mj_id2name(scene.model, mujoco.mjtObj.mjOBJ_BODY, int(b)) or "" for b in ideal.body[v, u]]
        hand = np.array(["gripper" in n for n in names])
        z_hand = float(np.median(ideal.depth[v[hand], u[hand]])) if hand.any() else float("nan")
        fingers = finger_names(scene.robot)
        truth_tcp = tcp_path(truth, scene.robot, fingers)
        surface = surface_depth(obs.depth, obs.robot_mask)
        oracle_free_cm = path_error_cm(tcp_path(truth, scene.robot, fingers, surface), truth_tcp)
        out = {}
        for name, spec in sources.items():
            flow = _predictor(spec).predict(obs.rgb, scene.task.instruction, q0, camera=obs.camera, q0=obs.q,
                                            depth=obs.depth, seed=seed).replace(gripper0=truth.gripper0)
            out[name] = errors(truth.uv, truth.visible, flow.uv, flow.visible, hand, z_hand, obs.camera.K[0, 0])
            out[name]["tcp3d_cm"] = path_error_cm(tcp_path(flow, scene.robot, fingers), truth_tcp)
            out[name]["tcp3d_free_cm"] = path_error_cm(tcp_path(flow, scene.robot, fingers, surface), truth_tcp)
            out[name]["oracle_free_cm"] = oracle_free_cm
    return task, seed, out


def main() -> None:
    p = source_parser(__doc__.splitlines()[0])
    args = p.parse_args()
    sources = parse_sources(args.sources)
    jobs = [(t, s, sources) for t in parse_robosuite_tasks(args.tasks) for s in parse_seeds(args.seeds)]
    rows = gather(one, jobs, args.workers,
                  lambda f: (round(float(f["hand_cm"]), 1), round(f["tcp3d_cm"], 1), round(f["tcp3d_free_cm"], 1)))
    keys = ("hand_px", "hand_last_px", "moving_px", "hand_cm", "tcp3d_cm", "tcp3d_free_cm", "oracle_free_cm")
    print("\n| task | source | " + " | ".join(keys) + " |\n|---|---|" + "---|" * len(keys))
    for task, per in rows.items():
        for name, fig in per.items():
            print(f"| {task} | {name} | " + " | ".join(f"{np.nanmedian(fig[k]):.1f}" for k in keys) + " |")
    for name in sources:
        every = [x for r in rows.values() for x in r[name]["hand_cm"]]
        tcp = [x for r in rows.values() for x in r[name]["tcp3d_cm"]]
        free = [x for r in rows.values() for x in r[name]["tcp3d_free_cm"]]
        print(f"{name}: median over all episodes, hand {np.nanmedian(every):.1f} cm, tool centre point in 3D "
              f"{np.nanmedian(tcp):.1f} cm, with free space {np.nanmedian(free):.1f} cm")
    if args.json:
        with open(args.json, "w") as f:
            hashes = {n: _predictor(spec).sha256 for n, spec in sources.items() if spec.startswith("model:")}
            json.dump({"seeds": args.seeds, "sources": sources, "code_version": code_version(),
                       "checkpoint_sha256": hashes,
                       "values": {t: {n: dict(v) for n, v in r.items()} for t, r in rows.items()}}, f, indent=1)


if __name__ == "__main__":
    main()
