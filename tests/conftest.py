"""Shared fixtures. Tests needing the ``sim`` extra skip cleanly when MuJoCo / Meta-World are missing."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

if "MUJOCO_GL" not in os.environ and sys.platform.startswith("linux"):
    os.environ["MUJOCO_GL"] = "osmesa"
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def franka():
    from ecflow_opt import load_robot

    return load_robot("franka")


@pytest.fixture(scope="session")
def sawyer():
    pytest.importorskip("mujoco")
    pytest.importorskip("metaworld")
    from ecflow_opt import load_robot

    return load_robot("sawyer")


@pytest.fixture(scope="session")
def door_env():
    """A live Meta-World door-open environment (seeded)."""
    pytest.importorskip("metaworld")
    import gymnasium as gym
    import metaworld  # noqa: F401  (registers the environments)

    env = gym.make("Meta-World/MT1", env_name="door-open-v3", seed=0)
    env.reset(seed=0)
    yield env.unwrapped
    env.close()


@pytest.fixture(scope="session")
def demo_video():
    """A recorded expert video with the simulator's truth: button-press, seed 100, every frame, 320x240."""
    pytest.importorskip("metaworld")
    from ecflow_opt.sim.demos import record_demo

    return record_demo("button-press", 100)
