"""Exceptions raised by ecflow_opt.

Every public function validates its inputs at the boundary and raises a subclass of
:class:`ECFlowError` whose message names what was wrong and what is allowed.
"""

from __future__ import annotations

from typing import Any


class ECFlowError(Exception):
    """Base class of every error raised on purpose by ecflow_opt."""


class InvalidInputError(ECFlowError, ValueError):
    """An argument has the wrong shape, type, range, or contains NaN/inf."""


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
    """A numerical solve failed in a way the caller asked to be raised rather than reported.

    Attributes:
        status: a readable reason.
        problem: optional data of the failing problem, kept for inspection.
    """

    def __init__(self, status: str, problem: Any = None):
        self.status = status
        self.problem = problem
        super().__init__(status)


class MissingDependencyError(ECFlowError, ImportError):
    """An optional dependency is not installed; the message names the extra (or the command) to install it."""

    def __init__(self, package: str, extra: str | None = None, install: str | None = None):
        self.package = package
        self.extra = extra
        how = install or f"pip install 'ecflow-opt[{extra}]'"
        super().__init__(f"{package!r} is required for this feature: {how}")


class RenderingError(ECFlowError, RuntimeError):
    """MuJoCo's offscreen renderer could not start (no OpenGL backend for a headless machine)."""
