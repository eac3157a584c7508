"""robosuite tasks with the Panda: instructions, the push-or-grasp rule, the objects their experts read.

The objects are privileged state: only the scripted experts (inside the oracle's twin and the demo recorder)
read them, never the learned path.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import InvalidInputError
from .robosuite_env import ROBOSUITE_TASKS


@dataclass(frozen=True)
class RobosuiteTask:
    """A robosuite task: its name, instruction, whether the gripper must hold an object, and the bodies of the
    objects its expert reads (privileged)."""

    name: str
    instruction: str
    grasp: bool
    objects: tuple[str, ...]


_TASKS = {
    "Lift": RobosuiteTask("Lift", "lift the red cube", True, ("cube_main",)),
    "Door": RobosuiteTask("Door", "open the door", True, ("Door_handle",)),
    "Stack": RobosuiteTask("Stack", "stack the red cube on the green cube", True, ("cubeA_main", "cubeB_main")),
    "PickPlaceCan": RobosuiteTask("PickPlaceCan", "put the can in its bin", True, ("Can_main",)),
    "NutAssemblySquare": RobosuiteTask("NutAssemblySquare", "put the square nut on its peg", True,
                                       ("SquareNut_main",)),
}
assert tuple(_TASKS) == ROBOSUITE_TASKS


def robosuite_task(name: str) -> RobosuiteTask:
    if name not in _TASKS:
        raise InvalidInputError(f"robosuite task must be one of {ROBOSUITE_TASKS}, got {name!r}")
    return _TASKS[name]
