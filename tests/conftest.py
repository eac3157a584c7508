"""Shared fixtures. Tests needing the ``sim`` extra skip cleanly when MuJoCo / Meta-World are missing."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest
from hypothesis import settings

# property-based tests draw the same examples on every run (CI must not pass or fail by chance)
settings.register_profile("deterministic", derandomize=True)
settings.load_profile("deterministic")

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


@pytest.fixture(scope="session")
def toy_flow_dataset(tmp_path_factory):
    """Two episodes a model must tell apart: a red square moving right ("push right") and a blue one moving
    down ("push down"); 64 points on the square, 12 frames, 64x48 images (model copy 32x32 is not used:
    the model copy is the frames themselves, 64x48)."""
    from ecflow_opt.data.store import Episode, FlowDataset

    ds = FlowDataset.create(tmp_path_factory.mktemp("toy") / "toy", small_size=(64, 48))
    rng = np.random.default_rng(0)
    for name, colour, step, text in (("right", (220, 30, 30), (1.5, 0.0), "push right"),
                                     ("down", (30, 30, 220), (0.0, 1.2), "push down")):
        F = 12
        frames = np.full((F, 48, 64, 3), 40, dtype=np.uint8)
        uv0 = rng.uniform([14, 10], [26, 22], (64, 2))
        tracks = np.zeros((64, F, 3), dtype=np.float32)
        for f in range(F):
            x, y = 12 + step[0] * f, 8 + step[1] * f
            frames[f, int(y) : int(y) + 16, int(x) : int(x) + 16] = colour
            tracks[:, f, :2] = uv0 + np.array(step) * f
            tracks[:, f, 2] = 1.0
        ds.add(Episode(name, frames, frames.copy(), tracks, np.ones((48, 64), bool), text, 10.0))
    return ds


def tiny_config(steps: int = 300, goal_branch: bool = True):
    """A model small enough to train in seconds on the toy dataset."""
    from ecflow_opt.learn.config import Config, ModelConfig, TrainConfig

    return Config(ModelConfig(horizon=4, image_size=(64, 48), width=48, depth=2, heads=4, goal_branch=goal_branch,
                              goal_size=(32, 24), goal_patch=8, goal_width=32, goal_depth=1, text_encoder="hash",
                              diffusion_steps=100),
                  TrainConfig(steps=steps, batch_size=8, n_points=32, lr=2e-3, goal_lr=2e-3, warmup=20,
                              ema_decay=0.95, start="first", samples_per_episode=4, log_every=10,
                              checkpoint_every=50, threads=2))


@pytest.fixture(scope="session")
def tiny_model(toy_flow_dataset, tmp_path_factory):
    """(path of model.pt, output folder) of a tiny model trained on the toy dataset (about 40 s: the tests
    that use it are marked ``slow``)."""
    pytest.importorskip("torch")
    from ecflow_opt.learn.train import train

    out = tmp_path_factory.mktemp("tiny")
    return train(toy_flow_dataset.path, tiny_config(), out, progress=False), out


@pytest.fixture(scope="session")
def handle_press_dataset(tmp_path_factory):
    """A one-episode Meta-World dataset (handle-press, seed 100, 80x60, oracle tracks)."""
    pytest.importorskip("metaworld")
    from ecflow_opt.data.build import BuildConfig
    from ecflow_opt.sim.collect import collect_metaworld

    return collect_metaworld(["handle-press"], [100], tmp_path_factory.mktemp("hp") / "hp",
                             BuildConfig(tracker="oracle", mask="simulator", n_points=256, small_size=(40, 30)),
                             progress=False, width=80, height=60)


URDF_ALL_JOINT_TYPES = """<?xml version="1.0"?>
<robot name="mixed">
  <link name="base"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="a"><collision><origin xyz="0 0 0.1"/><geometry><box size="0.05 0.05 0.2"/></geometry></collision></link>
  <link name="b"><collision><geometry><cylinder radius="0.03" length="0.2"/></geometry></collision></link>
  <link name="c"><collision><geometry><sphere radius="0.04"/></geometry></collision></link>
  <link name="d"><collision><geometry><box size="0.02 0.02 0.02"/></geometry></collision></link>
  <link name="tool"><collision><geometry><box size="0.01 0.01 0.05"/></geometry></collision></link>
  <joint name="j_rev" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0.1 0 0.2" rpy="0.3 -0.2 0.1"/><axis xyz="0.267 0.535 0.802"/>
    <limit lower="-2" upper="2" velocity="2" effort="10"/></joint>
  <joint name="j_cont" type="continuous"><parent link="a"/><child link="b"/>
    <origin xyz="0 0.05 0.3" rpy="0 0.5 0"/><axis xyz="0 0 1"/><limit velocity="3" effort="10"/></joint>
  <joint name="j_pri" type="prismatic"><parent link="b"/><child link="c"/>
    <origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-0.1" upper="0.2" velocity="0.5" effort="10"/></joint>
  <joint name="j_cont_unaligned" type="continuous"><parent link="c"/><child link="d"/>
    <origin xyz="0.05 0 0"/><axis xyz="0 0.6 -0.8"/><limit velocity="3" effort="10"/></joint>
  <joint name="j_fixed" type="fixed"><parent link="d"/><child link="tool"/>
    <origin xyz="0 0 0.07" rpy="1.0 0 0"/></joint>
</robot>
"""


@pytest.fixture
def mixed_robot(tmp_path):
    """A robot with a joint of every supported type: revolute (unaligned axis), continuous, prismatic, fixed."""
    path = tmp_path / "mixed.urdf"
    path.write_text(URDF_ALL_JOINT_TYPES)
    from ecflow_opt import load_robot

    return load_robot(path)
