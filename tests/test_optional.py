"""``import ecflow_opt`` chooses MuJoCo's headless backend only where the user has not chosen one."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ecflow_opt.errors import MissingDependencyError
from ecflow_opt.optional import require_mujoco


def _backend_after_import(env: dict) -> str:
    code = "import os, ecflow_opt; print(os.environ.get('MUJOCO_GL', ''))"
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          check=True).stdout.strip()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the headless default is for Linux")
def test_import_sets_osmesa_only_when_unset():
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "PYOPENGL_PLATFORM")}
    assert _backend_after_import(env) == "osmesa"
    assert _backend_after_import({**env, "MUJOCO_GL": "egl"}) == "egl"  # the user's choice stands
    assert _backend_after_import({**env, "DISPLAY": ":0"}) == ""  # a display: MuJoCo picks its own


def test_a_missing_optional_dependency_names_its_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    with pytest.raises(MissingDependencyError, match=r"ecflow-opt\[sim\]"):
        require_mujoco()
