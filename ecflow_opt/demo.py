"""``ecflow demo``: one Meta-World episode driven by the released flow model, saved as a video and a flow overlay.

``run_metaworld_demo`` builds the scene (task, seed) under the realistic perception (a depth sensor model, the
robot's kinematic mask, no segmentation), predicts EC-Flow from the first image, the instruction and points
sampled on the robot's mask with the checkpoint (default ``models/metaworld_realistic``, trained on tracked
video without simulator truth), solves the joint plan over the whole horizon,
time-parameterises it and executes it in closed loop (replanning when the hand stalls), with a progress bar
over the control steps. It writes ``<out>/<task>_seed<seed>.mp4`` (the rollout), ``..._flow.png`` (the first
predicted flow over its image) and ``..._result.json``.

``run_robosuite_demo`` (``ecflow demo --suite robosuite --task Lift``) runs a robosuite episode with the Panda at
the joint level, with the scripted expert's flow (the oracle), or with ``--flow model`` the robosuite flow
model's under the realistic perception (it does not succeed yet: docs/robosuite.md), and writes the same
three files.

``run_synthetic_demo`` (``ecflow demo --synthetic``) needs neither MuJoCo nor torch: it solves a synthetic
scene built from the robot's own geometry in every mode and compares the solved end-effector path with the
truth.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .errors import InvalidInputError
from .provenance import code_version

MODELS = Path(__file__).resolve().parent.parent / "models"
RELEASED_CHECKPOINT = MODELS / "metaworld_realistic" / "model.pt"
ROBOSUITE_CHECKPOINT = MODELS / "robosuite_50fps_roll25" / "model.pt"
LEARNED_EXECUTOR = {"after_grasp": "follow", "grasp_search_m": 0.06, "finger_reading": "relative-gap",
                    "retry_missed": True, "saturation_reflex": True, "hold_stiffness": 0.3, "side_grasp": True,
                    "release_past_held": True, "close_ratio": 0.9, "release_ratio": 0.2, "retry_stopped": True,
                    "retry_lost": True, "max_plans": 5, "frame_interval_s": 1.04, "clip_opening": True,
                    "own_frame": True, "release_on_stop": True}
"""How the executor runs a learned flow in the robosuite demo: as the learned test row ran (docs/robosuite.md)."""
DEMO_FLOWS = ("model", "oracle")


def released_checkpoint(path: Path = RELEASED_CHECKPOINT) -> Path:
    """A released flow model of the source tree (default the Meta-World release, ``models/metaworld_realistic``)."""
    if not path.is_file():
        raise InvalidInputError(f"the released checkpoint is not at {path} (it ships with the source "
                                "tree: install with `pip install -e .` from a clone, or pass --checkpoint PATH)")
    return path


def demo_flow_source(scene, flow: str, checkpoint: str | Path | None, seed: int, release: Path):
    """The demo's flow: the prediction of ``checkpoint`` (default the suite's ``release``) for ``model``, or the
    scripted expert's for ``oracle``; and the predictor (None for the oracle)."""
    if flow not in DEMO_FLOWS:
        raise InvalidInputError(f"flow must be one of {DEMO_FLOWS}, got {flow!r}")
    if flow == "oracle":
        from .sim.oracle import OracleFlow

        return OracleFlow(scene, seed=seed), None
    from .learn.predictor import FlowPredictor
    from .sim.predicted_flow import PredictedFlow

    predictor = FlowPredictor.from_checkpoint(checkpoint or released_checkpoint(release))
    return PredictedFlow(predictor, seed=seed), predictor


def run_metaworld_demo(task: str = "door-open", seed: int = 0, flow: str = "model", checkpoint: str | None = None,
                       mode: str = "full", out: str | Path = "demo", video_format: str = "mp4",
                       max_steps: int = 500, progress: bool = True, perception: str = "realistic") -> dict:
    """Run one episode and save its media (see the module docstring); returns the episode record with the
    paths of what was written under ``"files"``."""
    from tqdm import tqdm

    from .sim.executor import Executor, ExecutorConfig
    from .sim.recorder import Recorder
    from .sim.scene import Scene

    if flow not in DEMO_FLOWS:
        raise InvalidInputError(f"flow must be one of {DEMO_FLOWS}, got {flow!r}")
    config = ExecutorConfig(mode=mode, max_steps=max_steps)
    with Scene(task, seed, perception=perception) as scene:
        source, predictor = demo_flow_source(scene, flow, checkpoint, seed, RELEASED_CHECKPOINT)
        bar = tqdm(total=config.max_steps, unit="step", desc=f"{scene.task.name} seed {seed}", disable=not progress)

        recorder = Recorder(scene, then=lambda scene, plan, i: bar.update(scene.steps - bar.n))
        executor = Executor(scene, source, config, on_step=recorder)
        try:
            result = executor.run()
        finally:
            bar.close()
            twin = getattr(source, "twin", None)
            if twin is not None:
                twin.close()
        name = f"{scene.task.name}_seed{seed}"
        files = recorder.save(out, name, executor, video_format=video_format)
    record = {**result.to_dict(), "flow": flow, "mode": mode, "perception": perception,
              "checkpoint": str(checkpoint or RELEASED_CHECKPOINT) if flow == "model" else None,
              "checkpoint_sha256": predictor.sha256 if predictor is not None else None,
              "code_version": code_version()}
    files["result"] = Path(out) / f"{name}_result.json"
    files["result"].write_text(json.dumps(record, indent=1) + "\n")
    record["files"] = {k: str(v) for k, v in files.items()}
    return record


