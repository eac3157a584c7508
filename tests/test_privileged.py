"""The learned-flow agent uses what a real robot has: its camera, its joint and gripper state, its model.

An episode with the released model runs while every privileged door is locked: the scripted expert, the
simulator's state snapshots, and the environment's object-pose accessors, which only the simulator's own step
(physics, reward and the success judge) may open.
"""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("metaworld")
pytest.importorskip("torch")

from ecflow_opt.sim import demos, executor, metaworld_env  # noqa: E402
from ecflow_opt.sim import scene as scene_module  # noqa: E402
from ecflow_opt.sim.scene import Scene  # noqa: E402

RELEASE = Path(__file__).resolve().parent.parent / "models" / "metaworld_shift" / "model.pt"
OBJECT_ACCESSORS = ("_get_pos_objects", "_get_quat_objects", "_get_obs", "_get_curr_obs_combined_no_goal")


class Locks:
    """Patches that raise when the agent reaches for privileged state; ``inside_step`` marks the simulator."""

    def __init__(self, monkeypatch):
        self.monkeypatch, self.inside_step, self.tried = monkeypatch, False, []
        real_step = Scene.step

        def step(scene, action):
            self.inside_step = True
            try:
                return real_step(scene, action)
            finally:
                self.inside_step = False

        monkeypatch.setattr(Scene, "step", step)
        for name in ("get_state", "set_state", "expert_observation"):
            monkeypatch.setattr(Scene, name, self.forbidden(f"Scene.{name}"))
        for module in (metaworld_env, scene_module, demos):  # the oracle's expert runs in Scene.expert_states
            monkeypatch.setattr(module, "expert", self.forbidden("the scripted expert"))

    def forbidden(self, what: str, real=None):
        def call(*args, **kwargs):
            if real is not None and self.inside_step:
                return real(*args, **kwargs)
            self.tried.append(what)
            raise AssertionError(f"the learned-flow agent read privileged state: {what}")

        return call

    def lock_objects(self, scene: Scene) -> None:
        for name in OBJECT_ACCESSORS:
            self.monkeypatch.setattr(scene.env, name, self.forbidden(f"env.{name}", getattr(scene.env, name)))


@pytest.mark.slow
@pytest.mark.parametrize("task", ["handle-press", "shelf-place"])  # a push task, and a grasp with snapping
def test_learned_flow_episode_reads_no_privileged_state(monkeypatch, task):
    from ecflow_opt.learn.predictor import FlowPredictor
    from ecflow_opt.sim.predicted_flow import PredictedFlow

    locks = Locks(monkeypatch)
    predictor = FlowPredictor.from_checkpoint(RELEASE)
    with Scene(task, seed=0) as scene:
        locks.lock_objects(scene)
        with pytest.raises(AssertionError, match="privileged"):  # the locks hold outside the step
            scene.env._get_pos_objects()
        locks.tried.clear()
        run = executor.Executor(scene, PredictedFlow(predictor, seed=0), executor.ExecutorConfig(max_steps=300))
        result = run.run()
    assert locks.tried == []
    assert result.success, result.status  # the release solves seed 0 of both (docs/results.md)


@pytest.mark.slow
def test_realistic_perception_reads_no_segmentation(monkeypatch):
    """Under realistic perception the agent sees no segmentation either: the mask is the robot's kinematic
    render, the grasp object is found in the depth image."""
    from ecflow_opt.learn.predictor import FlowPredictor
    from ecflow_opt.sim.predicted_flow import PredictedFlow

    locks = Locks(monkeypatch)
    for name in ("render_geoms", "render_bodies", "body_mask"):
        monkeypatch.setattr(Scene, name, locks.forbidden(f"Scene.{name} (segmentation)"))
    predictor = FlowPredictor.from_checkpoint(RELEASE)
    with Scene("shelf-place", seed=26, perception="realistic") as scene:
        locks.lock_objects(scene)
        obs = scene.observe()
        assert obs.body is None and obs.robot_mask.any() and obs.perception == "realistic"
        run = executor.Executor(scene, PredictedFlow(predictor, seed=0), executor.ExecutorConfig(max_steps=120))
        result = run.run()
    assert locks.tried == []
    assert result.plans >= 1 and run.last_solution.ok  # it planned from what the sensors gave
