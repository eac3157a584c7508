"""Which episodes to run: seeds and Meta-World or robosuite task names as the command lines take them."""

from __future__ import annotations

from ..errors import InvalidInputError
from ..sim.robosuite_env import ROBOSUITE_TASKS, TASKS_BY_LOWER
from ..sim.tasks import AVDC_CAMERAS, AVDC_TASKS, METAWORLD_CAMERAS, PAPER_TASKS, task_info


def parse_seeds(text: str) -> list[int]:
    """``"0-24"``, ``"3"`` or ``"0,2,5-7"`` to a sorted list of seeds."""
    seeds: set[int] = set()
    for part in (p.strip() for p in text.split(",")):
        lo, _, hi = part.partition("-")
        if not part:
            continue
        if not lo.isdigit() or (hi and not hi.isdigit()) or (hi and int(hi) < int(lo)):
            raise InvalidInputError(f"seeds must look like '0-24' or '0,3,5-7', got {text!r}")
        seeds.update(range(int(lo), int(hi or lo) + 1))
    if not seeds:
        raise InvalidInputError("no seeds given")
    return sorted(seeds)


def parse_tasks(text: str) -> list[str]:
    """Comma-separated task names, ``"paper"`` for the EC-Flow paper's nine or ``"avdc"`` for AVDC's eleven."""
    named = {"paper": PAPER_TASKS, "avdc": AVDC_TASKS}
    names = list(named[text]) if text in named else [t.strip() for t in text.split(",") if t.strip()]
    return [task_info(n).name for n in names]  # validates, strips "-v3"


def parse_cameras(text: str) -> list[str]:
    """Comma-separated Meta-World camera names, or ``"avdc"`` for AVDC's three (corner, corner2, corner3)."""
    names = list(AVDC_CAMERAS) if text == "avdc" else [c.strip() for c in text.split(",") if c.strip()]
    unknown = [c for c in names if c not in METAWORLD_CAMERAS]
    if unknown or not names or len(set(names)) < len(names):
        raise InvalidInputError(f"cameras must be distinct names of {', '.join(METAWORLD_CAMERAS)} (or avdc), "
                                f"got {text!r}")
    return names


def parse_robosuite_tasks(text: str) -> list[str]:
    """Comma-separated robosuite task names (``"Lift,Door"``), each one of ``ROBOSUITE_TASKS``, case aside."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [t for t in names if t.lower() not in TASKS_BY_LOWER]
    if unknown or not names:
        raise InvalidInputError(f"unknown robosuite tasks {unknown}; choose from {', '.join(ROBOSUITE_TASKS)}")
    return [TASKS_BY_LOWER[t.lower()] for t in names]
