"""The scripted robosuite experts solve their tasks at the joint level, within the limits."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite")

from ecflow_opt.sim.joint_control import JointController  # noqa: E402
from ecflow_opt.sim.robosuite_experts import EXPERTS, run_legs  # noqa: E402
from ecflow_opt.sim.robosuite_scene import RobosuiteScene  # noqa: E402


@pytest.mark.slow
@pytest.mark.parametrize("task", sorted(EXPERTS))
def test_the_expert_succeeds_with_joint_level_control(task):
    with RobosuiteScene(task, seed=0) as scene:
        control = JointController(scene)
        assert run_legs(control, EXPERTS[task](scene))
        assert control.success and control.tracking.refused_commands == 0
        assert np.max(control.tracking.max_rad()) <= 0.02


def test_tasks_without_an_expert_say_so():
    from ecflow_opt.errors import InvalidInputError

    missing = [t for t in ("Door", "NutAssemblySquare") if t not in EXPERTS]
    if missing:
        with RobosuiteScene(missing[0], seed=0) as scene, pytest.raises(InvalidInputError, match="no scripted"):
            scene.expert_states(10, 1)
