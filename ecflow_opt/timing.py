"""Time parameterisation: TOPP-RA trajectories through joint waypoints, Ruckig transitions onto a new plan.

Path. The waypoints q_0..q_M are joined per joint by a natural cubic spline (C², exact at the waypoints)
parameterised by the cumulative joint-space chord length s (rad). A cubic spline can overshoot between
waypoints; where it would leave the joint limits (checked exactly, at every stationary point of every piece),
the shape-preserving piecewise cubic (PCHIP) is used instead: it never overshoots its data, so it stays inside
the limits whenever the waypoints do, at the price of being only C¹ (its q'' may jump at waypoints, so grid
points sit on both sides of each waypoint) and somewhat slower (benchmarks/timing.py).

Timing. TOPP-RA (reachability analysis) finds the fastest path velocity ṡ(s) under |q'(s) ṡ| ≤ v_max and
|q'(s) s̈ + q''(s) ṡ²| ≤ a_max (both times ``scale``), starting and ending at rest. Between grid points s̈ is
constant, so t(s) follows in closed form. The result is then sampled densely and, if any sample exceeds a limit
(TOPP-RA enforces them at grid points only), time is stretched uniformly by k ≥ 1, which divides velocities by
k and accelerations by k².

Transitions. When a plan changes mid-motion, Ruckig computes the time-optimal jerk-limited move from the
robot's current (q, q̇, q̈) to the new plan's initial state, within position, velocity, acceleration and jerk
limits; the trajectory then continues along the new plan.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import ruckig
import toppra as ta
import toppra.algorithm as ta_algo
import toppra.constraint as ta_constraint
from scipy.interpolate import CubicSpline, PchipInterpolator

from .errors import InvalidInputError, TimeParameterizationError, TransitionError
from .kinematics import eef_pose
from .robot import Robot
from .robot_loading import load_robot
from .solution import Solution
from .validate import as_array

ta.setup_logging("ERROR")  # infeasible tries are retried or raised as TimeParameterizationError

_DUPLICATE_RAD = 1e-9
_GRID_PER_SEGMENT = 20
_VERIFY_RATE_HZ = 4000.0
_MARGIN = 1e-4  # relative safety margin on the sampled limits


class _SplinePath(ta.interpolator.AbstractGeometricPath):
    """q(s) through waypoints at chord-length parameters ``ss`` (toppra's geometric path interface):
    a natural cubic spline, or PCHIP when ``shape_preserving``."""

    def __init__(self, ss: np.ndarray, waypoints: np.ndarray, shape_preserving: bool = False):
        self._ss, self._q = ss, waypoints
        self.shape_preserving = shape_preserving
        self._f = (PchipInterpolator(ss, waypoints, axis=0) if shape_preserving
                   else CubicSpline(ss, waypoints, axis=0, bc_type="natural"))
        self._df, self._ddf = self._f.derivative(1), self._f.derivative(2)

    def __call__(self, path_positions, order: int = 0):
        return (self._f, self._df, self._ddf)[order](np.clip(path_positions, self._ss[0], self._ss[-1]))

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact per-joint (min, max) of q(s) over the path: the values at the waypoints and at every
        stationary point of each cubic piece q = c₀x³ + c₁x² + c₂x + c₃, x = s − s_i ∈ [0, h_i], i.e. at the
        roots of 3c₀x² + 2c₁x + c₂ inside the piece."""
        c = self._f.c  # (4, pieces, dof)
        h = np.diff(self._ss)[:, None]
        a, b, k = 3.0 * c[0], 2.0 * c[1], c[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            root = np.sqrt(b * b - 4.0 * a * k)  # NaN where there are no real roots
            quadratic = np.abs(a) > 1e-12 * (np.abs(b) + np.abs(k))
            x = np.stack([np.where(quadratic, (-b + root) / (2.0 * a), -k / b),
                          np.where(quadratic, (-b - root) / (2.0 * a), np.nan)])
        inside = np.isfinite(x) & (x > 0.0) & (x < h)
        x = np.where(inside, x, 0.0)
        q = ((c[0] * x + c[1]) * x + c[2]) * x + c[3]
        lo = np.where(inside, q, np.inf).min(axis=(0, 1))
        hi = np.where(inside, q, -np.inf).max(axis=(0, 1))
        return np.minimum(lo, self._q.min(axis=0)), np.maximum(hi, self._q.max(axis=0))

    @property
    def dof(self) -> int:
        return self._q.shape[1]

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self._ss[0], self._ss[-1]])

    @property
    def waypoints(self):
        return self._ss, self._q


