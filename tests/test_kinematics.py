"""Symbolic (CasADi) forward kinematics against pinocchio's numeric FK."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

from ecflow_opt import casadi_fk, frame_poses
from ecflow_opt.kinematics import pinocchio_configuration, symbolic_frame_poses


def _compare_all_links(robot, n_configs: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    frames = list(dict.fromkeys([*robot.link_names, robot.eef_frame]))
    fk = casadi_fk(robot, frames)
    worst = 0.0
    for _ in range(n_configs):
        q = robot.random_configuration(rng)
        symbolic = np.stack([np.array(T) for T in fk(q)])
        numeric = frame_poses(robot, q, frames)
        worst = max(worst, float(np.abs(symbolic - numeric).max()))
    return worst


def test_casadi_fk_matches_pinocchio_franka(franka):
    assert _compare_all_links(franka, 200, seed=0) < 1e-9


def test_casadi_fk_matches_pinocchio_sawyer(sawyer):
    assert _compare_all_links(sawyer, 200, seed=1) < 1e-9


def test_every_joint_type_and_axis(mixed_robot):
    robot = mixed_robot
    assert robot.n_dof == 4
    assert robot.eef_frame == "tool"  # deepest body frame by default
    assert np.isinf(robot.lower[1]) and np.isinf(robot.upper[3])  # continuous joints are unbounded
    assert robot.model.nq == 6  # two continuous joints carry (cos, sin) in pinocchio
    assert _compare_all_links(robot, 200, seed=2) < 1e-9


def test_continuous_joint_configuration_mapping(mixed_robot):
    q = np.array([0.3, 2.5, 0.05, -1.0])
    pin_q = pinocchio_configuration(mixed_robot, q)
    assert pin_q.shape == (6,)
    np.testing.assert_allclose(pin_q[1:3], [np.cos(2.5), np.sin(2.5)])


def test_jacobian_matches_pinocchio(franka, rng):
    """d(position)/dq of the symbolic FK equals pinocchio's world-aligned frame Jacobian."""
    fid = franka.frame_id(franka.eef_frame)
    q_sym = ca.SX.sym("q", franka.n_dof)
    (_, p), = symbolic_frame_poses(franka, q_sym, [fid])
    jac = ca.Function("J", [q_sym], [ca.jacobian(p, q_sym)])
    data = franka.model.createData()
    for _ in range(20):
        q = franka.random_configuration(rng)
        J_pin = pin.computeFrameJacobian(franka.model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        np.testing.assert_allclose(np.array(jac(q)), J_pin, atol=1e-10)


def test_jacobian_matches_finite_differences(sawyer, rng):
    fk = casadi_fk(sawyer, [sawyer.eef_frame])
    q_sym = ca.SX.sym("q", sawyer.n_dof)
    p = fk(q_sym)[:3, 3]
    jac = ca.Function("J", [q_sym], [ca.jacobian(p, q_sym)])
    eps = 1e-6
    for _ in range(10):
        q = sawyer.random_configuration(rng, margin=0.01)
        fd = np.stack(
            [(frame_poses(sawyer, q + eps * e, [sawyer.eef_frame])[0, :3, 3]
              - frame_poses(sawyer, q - eps * e, [sawyer.eef_frame])[0, :3, 3]) / (2 * eps)
             for e in np.eye(sawyer.n_dof)], axis=1)
        np.testing.assert_allclose(np.array(jac(q)), fd, atol=1e-7)


def test_frame_poses_default_is_every_link(franka, rng):
    q = franka.random_configuration(rng)
    poses = frame_poses(franka, q)
    assert poses.shape == (len(franka.links), 4, 4)
    np.testing.assert_allclose(poses[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (len(franka.links), 1)))


def test_point_jacobians_match_finite_differences(sawyer, rng):
    """∂X/∂q of link-attached points (pinocchio's frame Jacobians and the lever arm) against central differences."""
    from ecflow_opt.kinematics import point_jacobians
    from ecflow_opt.points import link_points_to_world

    link_of = rng.integers(0, len(sawyer.links), 40)
    p_link = rng.normal(0.0, 0.1, (40, 3))
    eps = 1e-6
    for _ in range(5):
        q = sawyer.random_configuration(rng, margin=0.01)
        J = point_jacobians(sawyer, q, link_of, p_link)
        fd = np.stack([(link_points_to_world(frame_poses(sawyer, q + eps * e), link_of, p_link)
                        - link_points_to_world(frame_poses(sawyer, q - eps * e), link_of, p_link)) / (2 * eps)
                       for e in np.eye(sawyer.n_dof)], axis=-1)
        np.testing.assert_allclose(J, fd, atol=1e-8)


def test_reused_data_gives_fresh_data_results_across_calls_and_threads(franka, sawyer):
    """Every FK call reuses one pinocchio Data per model and thread: interleaved robots and functions, and two
    threads at once, give what a fresh Data gives."""
    from concurrent.futures import ThreadPoolExecutor

    from ecflow_opt.kinematics import link_poses, point_jacobians, scratch_data

    rng = np.random.default_rng(3)
    qs = {r.name: [r.random_configuration(rng) for _ in range(20)] for r in (franka, sawyer)}

    def fresh(robot, q):
        model, data = robot.model, robot.model.createData()
        pin.forwardKinematics(model, data, pinocchio_configuration(robot, q))
        return np.stack([pin.updateFramePlacement(model, data, link.frame_id).homogeneous for link in robot.links])

    def run(robot):
        worst = 0.0
        for q in qs[robot.name]:
            point_jacobians(robot, q, np.zeros(1, dtype=int), np.zeros((1, 3)))  # leaves other state in the Data
            link_poses(robot, q)
            worst = max(worst, float(np.abs(frame_poses(robot, q) - fresh(robot, q)).max()))
        return worst

    assert max(run(franka), run(sawyer)) == 0.0
    with ThreadPoolExecutor(2) as pool:
        assert max(pool.map(run, [franka, sawyer, sawyer, franka])) == 0.0
    assert scratch_data(franka.model) is scratch_data(franka.model)
    assert scratch_data(franka.model) is not scratch_data(sawyer.model)
