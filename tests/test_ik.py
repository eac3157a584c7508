"""Damped-least-squares IK against configurations whose pose is known, within the joint limits."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ecflow_opt.ik import pose_error, solve_ik
from ecflow_opt.kinematics import eef_pose


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["franka", "sawyer"]))
def test_ik_reaches_a_reachable_pose_from_nearby(seed, name):
    from ecflow_opt import load_robot

    robot = load_robot(name)
    rng = np.random.default_rng(seed)
    q_true = robot.random_configuration(rng, margin=0.1)
    target = eef_pose(robot, q_true)
    q_init = np.clip(q_true + rng.uniform(-0.1, 0.1, robot.n_dof), robot.lower, robot.upper)
    q, err = solve_ik(robot, target, q_init)
    assert err < 1e-6
    assert np.linalg.norm(pose_error(target, eef_pose(robot, q))) < 1e-6
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)


def test_ik_stays_within_limits_and_reports_an_unreachable_target(franka):
    q0 = (franka.lower + franka.upper) / 2
    target = eef_pose(franka, q0)
    target[:3, 3] += np.array([3.0, 0.0, 0.0])  # 3 m away: beyond the arm's reach
    q, err = solve_ik(franka, target, q0)
    assert err > 1.0
    assert np.all(q >= franka.lower) and np.all(q <= franka.upper)


def test_pose_error_is_zero_at_the_target_and_signed():
    T = np.eye(4)
    T2 = T.copy()
    T2[:3, 3] = [0.1, -0.2, 0.3]
    np.testing.assert_allclose(pose_error(T2, T), [0.1, -0.2, 0.3, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(pose_error(T, T), 0.0, atol=1e-12)
