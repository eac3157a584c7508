"""Meta-World tasks: names, language instructions, the paper's push-or-grasp rule, and the published results of
the EC-Flow paper's nine tasks and of AVDC's eleven.

Any Meta-World 3 task works (``metaworld.env_dict.ALL_V3_ENVIRONMENTS``); the nine of the EC-Flow paper's
Table 1 carry hand-written instructions, other tasks get one made from their name.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import InvalidInputError

PAPER_TASKS = ("door-open", "door-close", "shelf-place", "button-press", "button-press-topdown",
               "faucet-close", "faucet-open", "handle-press", "hammer")

# AVDC's Meta-World protocol (Ko et al., ICLR 2024, Table 1): 11 tasks, each from 3 cameras.
AVDC_TASKS = ("door-open", "door-close", "basketball", "shelf-place", "button-press", "button-press-topdown",
              "faucet-close", "faucet-open", "handle-press", "hammer", "assembly")
AVDC_CAMERAS = ("corner", "corner2", "corner3")
METAWORLD_CAMERAS = ("corner", "corner2", "corner3", "corner4", "topview", "behindGripper", "gripperPOV")

_INSTRUCTIONS = {
    "door-open": "open the door",
    "door-close": "close the door",
    "shelf-place": "place the block on the shelf",
    "button-press": "press the button",
    "button-press-topdown": "press the button from the top",
    "faucet-close": "close the faucet",
    "faucet-open": "open the faucet",
    "handle-press": "press the handle down",
    "hammer": "hammer the nail",
    "basketball": "put the ball in the basket",
    "assembly": "put the ring on the peg",
}

# Tasks where the object must be held (the paper's "grasp" rule, from AVDC), with the MuJoCo bodies whose
# segmentation mask gives the grasp point. Every other task is "push": the gripper stays closed.
_GRASP_BODIES = {
    "shelf-place": ("obj",),
    "hammer": ("hammer",),
    "pick-place": ("obj",),
    "pick-place-wall": ("obj",),
    "pick-out-of-hole": ("obj",),
    "basketball": ("bsktball",),
    "bin-picking": ("obj",),
    "assembly": ("asmbly_peg",),
    "disassemble": ("asmbly_peg",),
    "peg-insert-side": ("peg",),
    "box-close": ("top_link",),
    "coffee-pull": ("obj",),
}

# where the expert's class name does not follow the task name
_POLICY_WORDS = {"peg-insert-side": "peg-insertion-side"}

# The paper's Table 1 (success over 25 seeds), columns in PAPER_TASKS order, then the average.
PAPER_RESULTS = {
    "BC-Scratch": (0.24, 0.36, 0.0, 0.36, 0.12, 0.20, 0.20, 0.36, 0.0, 0.204),
    "BC-R3M": (0.04, 0.60, 0.0, 0.36, 0.04, 0.24, 0.68, 0.52, 0.76, 0.360),
    "UniPi": (0.0, 0.36, 0.0, 0.12, 0.0, 0.04, 0.12, 0.16, 0.04, 0.093),
    "Diffusion Policy": (0.48, 0.48, 0.0, 0.40, 0.20, 0.24, 0.60, 0.24, 0.04, 0.298),
    "AVDC": (0.72, 0.92, 0.20, 0.60, 0.24, 0.56, 0.24, 0.84, 0.08, 0.489),
    "Track2Act": (0.88, 0.76, 0.04, 0.56, 0.40, 0.48, 0.88, 0.76, 0.24, 0.556),
    "EC-Flow (paper)": (0.96, 1.00, 0.04, 0.64, 1.00, 0.44, 1.00, 0.52, 0.88, 0.720),
}


# Published success on AVDC's protocol over the 3 cameras (fractions): per task in AVDC_TASKS order where the
# paper gives it (None where only the overall figure is published), then the overall. LangToMo: arXiv 2505.07817.
AVDC_RESULTS = {
    "BC-Scratch": (None, 0.162),
    "BC-R3M": (None, 0.154),
    "UniPi": (None, 0.061),
    "AVDC-Flow": (None, 0.137),
    "AVDC": ((0.720, 0.893, 0.373, 0.187, 0.600, 0.240, 0.533, 0.240, 0.813, 0.080, 0.067), 0.431),
    "LangToMo": (None, 0.536),
}


@dataclass(frozen=True)
class TaskInfo:
    """A Meta-World task as ecflow_opt uses it.

    Attributes:
        name: task name without version, e.g. ``"door-open"``.
        instruction: default language instruction.
        strategy: ``"grasp"`` or ``"push"`` (the paper's per-task gripper rule).
        grasp_bodies: MuJoCo bodies of the object to grasp (empty for push tasks).
    """

    name: str
    instruction: str
    strategy: str
    grasp_bodies: tuple[str, ...]

    @property
    def env_name(self) -> str:
        return f"{self.name}-v3"

    @property
    def policy_class(self) -> str:
        """Name of the scripted expert's class in ``metaworld.policies``."""
        words = _POLICY_WORDS.get(self.name, self.name)
        return "Sawyer" + "".join(part.capitalize() for part in words.split("-")) + "V3Policy"


def all_tasks() -> tuple[str, ...]:
    """Names of every Meta-World 3 task (needs the ``sim`` extra)."""
    from .metaworld_env import metaworld_envs

    return tuple(sorted(name[: -len("-v3")] for name in metaworld_envs()))


def task_info(name: str) -> TaskInfo:
    """The :class:`TaskInfo` of a task; ``name`` may carry the ``-v3`` suffix.

    Raises:
        InvalidInputError: not a Meta-World 3 task (the message lists the paper's nine).
    """
    base = name[: -len("-v3")] if name.endswith("-v3") else name
    if base not in _INSTRUCTIONS and base not in all_tasks():
        raise InvalidInputError(f"unknown Meta-World task {name!r}; the paper's tasks are {', '.join(PAPER_TASKS)} "
                                f"(see ecflow_opt.sim.all_tasks() for every task)")
    grasp = _GRASP_BODIES.get(base, ())
    return TaskInfo(base, _INSTRUCTIONS.get(base, base.replace("-", " ")), "grasp" if grasp else "push", grasp)
