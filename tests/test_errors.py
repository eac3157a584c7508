"""The exception hierarchy: one base class, typed subclasses carrying their data."""

from __future__ import annotations

import pytest

from ecflow_opt import (
    ECFlowError,
    InvalidInputError,
    MissingDependencyError,
    RobotModelError,
    SolverError,
    UnknownRobotError,
)


@pytest.mark.parametrize("cls", [InvalidInputError, RobotModelError])
def test_subclasses_share_the_base(cls):
    assert issubclass(cls, ECFlowError)


def test_standard_bases_for_idiomatic_catching():
    assert issubclass(InvalidInputError, ValueError)
    assert issubclass(UnknownRobotError, LookupError)
    assert issubclass(MissingDependencyError, ImportError)


def test_errors_carry_their_data():
    err = UnknownRobotError("ur5", ("franka", "sawyer"))
    assert err.name == "ur5" and "franka, sawyer" in str(err)
    err = SolverError("diverged", problem={"T": 8})
    assert err.status == "diverged" and err.problem == {"T": 8}
    err = MissingDependencyError("mujoco", "sim")
    assert "ecflow-opt[sim]" in str(err)
