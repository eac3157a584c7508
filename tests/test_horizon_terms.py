"""The horizon terms: gradient and Gauss-Newton Hessian against finite differences, kinematics against
pinocchio, and the numba kernels against the numpy terms."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ecflow_opt.horizon_problem import horizon_points
from ecflow_opt.horizon_terms import HorizonPoints, HorizonTerms
from ecflow_opt.kinematics import pinocchio_configuration
from ecflow_opt.losses import robust_loss_slope
from ecflow_opt.solve import _observation, _prepare
from ecflow_opt.solve_options import SolveOptions
from ecflow_opt.synthetic import synthetic_scene

FD_STEP = 1e-6


def _terms(robot, seed: int, loss: str = "cauchy", cls=HorizonTerms, free_space: bool = False):
    """Terms on a noisy synthetic flow; with ``free_space``, a wall at the median depth of its frame-0 points
    (the hinge active on about half of them)."""
    scene = synthetic_scene(robot, noise_px=0.5, occluded=0.2, outliers=0.1, seed=seed)
    camera, q0, depth, points_3d = _observation(scene.flow, robot, None, None, None, None)
    prep = _prepare(scene.flow, robot, camera, q0, depth, points_3d, "full", SolveOptions(loss=loss))
    if free_space:
        wall = np.median(camera.world_to_camera(scene.flow.points_3d)[:, 2])
        prep.free_space = np.full((camera.height, camera.width), wall)
    terms = cls(robot, prep.T, loss, 2.0)
    terms.load(horizon_points(prep), q0, 1e-3)
    q = np.tile(q0, (prep.T, 1)) + 0.05 * np.random.default_rng(seed).standard_normal((prep.T, robot.n_dof))
    return terms, q


@pytest.mark.parametrize(("loss", "free_space"), [("cauchy", False), ("huber", False), ("l2", False),
                                                  ("cauchy", True)])
def test_gradient_matches_finite_differences(franka, loss, free_space):
    terms, q = _terms(franka, seed=1, loss=loss, free_space=free_space)
    terms.cost(q)
    assert not free_space or 0 < np.sum(terms._excess > 0) < terms._excess.size
    grad = terms.gradient(q).copy()
    fd = np.zeros_like(q)
    for idx in np.ndindex(q.shape):
        step = np.zeros_like(q)
        step[idx] = FD_STEP
        fd[idx] = (terms.cost(q + step) - terms.cost(q - step)) / (2 * FD_STEP)
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-7 * np.abs(grad).max())


def test_hessian_is_gauss_newton_of_the_residuals(franka):
    """Σ_i 2 w ρ'(s) J_iᵀ J_i + 2 k [e > 0] ∇z_i ∇z_iᵀ per frame, J_i the residual's and ∇z_i the depth's
    Jacobian by central differences (a free-space wall active on about half the points)."""
    terms, q = _terms(franka, seed=2, free_space=True)
    hess = terms.hessian(q).copy()
    terms.cost(q)
    pts = terms._pts
    a = 2 * pts.w * robust_loss_slope(terms._s, "cauchy", 2.0)
    b = 2 * pts.k * (terms._excess > 0)
    for t in (0, 5):
        J = np.zeros((len(pts.x), 3, q.shape[1]))
        for j in range(q.shape[1]):
            step = np.zeros_like(q)
            step[t, j] = FD_STEP
            terms.cost(q + step)
            plus = np.stack([terms._ru[t], terms._rv[t], terms._z[t]], axis=-1)
            terms.cost(q - step)
            J[:, :, j] = (plus - np.stack([terms._ru[t], terms._rv[t], terms._z[t]], axis=-1)) / (2 * FD_STEP)
        expected = np.einsum("m,mij,mik->jk", a[t], J[:, :2], J[:, :2]) + np.einsum("m,mj,mk->jk", b[t], J[:, 2],
                                                                                     J[:, 2])
        np.testing.assert_allclose(hess[t], expected, rtol=1e-5, atol=1e-8 * np.abs(expected).max())


def _bare_terms(robot, T: int, seed: int, cls=HorizonTerms):
    """Terms with a random camera and no points, for the kinematics alone."""
    rng = np.random.default_rng(seed)
    terms = cls(robot, T, "cauchy", 2.0)
    terms.load(HorizonPoints(x=np.zeros((0, 4)), uv=np.zeros((T, 0, 2)), w=np.zeros((T, 0)), segments=[],
                             P=rng.standard_normal((3, 4)), order=np.zeros(0, dtype=int)), np.zeros(robot.n_dof), 1e-3)
    q = rng.uniform(np.maximum(robot.lower, -2.0), np.minimum(robot.upper, 2.0), (T, robot.n_dof))
    return terms, q


@pytest.mark.parametrize("robot_name", ["sawyer", "mixed_robot"])
def test_joint_rows_match_pinocchio(robot_name, request):
    """G and ∂G/∂q against pinocchio's joint poses and their central differences, on the Sawyer and on a robot
    with a joint of every type (unaligned revolute, continuous, prismatic)."""
    robot = request.getfixturevalue(robot_name)
    terms, q = _bare_terms(robot, 8, seed=3)
    G, dG = terms._joint_rows(q)
    model, data = robot.model, robot.model.createData()
    P = terms._pts.P
    for t in (0, 7):
        pin.forwardKinematics(model, data, pinocchio_configuration(robot, q[t]))
        for k in range(model.njoints):
            np.testing.assert_allclose(G[t, k], P @ data.oMi[k].homogeneous, atol=1e-9)
        for j in range(robot.n_dof):
            step = np.zeros(robot.n_dof)
            step[j] = FD_STEP
            pin.forwardKinematics(model, data, pinocchio_configuration(robot, q[t] + step))
            plus = [P @ data.oMi[k].homogeneous for k in range(model.njoints)]
            pin.forwardKinematics(model, data, pinocchio_configuration(robot, q[t] - step))
            for k in range(model.njoints):
                fd = (plus[k] - P @ data.oMi[k].homogeneous) / (2 * FD_STEP)
                np.testing.assert_allclose(dG[t, k, :, j], fd.ravel(), rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_numba_kernels_equal_the_numpy_terms(franka):
    pytest.importorskip("numba")
    from ecflow_opt.horizon_kernels import CompiledHorizonTerms

    for loss, free_space in (("cauchy", False), ("huber", False), ("l2", False), ("cauchy", True)):
        plain, q = _terms(franka, seed=4, loss=loss, free_space=free_space)
        jit, _ = _terms(franka, seed=4, loss=loss, cls=CompiledHorizonTerms, free_space=free_space)
        assert jit.cost(q) == pytest.approx(plain.cost(q), rel=1e-12)
        np.testing.assert_allclose(jit.gradient(q), plain.gradient(q), rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(jit.hessian(q), plain.hessian(q), rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(jit.point_errors_px(q), plain.point_errors_px(q), rtol=1e-10)


@pytest.mark.slow
@pytest.mark.parametrize("robot_name", ["sawyer", "mixed_robot"])
def test_numba_kinematics_equal_pinocchio(robot_name, request):
    pytest.importorskip("numba")
    from ecflow_opt.horizon_kernels import CompiledHorizonTerms, joint_poses

    robot = request.getfixturevalue(robot_name)
    terms, q = _bare_terms(robot, 8, seed=5, cls=CompiledHorizonTerms)
    oM, xi = np.empty((len(q), robot.model.njoints, 4, 4)), np.empty((len(q), robot.n_dof, 6))
    joint_poses(q, *terms.fk_args, oM, xi)
    data = robot.model.createData()
    for t in range(len(q)):
        pin.computeJointJacobians(robot.model, data, pinocchio_configuration(robot, q[t]))
        np.testing.assert_allclose(oM[t], [M.homogeneous for M in data.oMi], atol=1e-12)
        np.testing.assert_allclose(xi[t], data.J.T, atol=1e-12)


@pytest.mark.slow
def test_numba_damped_step_solves_the_block_tridiagonal_system(franka):
    """The frame-by-frame elimination equals a dense solve of (H + S + μ D) Δ = −g, S the smoothness
    Hessian; an indefinite block is reported, not solved."""
    pytest.importorskip("numba")
    from ecflow_opt.horizon_start import smoothness_matrix
    from ecflow_opt.horizon_start_kernels import damped_step

    rng = np.random.default_rng(3)
    T, n, mu = 6, franka.n_dof, 0.3
    F = rng.standard_normal((T, n, 2 * n))
    H = F @ F.transpose(0, 2, 1) / n  # positive semi-definite blocks
    g = rng.standard_normal((T, n))
    terms = HorizonTerms(franka, T, "cauchy", 2.0)
    terms.lam = 0.7  # the smoothness λ, as load sets it
    sdiag, soff = terms.smoothness_hessian()
    A = smoothness_matrix(terms)
    for t in range(T):
        A[t * n : (t + 1) * n, t * n : (t + 1) * n] += H[t]
    M = A + mu * np.diag(np.diag(A))
    step = np.empty((T, n))
    assert damped_step(H, sdiag, soff, mu, g, step)
    np.testing.assert_allclose(step.ravel(), np.linalg.solve(M, -g.ravel()), rtol=1e-9, atol=1e-12)
    H[2] -= 10.0 * np.eye(n)
    assert not damped_step(H, sdiag, soff, mu, g, step)


@pytest.mark.slow
@pytest.mark.parametrize("robot_name", ["franka", "sawyer"])
def test_numba_levenberg_marquardt_start_equals_the_numpy_loop(robot_name, request):
    """The jit terms' one-kernel LM start takes the numpy loop's steps (the same accepted iterates, to float
    rounding of the two linear solves) and leaves its cache at the returned q."""
    pytest.importorskip("numba")
    from ecflow_opt.horizon_kernels import CompiledHorizonTerms
    from ecflow_opt.horizon_start import levenberg_marquardt_start

    robot = request.getfixturevalue(robot_name)
    plain, q = _terms(robot, seed=6)
    jit, _ = _terms(robot, seed=6, cls=CompiledHorizonTerms)
    q_plain = levenberg_marquardt_start(plain, q, robot.lower, robot.upper, 8)
    q_jit = levenberg_marquardt_start(jit, q, robot.lower, robot.upper, 8)
    np.testing.assert_allclose(q_jit, q_plain, atol=1e-8)
    assert np.all((q_jit >= robot.lower) & (q_jit <= robot.upper))
    assert plain.cost(q_plain) < 0.5 * plain.cost(q)
    cached = jit.cost(q_jit), jit.gradient(q_jit).copy(), jit.hessian(q_jit).copy()
    fresh, _ = _terms(robot, seed=6, cls=CompiledHorizonTerms)
    assert cached[0] == pytest.approx(fresh.cost(q_jit), rel=1e-12)
    np.testing.assert_allclose(cached[1], fresh.gradient(q_jit), rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(cached[2], fresh.hessian(q_jit), rtol=1e-10, atol=1e-14)


@pytest.mark.slow
def test_numba_log_is_within_a_few_ulp_of_numpys():
    """The vectorisable log of the Cauchy loss, on y ≥ 1 from 1 + 1e-16 to 1e300, at powers of two and on
    either side of √2 times them; inf and NaN as numpy gives them."""
    pytest.importorskip("numba")
    from ecflow_opt.horizon_kernels import log_at_least_one

    rng = np.random.default_rng(0)
    two = 2.0 ** np.arange(0, 200)
    root2 = np.sqrt(2.0) * two
    y = np.concatenate([1.0 + 10 ** rng.uniform(-16, 2, 4000), 10 ** rng.uniform(0, 300, 2000), two,
                        np.nextafter(root2, 0), np.nextafter(root2, np.inf), [np.inf, np.nan]])
    out = np.empty_like(y)
    log_at_least_one(y, np.empty_like(y), out, 0, len(y))
    ref = np.log(y)
    finite = np.isfinite(ref)
    ulp = np.abs(out[finite] - ref[finite]) / np.spacing(np.maximum(ref[finite], np.finfo(float).tiny))
    assert ulp.max() <= 4
    assert out[-2] == np.inf and np.isnan(out[-1])
    assert np.all(out[y == 1.0] == 0.0)
