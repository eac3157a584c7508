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

    missing = [t for t in ("NutAssemblySquare",) if t not in EXPERTS]
    if missing:
        with RobosuiteScene(missing[0], seed=0) as scene, pytest.raises(InvalidInputError, match="no scripted"):
            scene.expert_states(10, 1)


@pytest.mark.slow
def test_an_expert_restarted_while_holding_goes_on_from_its_grasp():
    from ecflow_opt.sim.robosuite_experts import CLOSED_M, door_legs

    with RobosuiteScene("Door", seed=1) as scene:
        control = JointController(scene)
        legs = door_legs(scene)
        grasp = next(i for i, leg in enumerate(legs) if leg.opening == CLOSED_M)
        assert run_legs(control, legs[: grasp + 2])  # grasped, the lever turned part of the way
        again = door_legs(scene)
        assert all(leg.opening == CLOSED_M for leg in again)  # no second approach
        assert len(again) < len(legs) - grasp
        assert run_legs(control, again) and control.success
