"""Joint-level execution: a joint trajectory becomes torques at the control rate, as on a real arm.

Each control tick (period Δt):

1. **Command.** The plan's samples averaged over a short moving window (:func:`jerk_limited`): the command
   keeps the plan's position, velocity and acceleration bounds and gains a jerk bound, even where TOPP-RA's
   acceleration steps between grid points.
2. **Check.** The command is checked against those limits — q inside [lower, upper], |q̇| ≤ v_max,
   |q̈| ≤ a_max, |q̈ − q̈_prev| / Δt ≤ j_max (relative tolerance ``LIMIT_TOLERANCE``). A violation is refused,
   never clipped: the command is not sent, the plan is abandoned and the arm is brought to rest by Ruckig's
   jerk-limited stop.
3. **Torque.** Computed torque (joint impedance with feed-forward inverse dynamics):
   τ = ID(q, q̇, q̈_c + K_p (q_c − q) + K_d (q̇_c − q̇)), K_p = ω², K_d = 2ζω, with the robot's own model
   (:func:`ecflow_opt.dynamics.inverse_dynamics`). Torque beyond the motors' range saturates there, as a
   real motor does, and is counted (``Tracking.saturated_ticks``).

A **compliant hold** (``hold_stiffness`` s < 1): on ticks whose fingers are commanded closed, K_p = s ω² and
K_d = 2ζ√s ω (the same damping ratio), and the reflexes' error thresholds grow by 1/s, so that they trip at the
same contact force, up to :data:`REFLEX_CAP_RAD`. A hand gripping a mechanism (a lever on its axis) cannot follow
a planned path that departs from the mechanism's own by millimetres without pressing on it: a stiff hold
saturates the wrist's motors (docs/robosuite.md, "The hand's roll on Door").

A **reflex** stops the plan from where the arm is, and yields again wherever the arm, pushed on past its motors'
range, runs a reflex's error ahead of the stop: the error stays under :data:`TRACKING_BOUND_RAD`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import ruckig

from ..dynamics import inverse_dynamics
from ..errors import InvalidInputError
from ..robot import Robot
from ..timing import JointTrajectory

LIMIT_TOLERANCE = 1e-6
"""Relative slack on the limit checks (floating-point rounding of commands computed exactly at a limit)."""
REST_TOLERANCE = 1e-9
"""A command whose |q̇| (rad/s) and |q̈| (rad/s²) are all below this is at rest."""
NATURAL_FREQUENCY_HZ = 10.0
DAMPING_RATIO = 1.0
REFLEX_ERROR_RAD = 0.015
"""A tracking error this large on any joint means the arm is pressed against something (free-space plans track
within 0.006 rad, turning Door's spring lever within 0.012): the plan stops, as a Franka's collision reflex
stops it, and the command then returns (jerk-limited) to where the arm is instead of pressing on."""
HOLD_OPENING_M = 0.0
"""A commanded finger opening at or below this (m) is a hold: the fingers driven shut on what lies between them."""
SATURATED_REFLEX_RAD = 0.006
"""With ``JointController.saturation_reflex``, an error this large on a tick whose torque saturates trips the
reflex too: past free-space tracking with a motor at its limit, the arm is pressed on something it cannot move,
and braking from the plans' speed adds about 0.015 rad before the stop holds (a Franka stops on a torque
limit as on a collision)."""
MAX_YIELDS = 20
"""A reflex's stop begins again from where the arm is at most this many times (an arm pushed on for good)."""
YIELD_MARGIN_RAD = 0.005
"""A command yielding to the arm stays this far inside the position limits: one on a limit leaves the next
plan's first commands there, and a compliant hold lags past it (by 0.0045 rad, PickPlaceCan validation seed
28 with four draws a plan, joint 7), while the reflex's own threshold lies well above it."""
TRACKING_BOUND_RAD = 0.02
"""The tracking error the executor keeps under on every joint (issue 21's bound)."""
REFLEX_CAP_RAD = 0.018
"""No reflex threshold, however compliant the hold, lies above this: a reflex trips at most one tick's growth
(under 0.001 rad at the plans' speeds) past it, and its stop begins where the arm is, so the error stays under
:data:`TRACKING_BOUND_RAD`."""


def inside_limits(robot: Robot, q: np.ndarray, margin_rad: float) -> np.ndarray:
    """q clipped to [lower + ``margin_rad``, upper − ``margin_rad``]: a command on a position limit tracked
    within 5e-5 rad reads past it on about half its ticks (robosuite validation PickPlaceCan seed 29, joint 7),
    so that plans keep their goals a tracking bound inside."""
    return np.clip(q, robot.lower + margin_rad, robot.upper - margin_rad)