ROBOSUITE_VIDEO_TICKS = 33  # one frame every 33 ms of the 1 kHz control: 30 frames per second


def run_robosuite_demo(task: str = "Lift", seed: int = 0, out: str | Path = "demo", video_format: str = "mp4",
                       progress: bool = True, perception: str = "ideal", flow: str = "oracle",
                       checkpoint: str | None = None) -> dict:
    """One robosuite episode at the joint level, saved like the Meta-World demo: the flow of ``checkpoint``
    (default the robosuite release, ``models/robosuite_50fps_roll25/model.pt``, run with the executor settings of its
    test row) or the oracle's."""
    from tqdm import tqdm

    from .sim.joint_executor import JointExecutor, JointExecutorConfig
    from .sim.recorder import Recorder
    from .sim.robosuite_env import robosuite_task_name
    from .sim.robosuite_scene import RobosuiteScene

    if flow not in DEMO_FLOWS:
        raise InvalidInputError(f"flow must be one of {DEMO_FLOWS}, got {flow!r}")
    task = robosuite_task_name(task)  # `--task lift`, as the CLI is typed
    config = (JointExecutorConfig() if flow == "oracle" else
              JointExecutorConfig(**LEARNED_EXECUTOR))
    with RobosuiteScene(task, seed, perception=perception) as scene:
        source, predictor = demo_flow_source(scene, flow, checkpoint, seed, ROBOSUITE_CHECKPOINT)
        executor = JointExecutor(scene, source, config)
        recorder = Recorder(scene, every=ROBOSUITE_VIDEO_TICKS)
        bar = tqdm(total=int(config.max_seconds / scene.dt), unit="tick", desc=f"{task} seed {seed}",
                   disable=not progress)

        def tick(controller) -> None:
            recorder(scene, None, 0)
            if controller.tracking.ticks % 100 == 0:
                bar.update(controller.tracking.ticks - bar.n)

        executor.controller.on_tick = tick
        try:
            result = executor.run()
        finally:
            bar.close()
            if predictor is None:
                source.twin.close()
        name = f"{task}_seed{seed}"
        files = recorder.save(out, name, executor, video_format=video_format)
    record = {**result, "suite": "robosuite", "flow": flow, "perception": perception,
              "checkpoint": str(checkpoint or ROBOSUITE_CHECKPOINT) if predictor is not None else None,
              "checkpoint_sha256": predictor.sha256 if predictor is not None else None, "code_version": code_version()}
    files["result"] = Path(out) / f"{name}_result.json"
    files["result"].write_text(json.dumps(record, indent=1) + "\n")
    record["files"] = {k: str(v) for k, v in files.items()}
    return record


def run_synthetic_demo(robot: str = "franka", seed: int = 0) -> int:
    from .solve import MODES, solve_horizon
    from .synthetic import synthetic_scene
    from .timing import time_parameterize

    scene = synthetic_scene(robot, horizon=8, n_points=400, noise_px=0.5, occluded=0.2, outliers=0.1, seed=seed)
    truth = scene.eef_positions()
    print(f"robot {robot}: {scene.flow.n_points} points, horizon T={scene.flow.horizon}, "
          f"camera {scene.flow.camera.width}x{scene.flow.camera.height}")
    full = None
    print(f"{'mode':<9} {'ok':<5} {'kept':>4} {'eef err max [mm]':>17} {'residual [px]':>14} {'time [ms]':>10}  status")
    for mode in MODES:
        sol = solve_horizon(scene.flow, robot=robot, mode=mode)
        err = 1000 * np.linalg.norm(sol.eef_poses[:, :3, 3] - truth, axis=1).max()
        t_ms = 1000 * (sol.stats["solve_time_s"] + sol.stats["build_time_s"])
        res = f"{np.nanmean(sol.residual_px):>14.2f}" if np.any(np.isfinite(sol.residual_px)) else f"{'-':>14}"
        print(f"{mode:<9} {sol.ok!s:<5} {sol.stats['n_kept']:>4} {err:>17.2f} {res} {t_ms:>10.1f}  {sol.status}")
        if mode == "full" and sol.ok:
            full = sol
    if full is None:
        print("full mode did not give a trustworthy solution: nothing to time-parameterise")
        return 1
    traj = time_parameterize(full, scene.robot)
    _, qd, qdd = traj.sample(np.linspace(0.0, traj.duration, 2000))
    print(f"TOPP-RA trajectory through the full solution: {traj.duration:.2f} s, peak |qd|/v_max "
          f"{np.max(np.abs(qd) / scene.robot.velocity_limit):.3f}, peak |qdd|/a_max "
          f"{np.max(np.abs(qdd) / scene.robot.acceleration_limit):.3f}")
    return 0
