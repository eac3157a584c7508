"""The exception hierarchy: one base class in one module, typed subclasses carrying their data."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import numpy as np
import pytest

import ecflow_opt
from ecflow_opt import (
    CompilationError,
    ECFlowError,
    InvalidInputError,
    JointLimitError,
    MissingDependencyError,
    PlanRejectedError,
    SolverError,
    TimeParameterizationError,
    UnknownRobotError,
    errors,
    load_robot,
    time_parameterize,
)

PACKAGE = Path(ecflow_opt.__file__).parent


def _library_trees():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path, ast.parse(path.read_text())


def test_every_error_class_lives_in_errors_and_is_exported():
    declared = {name for name, obj in vars(errors).items()
                if inspect.isclass(obj) and issubclass(obj, Exception) and obj.__module__ == errors.__name__}
    assert declared == set(errors.__all__)
    assert declared <= set(ecflow_opt.__all__)
    elsewhere = [f"{path.name}:{node.name}" for path, tree in _library_trees() if path.name != "errors.py"
                 for node in ast.walk(tree) if isinstance(node, ast.ClassDef)
                 and any(getattr(b, "id", getattr(b, "attr", "")).endswith(("Error", "Exception")) for b in node.bases)]
    assert elsewhere == []


def test_library_raises_no_bare_builtin_errors():
    bare = ("RuntimeError", "ValueError", "TypeError", "KeyError", "Exception")
    found = []
    for path, tree in _library_trees():
        for node in ast.walk(tree):
            if isinstance(node, ast.Raise) and node.exc is not None:
                target = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if getattr(target, "id", None) in bare:
                    found.append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
    assert found == []


@pytest.mark.parametrize("cls", [InvalidInputError, JointLimitError, SolverError, PlanRejectedError,
                                 TimeParameterizationError, CompilationError, MissingDependencyError])
def test_subclasses_share_the_base(cls):
    assert issubclass(cls, ECFlowError)


def test_standard_bases_for_idiomatic_catching():
    assert issubclass(InvalidInputError, ValueError)
    assert issubclass(JointLimitError, InvalidInputError)
    assert issubclass(UnknownRobotError, LookupError)
    assert issubclass(MissingDependencyError, ImportError)


def test_errors_carry_their_data():
    err = UnknownRobotError("ur5", ("franka", "sawyer"))
    assert err.name == "ur5" and "franka, sawyer" in str(err)
    err = CompilationError(["cc", "x.c"], "x.c:1: error")
    assert err.command == ["cc", "x.c"] and err.status.endswith("x.c:1: error")
    err = MissingDependencyError("mujoco", "sim")
    assert "ecflow-opt[sim]" in str(err) and err.extra == "sim"


def test_limit_violation_names_joint_value_and_bounds():
    robot = load_robot("franka")
    q = np.tile((robot.lower + robot.upper) / 2, (3, 1))
    q[2, 3] = robot.upper[3] + 0.2
    with pytest.raises(JointLimitError) as err:
        time_parameterize(q, robot)
    e = err.value
    assert (e.argument, e.joint, e.index) == ("q_waypoints", robot.joint_names[3], (2, 3))
    assert e.value == pytest.approx(q[2, 3]) and (e.lower, e.upper) == (robot.lower[3], robot.upper[3])
    assert robot.joint_names[3] in str(e) and f"{e.upper:.4f}" in str(e)
