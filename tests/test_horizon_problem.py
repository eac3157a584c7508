"""full mode's structured problem against the symbolic CasADi graph it replaces: the same optimum."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from ecflow_opt import horizon_problem
from ecflow_opt.horizon_problem import hessian_pattern
from ecflow_opt.horizon_start import levenberg_marquardt_start
from ecflow_opt.horizon_terms import HorizonTerms
from ecflow_opt.solve import solve_horizon
from ecflow_opt.synthetic import synthetic_scene

_REAL_LOAD = horizon_problem._load_kernels


@pytest.mark.parametrize(("robot_name", "options"), [
    ("franka", {}),
    ("franka", {"loss": "huber", "smoothness": 0.05}),
    ("franka", {"max_step": 0.05}),
    ("franka", {"loss": "l2", "link_balance": 0.5}),
    ("sawyer", {}),
])
def test_structured_and_symbolic_backends_reach_the_same_solution(robot_name, options, request):
    """Started alike (IPOPT from q0 repeated), the two backends take the same iterations to the same q."""
    robot = request.getfixturevalue(robot_name)
    scene = synthetic_scene(robot, noise_px=0.5, occluded=0.2, outliers=0.1, seed=31)
    fast = solve_horizon(scene.flow, robot=robot, start_steps=0, **options)
    reference = solve_horizon(scene.flow, robot=robot, backend="symbolic", **options)
    assert fast.ok == reference.ok and fast.stats["iterations"] == reference.stats["iterations"]
    np.testing.assert_allclose(fast.q, reference.q, atol=1e-9)
    np.testing.assert_allclose(fast.residual_px, reference.residual_px, atol=1e-9)
    if options.get("max_step"):
        assert np.all(np.abs(np.diff(np.vstack([scene.flow.q0, fast.q]), axis=0)) <= 0.05 + 1e-9)


@pytest.mark.parametrize("robot_name", ["franka", "sawyer"])
def test_the_levenberg_marquardt_start_leaves_ipopt_the_same_answer_in_fewer_iterations(robot_name, request):
    """IPOPT started from the LM steps reaches the optimum it reaches from q0 repeated: end effector within
    0.05 mm (both stop at IPOPT's acceptable level), in fewer iterations; the start lowers the cost and
    stays within the limits."""
    robot = request.getfixturevalue(robot_name)
    for seed in (40, 41, 42):
        scene = synthetic_scene(robot, noise_px=0.5, occluded=0.2, outliers=0.1, seed=seed)
        plain = solve_horizon(scene.flow, robot=robot, start_steps=0)
        started = solve_horizon(scene.flow, robot=robot)
        assert plain.ok and started.ok
        assert started.stats["iterations"] < plain.stats["iterations"]
        gap = np.linalg.norm(started.eef_poses[:, :3, 3] - plain.eef_poses[:, :3, 3], axis=1)
        assert gap.max() < 5e-5
    problem = next(p for key, p in horizon_problem._PROBLEMS.items()  # the numpy terms, 8 start steps
                   if key[1] == robot.name and key[2] == scene.flow.horizon and key[-1] == 8 and not key[-2])
    q0 = np.tile(scene.flow.q0, (scene.flow.horizon, 1))
    cost0 = problem.terms.cost(q0)
    q = levenberg_marquardt_start(problem.terms, q0, robot.lower, robot.upper, 8)
    assert problem.terms.cost(q) < 0.5 * cost0
    assert np.all((q >= robot.lower) & (q <= robot.upper))
    np.testing.assert_array_equal(levenberg_marquardt_start(problem.terms, q0, robot.lower, robot.upper, 0), q0)


def test_hessian_pattern_is_the_block_tridiagonal_upper_triangle():
    T, n = 3, 2
    dense = np.array(hessian_pattern(T, n))
    rows, cols = np.nonzero(dense)
    assert np.all(rows <= cols)
    same_frame = rows // n == cols // n
    assert np.all(same_frame | ((cols // n - rows // n == 1) & (rows % n == cols % n)))
    assert len(rows) == T * n * (n + 1) // 2 + (T - 1) * n


def test_jit_solves_with_numpy_until_the_kernels_load_then_switches(franka, monkeypatch):
    """A jit problem met before the kernels have loaded is solved at once by the numpy terms and preparation
    (the load runs in the background), then by the kernels: the same answer both times."""
    pytest.importorskip("numba")
    monkeypatch.setattr(horizon_problem, "_JIT", {"module": None, "prepare": None, "thread": None, "error": None})
    monkeypatch.setattr(horizon_problem, "_PROBLEMS", {})
    gate = threading.Event()
    monkeypatch.setattr(horizon_problem, "_load_kernels", lambda: (gate.wait(60), _REAL_LOAD()))
    scene = synthetic_scene(franka, noise_px=0.5, seed=32)
    first = solve_horizon(scene.flow, robot=franka, jit=True)
    problem = next(iter(horizon_problem._PROBLEMS.values()))
    assert type(problem.terms) is HorizonTerms and first.ok
    gate.set()
    assert horizon_problem.compile_kernels(block=True)
    second = solve_horizon(scene.flow, robot=franka, jit=True)
    assert type(problem.terms) is not HorizonTerms
    np.testing.assert_allclose(second.q, first.q, atol=1e-9)

