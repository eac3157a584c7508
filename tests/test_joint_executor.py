"""Where the joint-level executor grasps, read off a plan's tool centre points."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite")

from ecflow_opt.sim.joint_executor import approach_direction, grasp_point  # noqa: E402


def test_a_grasp_under_the_first_closed_waypoint_when_the_hand_has_not_risen():
    # a long reach at one height (a door's lever): the last open waypoint is still 25 cm away
    tcps = np.array([[0.0, 0.0, 1.2], [0.0, 0.0, 1.1], [0.0, -0.25, 1.1], [0.05, -0.25, 1.15]])
    np.testing.assert_allclose(grasp_point(tcps, 1, 2), [0.0, -0.25, 1.1])


def test_a_grasp_under_the_last_open_waypoint_once_a_lift_is_under_way():
    # a pick: open above the cube, closed only when the cube is 8 cm up and moving over
    tcps = np.array([[0.3, 0.0, 1.0], [0.1, 0.0, 0.86], [0.1, 0.0, 0.83], [0.14, 0.0, 0.91]])
    np.testing.assert_allclose(grasp_point(tcps, 1, 3), [0.1, 0.0, 0.83])


def test_the_approach_runs_back_along_the_plan():
    point = np.array([0.0, -0.25, 1.1])
    path = np.array([[0.0, 0.1, 1.2], [0.0, 0.0, 1.1], [0.0, -0.24, 1.1]])  # the last one: 1 cm short
    np.testing.assert_allclose(approach_direction(path, point), [0.0, 1.0, 0.0])
    np.testing.assert_allclose(approach_direction(path[-1:], point), [0.0, 0.0, 1.0])  # none far enough: up
