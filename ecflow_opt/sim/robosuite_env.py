"""Seeded robosuite environments with the Franka Panda (needs the ``robosuite`` extra).

The environment is used for its scene (the compiled MuJoCo model: arena, objects, the Panda on its mount, the
cameras), its seeded layouts and its task's own success check. Its controllers are not used: the scene steps
MuJoCo directly with joint torques (:mod:`ecflow_opt.sim.robosuite_scene`).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

from ..errors import InvalidInputError, MissingDependencyError
from ..optional import require_mujoco

ROBOSUITE_TASKS = ("Lift", "Door", "Stack", "PickPlaceCan", "NutAssemblySquare")
ROBOSUITE_INSTALL = ("bash setup.sh, or: pip install --no-deps robosuite==1.5.2 && pip install numba termcolor "
                     "(robosuite's own pins would pull numpy<2 through mink and a second OpenCV build)")


TASKS_BY_LOWER = {t.lower(): t for t in ROBOSUITE_TASKS}
"""Each task by its name in lower case: the command lines take names case aside."""


def robosuite_task_name(name: str) -> str:
    """The task of ``ROBOSUITE_TASKS`` that ``name`` names, case aside (``"lift"`` → ``"Lift"``)."""
    found = TASKS_BY_LOWER.get(str(name).strip().lower())
    if found is None:
        raise InvalidInputError(f"robosuite task must be one of {ROBOSUITE_TASKS} (case aside), got {name!r}")
    return found


def make_env(task: str, seed: int):
    """A reset robosuite ``task`` with the Panda whose object layout and initial joint noise are fixed by
    ``seed`` (same seed, same layout). No renderer of its own, no episode horizon."""
    if task not in ROBOSUITE_TASKS:
        raise InvalidInputError(f"robosuite task must be one of {ROBOSUITE_TASKS}, got {task!r}")
    require_mujoco()
    try:
        import robosuite
    except ImportError as exc:
        raise MissingDependencyError("robosuite", install=ROBOSUITE_INSTALL) from exc
    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
    env = robosuite.make(task, robots="Panda", has_renderer=False, has_offscreen_renderer=False,
                         use_camera_obs=False, ignore_done=True, hard_reset=False, seed=int(seed))
    env.reset()
    release_freed_memory()
    return env


def release_freed_memory() -> None:
    """Hand the C heap's freed pages back to the system (glibc's ``malloc_trim``; elsewhere nothing): building a
    robosuite environment frees about 120 MB of transient allocations that stay resident otherwise, and a
    worker's peak memory is the sum of what stays."""
    name = ctypes.util.find_library("c")
    libc = ctypes.CDLL(name) if name else None
    if libc is not None and hasattr(libc, "malloc_trim"):
        libc.malloc_trim(0)