def limit_violations(robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, a_prev: np.ndarray,
                     dt: float) -> list[str]:
    """The limits a command (q, q̇, q̈) breaks, given the previous command's q̈ and the period ``dt``: a subset of
    ``["position", "velocity", "acceleration", "jerk"]``."""
    tol = 1.0 + LIMIT_TOLERANCE
    bad = []
    span = robot.upper - robot.lower
    if np.any(q < robot.lower - LIMIT_TOLERANCE * span) or np.any(q > robot.upper + LIMIT_TOLERANCE * span):
        bad.append("position")
    for name, value, limit in (("velocity", v, robot.velocity_limit), ("acceleration", a, robot.acceleration_limit),
                               ("jerk", (a - a_prev) / dt, robot.jerk_limit)):
        if np.any(np.abs(value) > tol * limit):
            bad.append(name)
    return bad


def jerk_limited(trajectory: JointTrajectory, robot: Robot, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Commands (q, q̇, q̈) at period ``dt`` along ``trajectory`` (at rest at both ends), averaged over a moving
    window of n = ⌈max_j 2 a_max,j / (j_max,j Δt)⌉ ticks (one or more).

    A moving average is a convex combination of samples, so the commands keep the trajectory's position
    (a box), velocity and acceleration bounds, and q̇, q̈ stay the derivatives of q; its jerk is
    (q̈[k+n] − q̈[k]) / (n Δt) ≤ 2 a_max / (n Δt) ≤ j_max, wherever TOPP-RA's acceleration steps. The cost is a
    delay of n Δt / 2 (a few ms)."""
    n = max(1, int(np.ceil(np.max(2.0 * robot.acceleration_limit / robot.jerk_limit) / dt - 1e-9)))
    t = np.arange(-(n - 1), int(np.ceil(trajectory.duration / dt)) + n) * dt
    q, v, a = trajectory.sample(t)
    outside = (t < 0.0) | (t > trajectory.duration)
    v[outside], a[outside] = 0.0, 0.0  # at rest before and after (sample clamps q to the ends)
    box = np.ones(n) / n
    return tuple(np.apply_along_axis(np.convolve, 0, x, box, mode="valid") for x in (q, v, a))  # type: ignore


def _stop_move(robot: Robot, dt: float, q: np.ndarray, v: np.ndarray, a: np.ndarray,
               at: np.ndarray | None = None):
    """Ruckig's time-optimal jerk-limited stop (q̇ = q̈ = 0) from a command state, sampled at ``dt``: wherever it
    comes to rest, or at the position ``at``.

    Coming to rest anywhere, each joint brakes on its own time-optimally (no synchronisation): braking as hard as
    the limits allow is also the shortest way to rest, where a stop synchronised to the slowest joint stretches
    the others' braking and can carry a joint braking towards its limit past it."""
    n = robot.n_dof
    inp = ruckig.InputParameter(n)
    if at is None:
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.synchronization = ruckig.Synchronization.No
    else:
        inp.target_position = np.clip(at, robot.lower, robot.upper).tolist()
    inp.current_position, inp.current_velocity, inp.current_acceleration = q.tolist(), v.tolist(), a.tolist()
    inp.target_velocity, inp.target_acceleration = [0.0] * n, [0.0] * n
    inp.max_velocity, inp.max_acceleration = robot.velocity_limit.tolist(), robot.acceleration_limit.tolist()
    inp.max_jerk = robot.jerk_limit.tolist()
    move = ruckig.Trajectory(n)
    ruckig.Ruckig(n).calculate(inp, move)
    states = [move.at_time(float(t)) for t in np.arange(dt, move.duration + dt, dt)]
    return [tuple(np.array(x) for x in s) for s in states]


def _outside_limits(robot: Robot, q: np.ndarray, v: np.ndarray) -> bool:
    """Whether a measured state (q, q̇) lies outside the position or velocity limits."""
    return bool(np.any(q < robot.lower) or np.any(q > robot.upper) or np.any(np.abs(v) > robot.velocity_limit))


@dataclass
class Tracking:
    """What joint-level execution did: per-joint tracking error between command and measured state, the
    refused commands (and which limits they broke), the ticks whose torque the motors' range saturated, the
    reflexes, the ticks whose measured state (q, q̇) lay outside the position or velocity limits
    (``state_violations``, checked at every tick), the ticks run, and the executed states (``keep_states``)."""

    errors: list[np.ndarray] = field(default_factory=list)
    refused_commands: int = 0
    refusals: list[str] = field(default_factory=list)
    saturated_ticks: int = 0
    reflexes: int = 0
    state_violations: int = 0
    ticks: int = 0
    states: list[np.ndarray] = field(default_factory=list)

    def rms_rad(self) -> list[float]:
        e = np.asarray(self.errors)
        return np.sqrt(np.mean(e**2, axis=0)).tolist() if len(e) else []

    def max_rad(self) -> list[float]:
        e = np.asarray(self.errors)
        return np.max(np.abs(e), axis=0).tolist() if len(e) else []


class JointController:
    """Runs joint trajectories on a scene that takes torques (:class:`~ecflow_opt.sim.robosuite_scene.RobosuiteScene`).

    Args:
        scene: the scene (``robot``, ``dt``, ``joint_state()``, ``gripper_joints()``, ``torque_limit``,
            ``step(torque, opening)``).
        natural_frequency_hz, damping_ratio: the joint impedance's ω / 2π and ζ.
        keep_states: record every executed (q, q̇, q̈) for checking.
        saturation_reflex: the reflex also trips on a saturated tick past :data:`SATURATED_REFLEX_RAD`.
        hold_stiffness: s in (0, 1], the stiffness of a compliant hold (module docstring; 1: as in free space).
    """

    def __init__(self, scene, natural_frequency_hz: float = NATURAL_FREQUENCY_HZ,
                 damping_ratio: float = DAMPING_RATIO, keep_states: bool = False, saturation_reflex: bool = False,
                 hold_stiffness: float = 1.0):
        if natural_frequency_hz <= 0 or damping_ratio <= 0:
            raise InvalidInputError("natural_frequency_hz and damping_ratio must be positive")
        if not 0.0 < hold_stiffness <= 1.0:
            raise InvalidInputError(f"hold_stiffness must be in (0, 1], got {hold_stiffness}")
        self.scene, self.robot, self.dt = scene, scene.robot, float(scene.dt)
        w = 2.0 * np.pi * natural_frequency_hz
        self.kp, self.kd = w**2, 2.0 * damping_ratio * w
        self.hold_stiffness = float(hold_stiffness)
        self.compliance = 1.0  # the last tick's stiffness share: hold_stiffness while holding, else 1
        n = self.robot.n_dof
        self.q_c, self.v_c, self.a_c = scene.joint_state()[0], np.zeros(n), np.zeros(n)  # the last command
        self.opening_c: float | None = None  # the last commanded finger opening, m (None: none yet)
        self.tracking = Tracking()
        self.keep_states = keep_states
        self.reflex_rad = REFLEX_ERROR_RAD
        self.saturation_reflex = saturation_reflex
        self.saturated = False  # whether the last tick's torque saturated
        self.success = False
        self.on_tick = None  # called with the controller after every tick (recorders)

    def torque(self, q_c: np.ndarray, v_c: np.ndarray, a_c: np.ndarray, state: tuple | None = None,
               stiffness: float = 1.0) -> np.ndarray:
        """Computed torque towards the command, from the measured ``state`` (q, q̇, ...; default read now), the
        impedance at ``stiffness`` times its free-space stiffness (the damping ratio kept)."""
        q, v = (state or self.scene.joint_state())[:2]
        a = a_c + stiffness * self.kp * (q_c - q) + np.sqrt(stiffness) * self.kd * (v_c - v)
        return inverse_dynamics(self.robot, q, v, a, self.scene.gripper_joints())

    def send(self, q_c: np.ndarray, v_c: np.ndarray, a_c: np.ndarray, opening: float) -> bool:
        """Check one command and, within the limits, run one control tick with it; False when refused."""
        bad = limit_violations(self.robot, q_c, v_c, a_c, self.a_c, self.dt)
        if bad:
            self.tracking.refused_commands += 1
            self.tracking.refusals.append("+".join(bad))
            return False
        q, v, a = self.scene.joint_state()
        self.compliance = self.hold_stiffness if opening <= HOLD_OPENING_M else 1.0  # a compliant hold
        tau = self.torque(q_c, v_c, a_c, (q, v), self.compliance)
        limit = self.scene.torque_limit
        self.saturated = bool(np.any(np.abs(tau) > limit))
        if self.saturated:  # the motors' range is physics, not a command: saturate, and count it
            self.tracking.saturated_ticks += 1
            tau = np.clip(tau, -limit, limit)
        self.tracking.errors.append(q_c - q)
        self.tracking.state_violations += int(_outside_limits(self.robot, q, v))
        if self.keep_states:
            self.tracking.states.append(np.stack([q, v, a]))
        self.success = self.scene.step(tau, opening) or self.success
        self.q_c, self.v_c, self.a_c, self.opening_c = q_c, v_c, a_c, float(opening)
        self.tracking.ticks += 1
        if self.on_tick is not None:
            self.on_tick(self)
        return True

    def hold(self, ticks: int, opening: float) -> None:
        """Hold the last commanded position at rest for ``ticks`` ticks, the fingers driven to ``opening``. A last
        command still moving (a stop cut short by a refusal) is first brought to rest, jerk-limited: a step
        to rest would break the jerk limit on every tick; if that stop is refused too, nothing is held."""
        if not self._come_to_rest(opening):
            return
        zero = np.zeros(self.robot.n_dof)
        for _ in range(int(ticks)):
            self.send(self.q_c, zero, zero, opening)

    def _come_to_rest(self, opening: float, at: np.ndarray | None = None, yielding: bool = False) -> bool:
        """Send Ruckig's jerk-limited stop from the last command (:func:`_stop_move`); False at its first refused
        command (what follows it was computed from a command that was not sent). At rest already: True.
        ``yielding``: on a tick whose error trips the reflex, the stop begins again from where the arm is
        (:meth:`_yield`), up to :data:`MAX_YIELDS` times."""
        for _ in range(MAX_YIELDS + 1):
            moving = np.max(np.abs(self.v_c)) > REST_TOLERANCE or np.max(np.abs(self.a_c)) > REST_TOLERANCE
            if at is None and not moving:
                return True
            pressed = False
            for state in _stop_move(self.robot, self.dt, self.q_c, self.v_c, self.a_c, at):
                if not self.send(*state, opening):
                    return False
                if yielding and self._pressed():
                    pressed = True
                    break
            if not pressed:
                return True
            self._yield()
            at = None if at is None else self.q_c
        return True

    def _arm_position(self) -> np.ndarray:
        """Where the arm is: its measured q, at least :data:`YIELD_MARGIN_RAD` inside the position limits."""
        return inside_limits(self.robot, self.scene.joint_state()[0], YIELD_MARGIN_RAD)

    def _yield(self) -> None:
        """The command moved to where the arm is (:meth:`_arm_position`, and its measured q̇ within the velocity
        limits; the command's q̈ kept, so the jerk stays bounded)."""
        self.q_c = self._arm_position()
        self.v_c = np.clip(self.scene.joint_state()[1], -self.robot.velocity_limit, self.robot.velocity_limit)

    def _stop(self, opening: float, yield_: bool) -> None:
        """Ruckig's jerk-limited stop from the last command. Pressed against something (``yield_``), the stop
        begins from where the arm is instead, and again wherever the arm, pushed on past its motors' range,
        runs a reflex's error from it: a stop braking from the command would press on through the contact,
        0.006-0.024 rad past the reflex's error, before it held. The command then moves, jerk-limited, back to
        where the arm is, so that it stops pressing."""
        if yield_:
            self._yield()
        if self._come_to_rest(opening, yielding=yield_) and yield_:
            self._come_to_rest(opening, self._arm_position(), yielding=True)

    def _pressed(self) -> bool:
        """Whether the last tick's error trips the reflex: past ``reflex_rad``, or (``saturation_reflex``) past
        :data:`SATURATED_REFLEX_RAD` with the torque saturated, each divided by the tick's stiffness share (a
        compliant hold's 1/s larger error is the same force) and capped at :data:`REFLEX_CAP_RAD`."""
        error = float(np.max(np.abs(self.tracking.errors[-1])))
        over = min(self.reflex_rad / self.compliance, REFLEX_CAP_RAD)
        saturated = min(SATURATED_REFLEX_RAD / self.compliance, REFLEX_CAP_RAD)
        return error > over or (self.saturation_reflex and self.saturated and error > saturated)

    def follow(self, trajectory: JointTrajectory, opening) -> bool:
        """Execute ``trajectory`` (from the last command, at rest) as jerk-limited commands (:func:`jerk_limited`),
        ``opening`` the finger opening, m, a number or a function of the time into the trajectory. False when
        a command was refused or the tracking error passed ``reflex_rad`` (``Tracking.reflexes``): the arm is
        then stopped by Ruckig's jerk-limited stop."""
        if tuple(trajectory.joint_names) != tuple(self.robot.joint_names):
            raise InvalidInputError("the trajectory's joints differ from the robot's")
        grip = opening if callable(opening) else (lambda _t, o=float(opening): o)
        q, v, a = jerk_limited(trajectory, self.robot, self.dt)
        for k in range(len(q)):
            sent = self.send(q[k], v[k], a[k], grip(k * self.dt))
            pressed = sent and self._pressed()
            if not sent or pressed:
                self.tracking.reflexes += int(pressed)
                self._stop(grip(k * self.dt), yield_=pressed)
                return False
        return True
