"""MuJoCo and Meta-World integration (needs the ``sim`` extra: ``pip install 'ecflow-opt[sim]'``)."""

from __future__ import annotations

import os
import sys


def headless_rendering() -> None:
    """Choose OSMesa for MuJoCo's offscreen rendering on a headless Linux machine (it works on CPU-only
    machines where EGL does not), unless the user chose a backend. It must run before ``mujoco`` is
    first imported; ``import ecflow_opt`` calls it."""
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY") and sys.platform.startswith("linux"):
        os.environ["MUJOCO_GL"] = "osmesa"
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")


headless_rendering()


def require_mujoco():
    """Import and return ``mujoco``, or raise :class:`MissingDependencyError` naming the ``sim`` extra."""
    try:
        import mujoco
    except ImportError as exc:
        from ..errors import MissingDependencyError

        raise MissingDependencyError("mujoco", "sim") from exc
    return mujoco


_LAZY = {
    "Scene": "scene", "Observation": "scene", "OracleFlow": "oracle", "Executor": "executor",
    "ExecutorConfig": "executor", "EpisodeResult": "executor", "record_demo": "demos", "load_demo": "demos",
    "collect_demos": "demos", "task_info": "tasks", "all_tasks": "tasks", "PAPER_TASKS": "tasks",
}
__all__ = ["headless_rendering", "require_mujoco", *_LAZY]


def __getattr__(name: str):
    """``from ecflow_opt.sim import Scene`` and friends, imported on first use (MuJoCo stays unloaded until then)."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
