"""MuJoCo and Meta-World integration (needs the ``sim`` extra: ``pip install 'ecflow-opt[sim]'``)."""

from __future__ import annotations

import os
import sys

# Headless rendering: OSMesa works on CPU-only machines where EGL does not; respect a user's choice.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY") and sys.platform.startswith("linux"):
    os.environ["MUJOCO_GL"] = "osmesa"
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")


def require_mujoco():
    """Import and return ``mujoco``, or raise :class:`MissingDependencyError` naming the ``sim`` extra."""
    try:
        import mujoco
    except ImportError as exc:
        from ..errors import MissingDependencyError

        raise MissingDependencyError("mujoco", "sim") from exc
    return mujoco