@dataclass(frozen=True, eq=False)
class _ToppraSegment:
    """q(t) = path(s(t)) with s(t) piecewise quadratic between grid points, time-stretched by ``stretch``."""

    path: _SplinePath
    grid: np.ndarray  # s at grid points
    t_grid: np.ndarray  # time at grid points (before stretching)
    sd: np.ndarray  # ṡ at grid points
    sdd: np.ndarray  # s̈ on each grid interval
    stretch: float = 1.0

    @property
    def duration(self) -> float:
        return float(self.t_grid[-1] * self.stretch)

    def state(self, k: np.ndarray, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at unstretched time ``dt`` into grid interval ``k``, with the interval's own one-sided
        path derivatives at its ends (q'' of the PCHIP may jump at waypoints)."""
        s = np.minimum(self.grid[k] + self.sd[k] * dt + 0.5 * self.sdd[k] * dt**2, self.grid[k + 1])
        sd = np.maximum(self.sd[k] + self.sdd[k] * dt, 0.0)
        inside = np.clip(s, self.grid[k] + 1e-12, self.grid[k + 1] - 1e-12)
        dq, ddq = self.path(inside, 1), self.path(inside, 2)
        return self.path(s, 0), dq * sd[:, None], ddq * (sd**2)[:, None] + dq * self.sdd[k][:, None]

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tau = np.clip(t / self.stretch, 0.0, self.t_grid[-1])
        k = np.clip(np.searchsorted(self.t_grid, tau, side="right") - 1, 0, len(self.sdd) - 1)
        q, qd, qdd = self.state(k, tau - self.t_grid[k])
        return q, qd / self.stretch, qdd / self.stretch**2


@dataclass(frozen=True, eq=False)
class _RuckigSegment:
    trajectory: ruckig.Trajectory

    @property
    def duration(self) -> float:
        return float(self.trajectory.duration)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = [self.trajectory.at_time(float(ti)) for ti in np.clip(t, 0.0, self.duration)]
        return tuple(np.array([o[i] for o in out]) for i in range(3))  # type: ignore[return-value]


@dataclass(frozen=True, eq=False)
class _HoldSegment:
    q: np.ndarray

    duration: float = 0.0

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z = np.zeros((len(t), len(self.q)))
        return np.tile(self.q, (len(t), 1)), z, z.copy()


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """A joint trajectory made of consecutive segments; times in seconds from its start.

    Attributes:
        joint_names: the joints, in column order.
        waypoint_times: times (s) at which the trajectory passes through the waypoints it was built from.
    """

    joint_names: tuple[str, ...]
    segments: tuple
    waypoint_times: np.ndarray

    @property
    def duration(self) -> float:
        return float(sum(seg.duration for seg in self.segments))

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at time(s) ``t``; scalar t gives (n,) arrays, an array of times (len(t), n) arrays.
        Times outside [0, duration] are clamped."""
        scalar = np.ndim(t) == 0
        ts = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        n = len(self.joint_names)
        q, qd, qdd = (np.zeros((len(ts), n)) for _ in range(3))
        start = 0.0
        for i, seg in enumerate(self.segments):
            last = i == len(self.segments) - 1
            sel = (ts >= start) & ((ts < start + seg.duration) | last)
            if np.any(sel):
                q[sel], qd[sel], qdd[sel] = seg.sample(ts[sel] - start)
            start += seg.duration
        return (q[0], qd[0], qdd[0]) if scalar else (q, qd, qdd)

    def resample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Samples at a control period ``dt`` (s), the last one at the end: (t, q, q̇, q̈)."""
        if not dt > 0:
            raise InvalidInputError(f"dt must be positive, got {dt}")
        t = np.append(np.arange(0.0, self.duration, dt), self.duration)
        if len(t) > 1 and t[-1] - t[-2] < 1e-12:
            t = t[:-1]
        return (t, *self.sample(t))

    def eef_poses(self, robot: str | Robot, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """End-effector poses (world, (len(t), 4, 4)) along the trajectory at period ``dt``."""
        robot = load_robot(robot)
        t, q, _, _ = self.resample(dt)
        return t, np.stack([eef_pose(robot, qi) for qi in q])

    def to_npz(self, path: str | Path, dt: float) -> Path:
        """Write samples at period ``dt`` to a ``.npz`` (t, q, qd, qdd, joint_names) a controller can read."""
        t, q, qd, qdd = self.resample(dt)
        path = Path(path)
        np.savez(path, t=t, q=q, qd=qd, qdd=qdd, joint_names=np.array(self.joint_names),
                 waypoint_times=self.waypoint_times)
        return path

    def to_json(self, path: str | Path, dt: float) -> Path:
        """Write samples at period ``dt`` to JSON: {"joint_names", "dt", "t", "q", "qd", "qdd"}."""
        t, q, qd, qdd = self.resample(dt)
        path = Path(path)
        path.write_text(json.dumps({"joint_names": list(self.joint_names), "dt": dt, "t": t.tolist(),
                                    "q": q.tolist(), "qd": qd.tolist(), "qdd": qdd.tolist(),
                                    "waypoint_times": self.waypoint_times.tolist()}))
        return path


# ------------------------------------------------------------------------------------------ TOPP-RA


def time_parameterize(
    q_waypoints: object,
    robot: str | Robot,
    velocity_scale: float = 1.0,
    acceleration_scale: float = 1.0,
) -> JointTrajectory:
    """Time-optimal trajectory through joint waypoints, at rest at both ends (see the module docstring).

    Args:
        q_waypoints: (M, n) configurations q_0..q_{M-1}, M >= 2, inside the joint limits, or a
            :class:`~ecflow_opt.solve.Solution` (its ``waypoints``; a solution that is not ok is refused).
        robot: robot name, URDF path or :class:`Robot`; its velocity and acceleration limits apply.
        velocity_scale, acceleration_scale: safety factors in (0, 1] on those limits.

    Raises:
        InvalidInputError: wrong shape, NaN, a single waypoint, waypoints outside limits, bad scales.
        JointLimitError: a waypoint outside the joint limits.
        TimeParameterizationError: TOPP-RA found no feasible parameterisation (the waypoints are attached).
        PlanRejectedError: the solution given is not ok (it is attached).
    """
    robot = load_robot(robot)
    if isinstance(q_waypoints, Solution):
        q_waypoints = q_waypoints.raise_if_failed().waypoints
    for name, val in (("velocity_scale", velocity_scale), ("acceleration_scale", acceleration_scale)):
        if not 0.0 < val <= 1.0:
            raise InvalidInputError(f"{name} must be in (0, 1], got {val}")
    q = as_array(q_waypoints, "q_waypoints", (None, robot.n_dof))
    if len(q) < 2:
        raise InvalidInputError(f"q_waypoints needs at least 2 waypoints (start and goal), got {len(q)}")
    robot.check_configuration(q, "q_waypoints")
    step = np.linalg.norm(np.diff(q, axis=0), axis=1)
    keep = np.concatenate([[True], step > _DUPLICATE_RAD])
    index_of = np.cumsum(keep) - 1  # each input waypoint -> its distinct waypoint
    q_unique = q[keep]
    if len(q_unique) == 1:  # zero-length path: stay put
        return JointTrajectory(robot.joint_names, (_HoldSegment(q_unique[0]),), np.zeros(len(q)))
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q_unique, axis=0), axis=1))])
    path = _SplinePath(ss, q_unique)
    low, high = path.extent()
    if np.any(low < robot.lower) or np.any(high > robot.upper):
        path = _SplinePath(ss, q_unique, shape_preserving=True)
    # grid: uniform within each segment, plus points just before each inner waypoint, where q'' may jump;
    # TOPP-RA can find those tiny intervals infeasible when q'' jumps a lot, so the plain grid is the fallback
    uniform = np.concatenate([np.linspace(a, b, _GRID_PER_SEGMENT + 1) for a, b in zip(ss[:-1], ss[1:], strict=True)])
    eps = 1e-3 * np.diff(ss).min() / _GRID_PER_SEGMENT
    vmax = velocity_scale * robot.velocity_limit
    amax = acceleration_scale * robot.acceleration_limit
    constraints = [ta_constraint.JointVelocityConstraint(np.column_stack([-vmax, vmax])),
                   ta_constraint.JointAccelerationConstraint(np.column_stack([-amax, amax]))]
    for grid in (np.unique(np.concatenate([uniform, ss[1:-1] - eps])), np.unique(uniform)):
        instance = ta_algo.TOPPRA(constraints, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
        sdd, sd, _, _ = instance.compute_parameterization(0.0, 0.0, return_data=True)
        if sd is not None and np.all(np.isfinite(sd)) and np.all(np.isfinite(sdd)):
            break
    else:
        raise TimeParameterizationError("TOPP-RA found no feasible time parameterisation of the path", q)
    sd = np.maximum(sd, 0.0)
    ds = np.diff(grid)
    if np.any((sd[:-1] + sd[1:]) <= 0):
        raise TimeParameterizationError("TOPP-RA returned a path velocity of zero inside the path", q)
    t_grid = np.concatenate([[0.0], np.cumsum(2.0 * ds / (sd[:-1] + sd[1:]))])
    sdd = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)  # exactly consistent with t_grid
    seg = _ToppraSegment(path, grid, t_grid, sd, sdd)
    stretch = _stretch_needed(seg, vmax, amax)
    seg = _ToppraSegment(path, grid, t_grid, sd, sdd, stretch)
    t_wp = t_grid[np.searchsorted(grid, ss)] * stretch
    return JointTrajectory(robot.joint_names, (seg,), t_wp[index_of])


def _stretch_needed(seg: _ToppraSegment, vmax: np.ndarray, amax: np.ndarray) -> float:
    """Uniform time stretch k >= 1 making dense samples respect the limits, with a relative margin.

    Each grid interval is sampled on its own, both ends included, so that the one-sided limits of q̈ at grid
    points (where s̈ and q'' may jump) are checked too."""
    per = max(2, int(np.ceil(seg.duration * _VERIFY_RATE_HZ / len(seg.sdd))) + 1)
    k = np.repeat(np.arange(len(seg.sdd)), per)
    dt = (np.diff(seg.t_grid)[:, None] * np.linspace(0.0, 1.0, per)).ravel()
    _, qd, qdd = seg.state(k, dt)
    ratio_v = np.max(np.abs(qd) / vmax)
    ratio_a = np.max(np.abs(qdd) / amax)
    return float(max(1.0, ratio_v * (1 + _MARGIN), np.sqrt(ratio_a * (1 + _MARGIN))))


# ------------------------------------------------------------------------------------------ Ruckig


def transition(
    current_q: object,
    current_qd: object,
    current_qdd: object,
    trajectory: JointTrajectory,
    robot: str | Robot,
    velocity_scale: float = 1.0,
    acceleration_scale: float = 1.0,
    jerk_scale: float = 1.0,
) -> JointTrajectory:
    """Jerk-limited move from the current state onto ``trajectory``'s initial state, then along it.

    The move is Ruckig's time-optimal profile within the robot's position, velocity, acceleration and jerk
    limits (times the scales); it ends exactly in the plan's state at its start (q, q̇, q̈), so the result is
    continuous in position, velocity and acceleration.

    Raises:
        InvalidInputError: bad shapes, NaN, a current position outside the limits.
        TransitionError: Ruckig could not compute the move (its result and both states are attached).
    """
    robot = load_robot(robot)
    n = robot.n_dof
    q = robot.check_configuration(as_array(current_q, "current_q", (n,)), "current_q")
    qd = as_array(current_qd, "current_qd", (n,))
    qdd = as_array(current_qdd, "current_qdd", (n,))
    if tuple(trajectory.joint_names) != tuple(robot.joint_names):
        raise InvalidInputError("trajectory's joints differ from the robot's")
    for name, val in (("velocity_scale", velocity_scale), ("acceleration_scale", acceleration_scale),
                      ("jerk_scale", jerk_scale)):
        if not 0.0 < val <= 1.0:
            raise InvalidInputError(f"{name} must be in (0, 1], got {val}")
    q_t, qd_t, qdd_t = trajectory.sample(0.0)
    inp = ruckig.InputParameter(n)
    inp.current_position, inp.current_velocity, inp.current_acceleration = q.tolist(), qd.tolist(), qdd.tolist()
    inp.target_position, inp.target_velocity, inp.target_acceleration = q_t.tolist(), qd_t.tolist(), qdd_t.tolist()
    inp.max_velocity = (velocity_scale * robot.velocity_limit).tolist()
    inp.max_acceleration = (acceleration_scale * robot.acceleration_limit).tolist()
    inp.max_jerk = (jerk_scale * robot.jerk_limit).tolist()
    lo, hi = robot.finite_limits()
    inp.min_position, inp.max_position = lo.tolist(), hi.tolist()
    move = ruckig.Trajectory(n)
    result = ruckig.Ruckig(n).calculate(inp, move)
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise TransitionError(f"Ruckig could not compute the transition: {result}", str(result), (q, qd, qdd),
                              (q_t, qd_t, qdd_t))
    seg = _RuckigSegment(move)
    return JointTrajectory(robot.joint_names, (seg, *trajectory.segments),
                           trajectory.waypoint_times + seg.duration)
