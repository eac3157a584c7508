"""Scripted-expert demonstrations saved as action-free videos for building flow datasets.

One episode per file, ``<task>_seed<seed>.npz`` (compressed), written atomically:

- ``rgb`` (F, H, W, 3) uint8, ``depth`` (F, H, W) float32 metres, ``robot_mask`` (F, H, W) bool,
- ``q`` (F, 7) arm joints (rad), ``gripper`` (F,) finger separation (m), ``step`` (F,) control step of each frame,
- ``camera`` (JSON of :meth:`Camera.to_dict`), ``instruction``, ``task``, ``seed``, ``success``.

The expert's actions are deliberately not stored: EC-Flow learns from videos without action labels.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .metaworld_env import expert
from .scene import Scene


@dataclass(frozen=True, eq=False)
class Demo:
    """A loaded demonstration (see the module docstring for the fields)."""

    rgb: np.ndarray
    depth: np.ndarray
    robot_mask: np.ndarray
    q: np.ndarray
    gripper: np.ndarray
    step: np.ndarray
    camera: dict
    instruction: str
    task: str
    seed: int
    success: bool

    @property
    def n_frames(self) -> int:
        return int(len(self.rgb))


def record_demo(task: str, seed: int, camera: str = "corner", width: int = 320, height: int = 240,
                every: int = 1, max_steps: int = 500, extra_steps: int = 10) -> Demo:
    """Run the scripted expert from the seeded start until success (plus ``extra_steps``), keeping every
    ``every``-th frame and the last one."""
    with Scene(task, seed, camera, width, height) as scene:
        policy = expert(scene.task.policy_class)
        frames: list = []

        def keep() -> None:
            obs = scene.observe(rgb=True)
            frames.append((obs.rgb, obs.depth.astype(np.float32), obs.robot_mask, obs.q, obs.gripper, obs.step))

        keep()
        success, after = False, 0
        while scene.steps < max_steps and after <= extra_steps:
            done, _ = scene.step(policy.get_action(scene.expert_observation()))
            success |= done
            after += int(success)
            if scene.steps % every == 0:
                keep()
        if frames[-1][5] != scene.steps:
            keep()
        cols = list(zip(*frames, strict=True))
        return Demo(np.stack(cols[0]), np.stack(cols[1]), np.stack(cols[2]), np.stack(cols[3]),
                    np.array(cols[4]), np.array(cols[5]), scene.camera().to_dict(), scene.task.instruction,
                    scene.task.name, int(seed), bool(success))


def save_demo(demo: Demo, folder: str | Path) -> Path:
    """Write ``demo`` to ``folder/<task>_seed<seed>.npz`` atomically (temporary file, then rename)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{demo.task}_seed{demo.seed}.npz"
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp.npz")
    os.close(fd)
    try:
        np.savez_compressed(tmp, rgb=demo.rgb, depth=demo.depth, robot_mask=demo.robot_mask, q=demo.q,
                            gripper=demo.gripper, step=demo.step, camera=json.dumps(demo.camera),
                            instruction=demo.instruction, task=demo.task, seed=demo.seed, success=demo.success)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def load_demo(path: str | Path) -> Demo:
    with np.load(path) as z:
        return Demo(z["rgb"], z["depth"], z["robot_mask"], z["q"], z["gripper"], z["step"],
                    json.loads(str(z["camera"])), str(z["instruction"]), str(z["task"]), int(z["seed"]),
                    bool(z["success"]))


def collect_demos(tasks: list[str], seeds: list[int], folder: str | Path, **record_options) -> list[Path]:
    """Record and save one demo per (task, seed), skipping files already there; a progress bar shows."""
    from tqdm import tqdm

    from .tasks import task_info

    folder = Path(folder)
    out = []
    jobs = [(task_info(t).name, s) for t in tasks for s in seeds]
    for task, seed in tqdm(jobs, unit="demo", desc="demos"):
        path = folder / f"{task}_seed{seed}.npz"
        if not path.exists():
            path = save_demo(record_demo(task, seed, **record_options), folder)
        out.append(path)
    return out
