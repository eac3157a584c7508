"""Exceptions raised by ecflow_opt: one base class, subclasses that carry the failing data.

Every public function validates its inputs at the boundary and raises a subclass of
:class:`ECFlowError` whose message names what was wrong and what is allowed; the attributes keep the
data (the joint and its bounds, the solution that was refused, the waypoints TOPP-RA could not time) for a
caller that wants to react rather than read.
"""

from __future__ import annotations

from typing import Any


class ECFlowError(Exception):
    """Base class of every error raised on purpose by ecflow_opt."""


class InvalidInputError(ECFlowError, ValueError):
    """An argument has the wrong shape, type, range, or contains NaN/inf."""


class JointLimitError(InvalidInputError):
    """A configuration lies outside a joint's position limits.

    Attributes:
        argument: the argument's name (``"q0"``, ``"q_waypoints"``, ...).
        joint: the joint's name.
        value: the offending value (rad, or m for a prismatic joint).
        lower, upper: the joint's limits.
        index: where in the argument the value sits (a tuple of array indices).
    """

    def __init__(self, argument: str, joint: str, value: float, lower: float, upper: float,
                 index: tuple[int, ...] = ()):
        self.argument, self.joint, self.index = argument, joint, index
        self.value, self.lower, self.upper = float(value), float(lower), float(upper)
        super().__init__(f"{argument} violates the limits of joint {joint!r}: {self.value:.4f} is outside the "
                         f"allowed [{self.lower:.4f}, {self.upper:.4f}]")


class DatasetError(InvalidInputError):
    """A dataset or one of its episodes is missing, truncated, corrupted or inconsistent."""


class UnknownRobotError(ECFlowError, LookupError):
    """A robot name is neither a built-in robot nor a path to a robot description.

    Attributes:
        name: the name that was asked for.
        known: the built-in robot names.
    """

    def __init__(self, name: str, known: tuple[str, ...]):
        self.name = name
        self.known = known
        super().__init__(
            f"unknown robot {name!r}: built-in robots are {', '.join(known)}; "
            "or pass a path to a .urdf file"
        )


class RobotModelError(ECFlowError):
    """A robot description (URDF, MJCF, YAML config) could not be loaded or is unsupported."""


class SolverError(ECFlowError):
    """A numerical solve failed; the subclasses say which solver and carry its data.

    Attributes:
        status: a readable reason.
    """

    def __init__(self, status: str):
        self.status = status
        super().__init__(status)


class PlanRejectedError(SolverError):
    """:func:`~ecflow_opt.solve_horizon` reported a plan that must not run (``ok=False``) and the caller asked
    for an exception (:meth:`Solution.raise_if_failed`, :func:`~ecflow_opt.time_parameterize`).

    Attributes:
        solution: the refused :class:`~ecflow_opt.Solution` (its ``status`` says why).
    """

    def __init__(self, solution: Any):
        self.solution = solution
        super().__init__(solution.status)


class TimeParameterizationError(SolverError):
    """TOPP-RA found no feasible time parameterisation of a joint path.

    Attributes:
        waypoints: the (M, n) joint waypoints that could not be timed.
    """

    def __init__(self, status: str, waypoints: Any):
        self.waypoints = waypoints
        super().__init__(status)


class TransitionError(SolverError):
    """Ruckig could not compute a jerk-limited transition.

    Attributes:
        result: Ruckig's result code (its name).
        current: the (q, q̇, q̈) the transition starts from. target: the (q, q̇, q̈) it should reach.
    """

    def __init__(self, status: str, result: str, current: tuple[Any, ...], target: tuple[Any, ...]):
        self.result, self.current, self.target = result, current, target
        super().__init__(status)


class ReachError(SolverError):
    """Inverse kinematics found no joint state that puts a frame at a target position.

    Attributes:
        target: the target position (3,), m, world.
    """

    def __init__(self, status: str, target: Any):
        self.target = target
        super().__init__(status)


class CompilationError(SolverError):
    """The C compiler failed on a generated problem (``jit=True``).

    Attributes:
        command: the compiler command. output: the end of what it printed.
    """

    def __init__(self, command: list[str], output: str):
        self.command, self.output = command, output
        super().__init__(f"compiling the problem failed: {output}")


class MissingDependencyError(ECFlowError, ImportError):
    """An optional dependency is not installed; the message names the extra (or the command) to install it.

    Attributes:
        package: what is missing. extra: the ``ecflow-opt[extra]`` that installs it, if any.
    """

    def __init__(self, package: str, extra: str | None = None, install: str | None = None):
        self.package = package
        self.extra = extra
        how = install or f"pip install 'ecflow-opt[{extra}]'"
        super().__init__(f"{package!r} is required for this feature: {how}")


class ExecutorError(ECFlowError, RuntimeError):
    """A job could not be run: its worker process died more often than it may be retried."""


class RenderingError(ECFlowError, RuntimeError):
    """MuJoCo's offscreen renderer could not start (no OpenGL backend for a headless machine)."""


__all__ = [
    "CompilationError",
    "DatasetError",
    "ECFlowError",
    "ExecutorError",
    "InvalidInputError",
    "JointLimitError",
    "MissingDependencyError",
    "PlanRejectedError",
    "ReachError",
    "RenderingError",
    "RobotModelError",
    "SolverError",
    "TimeParameterizationError",
    "TransitionError",
    "UnknownRobotError",
]
