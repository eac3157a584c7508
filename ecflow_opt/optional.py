"""Optional heavy dependencies: import them on first use, or raise an error naming the extra to install.

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is first imported. On a headless Linux
machine (no ``DISPLAY``) where the user has not chosen one, :func:`headless_rendering` chooses OSMesa,
which renders on CPU-only machines where EGL does not; ``import ecflow_opt`` calls it once.
"""

from __future__ import annotations

import importlib
import os
import sys

from .errors import MissingDependencyError


def headless_rendering() -> None:
    """Set ``MUJOCO_GL=osmesa`` (and ``PYOPENGL_PLATFORM``) on a headless Linux machine, unless the user set
    ``MUJOCO_GL``; must run before ``mujoco`` is first imported."""
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY") and sys.platform.startswith("linux"):
        os.environ["MUJOCO_GL"] = "osmesa"
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")


def require_mujoco():
    """Import and return ``mujoco``, or raise :class:`MissingDependencyError` naming the ``sim`` extra."""
    try:
        import mujoco
    except ImportError as exc:
        raise MissingDependencyError("mujoco", "sim") from exc
    return mujoco


def require(module: str, extra: str):
    """Import and return ``module``, or raise :class:`MissingDependencyError` naming ``extra``."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(module, extra) from exc
