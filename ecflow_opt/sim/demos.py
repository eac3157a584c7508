"""Scripted-expert demonstrations recorded as action-free videos with the simulator's truth beside them.

:func:`record_demo` runs Meta-World's scripted expert from a seeded start and returns a
:class:`~ecflow_opt.data.Video` with RGB frames, metric depth, the robot's mask, arm and gripper joints, the
camera, and for every robot body its pose and the pixels where it is seen (what the oracle tracker needs).
The expert's actions are deliberately not kept: EC-Flow learns from videos without action labels.
:func:`collect_demos` saves one ``<task>_seed<seed>.npz`` per episode, atomically, skipping existing files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data.video import Video, read_video, save_video
from .metaworld_env import expert
from .scene import Scene

# Each suite's default camera is left out of an episode's name, so that single-camera datasets keep their names.
UNNAMED_CAMERAS = ("corner", "agentview")


def demo_name(task: str, seed: int, camera: str = "corner") -> str:
    """``<task>_seed<seed>`` from a suite's default camera, ``<task>_<camera>_seed<seed>`` from any other."""
    return f"{task}_seed{int(seed)}" if camera in UNNAMED_CAMERAS else f"{task}_{camera}_seed{int(seed)}"


class DemoRecorder:
    """Keeps a scene's frames and its simulator truth (see the module docstring) and makes the video."""

    COLUMNS = ("frames", "depth", "robot_mask", "body_index", "body_pose", "q", "gripper", "step")

    def __init__(self, scene):
        self.scene = scene
        self.body_of = np.full(scene.model.nbody + 1, -1, dtype=np.int16)  # MuJoCo body id (or -1) -> robot body
        self.body_of[scene.robot_bodies] = np.arange(len(scene.robot_bodies))
        self.cols: dict[str, list] = {k: [] for k in self.COLUMNS}

    def keep(self) -> None:
        scene = self.scene
        obs = scene.observe(rgb=True, perception="ideal")
        for key, val in (("frames", obs.rgb), ("depth", obs.depth.astype(np.float32)),
                         ("robot_mask", obs.robot_mask), ("body_index", self.body_of[obs.body]),
                         ("body_pose", scene.body_poses()), ("q", obs.q), ("gripper", scene.gripper_joints()),
                         ("step", obs.step)):
            self.cols[key].append(val)

    @property
    def last_step(self) -> int:
        return int(self.cols["step"][-1])

    def video(self, fps: float, success: bool, source: str) -> Video:
        scene = self.scene
        arrays = {k: np.stack(v) for k, v in self.cols.items() if k != "step"}
        body_names = tuple(scene.model.body(int(b)).name for b in scene.robot_bodies)
        meta = {"task": scene.task.name, "seed": int(scene.seed), "success": bool(success),
                "camera_name": scene.camera_name, "steps": [int(s) for s in self.cols["step"]], "source": source}
        name = demo_name(scene.task.name, scene.seed, scene.camera_name)
        return Video(fps=fps, instruction=scene.task.instruction, name=name, camera=scene.camera(),
                     body_names=body_names, meta=meta, **arrays)


def record_demo(task: str, seed: int, camera: str = "corner", width: int = 320, height: int = 240,
                every: int = 1, max_steps: int = 500, extra_steps: int = 10) -> Video:
    """Run the scripted expert from the seeded start until success (plus ``extra_steps``), keeping every
    ``every``-th control step's frame and the last one. ``meta`` holds task, seed, success and the control
    step of each frame."""
    with Scene(task, seed, camera, width, height) as scene:
        policy = expert(scene.task.policy_class)
        rec = DemoRecorder(scene)
        rec.keep()
        success, after = False, 0
        while scene.steps < max_steps and after <= extra_steps:
            done, _ = scene.step(policy.get_action(scene.expert_observation()))
            success |= done
            after += int(success)
            if scene.steps % every == 0:
                rec.keep()
        if rec.last_step != scene.steps:
            rec.keep()
        return rec.video(1.0 / (scene.dt * every), success, "metaworld scripted expert")


def collect_demos(tasks: list[str], seeds: list[int], folder: str | Path, **record_options) -> list[Path]:
    """Record and save one demo per (task, seed) as ``folder/<name>.npz`` (:func:`demo_name`), skipping files
    already there; a progress bar shows."""
    from tqdm import tqdm

    from .tasks import task_info

    folder = Path(folder)
    out = []
    camera = record_options.get("camera", "corner")
    jobs = [(task_info(t).name, s) for t in tasks for s in seeds]
    for task, seed in tqdm(jobs, unit="demo", desc="demos"):
        path = folder / f"{demo_name(task, seed, camera)}.npz"
        if not path.exists():
            save_video(record_demo(task, seed, **record_options), path)
        out.append(path)
    return out


def load_demo(path: str | Path) -> Video:
    """Read a demo saved by :func:`collect_demos`."""
    return read_video(path)
