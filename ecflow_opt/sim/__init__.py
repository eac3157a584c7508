"""MuJoCo and Meta-World integration (needs the ``sim`` extra: ``pip install 'ecflow-opt[sim]'``)."""

from __future__ import annotations

from ..optional import headless_rendering, require_mujoco

_LAZY = {
    "Scene": "scene", "Observation": "scene", "OracleFlow": "oracle", "Executor": "executor",
    "ExecutorConfig": "executor", "EpisodeResult": "executor", "record_demo": "demos", "load_demo": "demos",
    "collect_demos": "demos", "collect_metaworld": "collect", "task_info": "tasks", "all_tasks": "tasks",
    "PAPER_TASKS": "tasks",
}
__all__ = ["headless_rendering", "require_mujoco", *_LAZY]


def __getattr__(name: str):
    """``from ecflow_opt.sim import Scene`` and friends, imported on first use (MuJoCo stays unloaded until then)."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
