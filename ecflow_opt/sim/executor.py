"""Closed-loop execution of EC-Flow in Meta-World: flow -> joint plan -> end-effector targets -> actions.

Per plan: ``solve_horizon`` (Sawyer) gives joint waypoints q_0..q_T, ``time_parameterize`` a time-optimal
trajectory through them (a Ruckig transition first when the arm is moving), and the hand positions along
it at the control period become targets. An action moves Meta-World's mocap by
a = clip(Δ_ff / s + k_p (x_target − x_hand), −1, 1), with s the env's action scale (m per unit) and Δ_ff
the target's own step (feed-forward).

Gripper rules:
- ``"paper"``: push tasks keep the gripper closed; grasp tasks grasp at the object's mask medoid lifted
  with depth, then follow the plan from the waypoint nearest to that point.
- ``"flow"``: the gripper is closed wherever the finger separation the flow predicts
  (:func:`ecflow_opt.gripper.gripper_closure`) drops below ``close_ratio`` of the open separation.

A grasp phase (move above the grasp point, descend, close, hold, then follow the rest of the plan) runs when
the gripper must close around something while it is open. The plan is replaced when the hand stalls
(moves less than ``stall_distance_m`` over ``stall_steps`` steps while short of its target, or after the plan
ended), at most ``max_replans`` times.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import ECFlowError, InvalidInputError
from ..flow import Flow
from ..gripper import closed_waypoints, finger_names, finger_separation
from ..solve import MODES, Solution, solve_horizon
from ..solve_options import MODE_IGNORES
from ..tabletop import object_points
from ..timing import time_parameterize, transition
from .predicted_flow import best_reproduced
from .scene import Scene

GRIPPER_RULES = ("paper", "flow")
OBJECT_SEARCH_RADIUS_M = 0.3  # realistic perception, paper rule: the object is the nearest within this of the hand
# an object is elongated (a handle: where along it to hold is the flow's choice) only if it is longer than this:
# a block (shelf-place's: 4 cm, seen 3.7-4.7 cm long in noisy depth) is not, even where the fingers hide all but a
# strip of it; a hammer found in noisy depth measures 7.8 cm and more (validation seeds 25-49)
ELONGATED_LENGTH_M = 0.06
CLOSED, OPEN = 1.0, -1.0


@dataclass(frozen=True)
class ExecutorConfig:
    """How flows become actions (see the module docstring).

    Attributes:
        mode: ``solve_horizon`` mode (``"full"``, ``"eef"``, ``"per_step"``).
        gripper: ``"paper"`` or ``"flow"``.
        stall_distance_m, stall_steps: the hand stalls when it moves less than this over that many steps...
        stuck_distance_m: ...while this far from its target (or when the plan is over).
        max_replans: plans after the first.
        max_steps: the episode's step limit (Meta-World: 500).
        gain: k_p, action units per metre of hand error.
        velocity_scale: fraction of the Sawyer's joint velocity and acceleration limits used by the plan.
        close_ratio: ``flow`` rule: closed below this fraction of the open finger separation.
        approach_height_m: grasp phase: height of the approach point above the grasp point.
        grasp_depth_m: grasp phase: how far below the grasp point the hand descends (the flow's sparse
            frames rarely catch the lowest point of the approach).
        grasp_speed_m: grasp phase: hand speed, m per control step.
        hold_steps: grasp phase: steps the closed gripper holds still.
        snap_grasp_m: ``flow`` rule on grasp tasks: a grasp point the flow gives within this distance of the
            object (horizontally; the object's segmented pixels lifted with depth) moves onto the middle of the
            object's top there (across a long handle only), and down to where the fingers close at the
            object's mid height if it was higher (see ``_snap_to_object``); 0 turns this off.
            (Measured on validation seeds 25-49, first plan: the learned flow's grasp point on shelf-place is
            49 mm from the block's centre in the median, the nearest demo's 55 mm, the oracle's 12.5 mm; the
            block is 40 mm wide.)
        link_balance: ``solve_horizon``'s ``link_balance``: 1 lets the hand's few points count as much as
            a whole upper arm (measured on oracle flows: median end-effector error 2.1 mm against 3.3 mm).
        solve_options: extra keyword arguments of ``solve_horizon``.
    """

    mode: str = "full"
    gripper: str = "flow"
    stall_distance_m: float = 1e-3
    stall_steps: int = 15
    stuck_distance_m: float = 0.01
    max_replans: int = 5
    max_steps: int = 500
    gain: float = 25.0
    velocity_scale: float = 0.5
    close_ratio: float = 0.7
    approach_height_m: float = 0.08
    grasp_depth_m: float = 0.015
    grasp_speed_m: float = 0.006
    hold_steps: int = 15
    snap_grasp_m: float = 0.08
    link_balance: float = 1.0
    solve_options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidInputError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.gripper not in GRIPPER_RULES:
            raise InvalidInputError(f"gripper rule must be one of {GRIPPER_RULES}, got {self.gripper!r}")
        if self.max_replans < 0 or self.stall_steps < 1 or self.max_steps < 1:
            raise InvalidInputError("max_replans >= 0, stall_steps >= 1 and max_steps >= 1 are required")


@dataclass
class Plan:
    """Per control step: hand target (K, 3), gripper command (K,), and whether the stall check applies."""

    targets: np.ndarray
    grip: np.ndarray
    watch: np.ndarray

    def __len__(self) -> int:
        return len(self.targets)

    @classmethod
    def hold(cls, position: np.ndarray, grip: float, steps: int) -> Plan:
        return cls(np.tile(position, (steps, 1)), np.full(steps, grip), np.ones(steps, dtype=bool))

    def then(self, other: Plan) -> Plan:
        return Plan(np.vstack([self.targets, other.targets]), np.concatenate([self.grip, other.grip]),
                    np.concatenate([self.watch, other.watch]))


def straight_line(start: np.ndarray, end: np.ndarray, speed: float, grip: float) -> Plan:
    """Hand targets from ``start`` to ``end`` at ``speed`` metres per step."""
    n = max(1, int(np.ceil(np.linalg.norm(end - start) / speed)))
    s = np.linspace(0.0, 1.0, n + 1)[1:, None]
    return Plan(start + s * (end - start), np.full(n, grip), np.ones(n, dtype=bool))


@dataclass
class EpisodeResult:
    """Outcome of one episode (JSON-serialisable through :meth:`to_dict`)."""

    task: str
    seed: int
    success: bool
    steps: int
    plans: int
    failed_solves: int
    wall_s: float
    solve_s: float
    flow_s: float
    status: str = ""
    solve_status: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class Executor:
    """Runs one episode in a :class:`Scene`, asking ``flow_source(scene)`` for a flow (or a list of candidate
    flows) at every (re)plan."""

    def __init__(self, scene: Scene, flow_source: Callable[[Scene], Flow], config: ExecutorConfig | None = None,
                 on_step: Callable[[Scene, Plan | None, int], None] | None = None):
        self.scene, self.flow_source = scene, flow_source
        self.config = config or ExecutorConfig()
        self.robot = scene.robot
        self.on_step = on_step
        self.fingers = finger_names(self.robot)
        self.open_separation = finger_separation(self.robot)
        self.first_flow: Flow | None = None
        self.last_flow: Flow | None = None
        self.last_solution: Solution | None = None
        self._solve_s = self._flow_s = 0.0
        self._solve_status: list[str] = []

    # ------------------------------------------------------------------------------------ planning
    def _solve(self, flow: Flow) -> Solution:
        options = dict(self.config.solve_options)
        if "link_balance" not in MODE_IGNORES[self.config.mode]:
            options.setdefault("link_balance", self.config.link_balance)
        if self.config.gripper == "flow":  # fingers move on their own: keep them out of the arm's fit
            options.setdefault("exclude_links", self.fingers)
        # Meta-World's joint limits are soft: pushing on an object can carry a joint past its limit by more than
        # solve_horizon's tolerance for a measured state. Plan from the nearest state within the limits.
        q0 = None if flow.q0 is None else np.clip(flow.q0, self.robot.lower, self.robot.upper)
        t0 = time.perf_counter()
        sol = solve_horizon(flow, self.robot, q0=q0, mode=self.config.mode, **options)
        self._solve_s += time.perf_counter() - t0
        return sol

    def _solve_best(self, flows: Flow | list[Flow]) -> tuple[Flow, Solution]:
        """The flow to plan on and its solution (of several candidates, :func:`best_reproduced`'s)."""
        flow, sol = best_reproduced(flows, self._solve)
        self._solve_status.append(sol.status)
        return flow, sol

    def _gripper_closed(self, flow: Flow, sol: Solution, closed_now: bool) -> tuple[np.ndarray, np.ndarray]:
        """Closed (True) or open at waypoints 0..T, and whether the flow saw the fingers there."""
        cfg, task = self.config, self.scene.task
        T = flow.horizon
        if cfg.gripper == "paper":
            return np.full(T + 1, task.strategy == "push" or closed_now), np.ones(T + 1, dtype=bool)
        return closed_waypoints(flow, sol, self.robot, self.scene.gripper_separation(), closed_now, cfg.close_ratio)

    def _grasp_point(self, sol: Solution, closed: np.ndarray, seen: np.ndarray) -> tuple[np.ndarray, int] | None:
        """(tool-centre target, index of the first waypoint after the grasp) or None if no grasp is due."""
        scene, cfg = self.scene, self.config
        hands = np.vstack([scene.hand_position(), sol.eef_poses[:, :3, 3]])
        tcps = hands - scene.tcp_offset()
        if cfg.gripper == "flow":
            if closed[0] or not closed.any():
                return None
            w = int(np.argmax(closed))
            # the fingers closed after the last waypoint where they were seen open, while the hand was at the
            # bottom of its approach (Meta-World grasps from above; the sparse frames rarely catch that
            # moment): grasp below that waypoint, at the lowest height reached up to the first closed one
            last_open = max(1, int(np.flatnonzero(seen[:w])[-1]))
            point = tcps[last_open].copy()
            point[2] = tcps[last_open : w + 1, 2].min()
            if cfg.snap_grasp_m > 0 and scene.task.strategy == "grasp":
                point = self._snap_to_object(point)
            return point, w
        if scene.task.strategy != "grasp" or closed[0]:
            return None
        # the paper's rule (from AVDC): the medoid of the object's mask, lifted with depth; the plan resumes
        # after the waypoint nearest to it
        pix, points = self._object_pixels()
        if len(pix) == 0:
            return None
        if len(pix) > 2000:
            keep = np.random.default_rng(0).choice(len(pix), 2000, replace=False)
            pix, points = pix[keep], points[keep]
        point = points[np.argmin(np.linalg.norm(pix[:, None] - pix[None], axis=-1).sum(axis=1))]
        w = int(np.argmin(np.linalg.norm(tcps - point, axis=1)))
        return point, max(w, 1)

    def _object_pixels(self, near: np.ndarray | None = None,
                       radius_m: float = OBJECT_SEARCH_RADIUS_M) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (M, 2) of the task's grasp object with valid depth, and their world points (M, 3).

        ``ideal`` perception: the object's segmentation. ``realistic``: no segmentation; the object standing on
        the table nearest to ``near`` (default the tool centre) within ``radius_m``, found in the depth image
        (:func:`ecflow_opt.tabletop.object_points`)."""
        scene = self.scene
        obs = scene.observe(rgb=False)
        if obs.body is None:
            near = scene.hand_position() - scene.tcp_offset() if near is None else near
            return object_points(obs.depth, obs.camera, obs.robot_mask, near, radius_m)
        mask = scene.body_mask(scene.task.grasp_bodies, obs.body) & np.isfinite(obs.depth) & (obs.depth > 0)
        v, u = np.nonzero(mask)
        pix = np.column_stack([u, v]).astype(float)
        return pix, obs.camera.unproject(pix, obs.depth[v, u]) if len(pix) else np.zeros((0, 3))

    def _snap_to_object(self, point: np.ndarray) -> np.ndarray:
        """``point`` moved onto the grasp object, when it is within ``snap_grasp_m`` of the object horizontally.

        Horizontally it moves onto the middle of the object's top. The top is the object's points within 3 mm
        of the height of the highest one within 1.5 cm of the object point nearest to ``point`` (so a taller
        part nearby, a hammer's head, is not it); its middle is where a mean shift over them in a 3 cm window,
        started at that nearest point, settles. On an elongated top (the window's principal spread over 4 times
        the other, on an object longer than ``ELONGATED_LENGTH_M``) only the move across it is kept: along a
        handle, where to hold is the flow's choice.
        Vertically it comes down, if need be, until the grasp (``grasp_depth_m`` below it) closes at the
        object's mid height there, halfway between that top and the lowest object point within 3 cm: the
        flow's sparse frames can put the closing fingers over a block, where they close on nothing (with the
        oracle flow on shelf-place, validation seeds 25-49: 0.96 with this rule, 0.72 without; docs/results.md)."""
        _, points = self._object_pixels(point, self.config.snap_grasp_m)
        if len(points) == 0:
            return point
        d = np.linalg.norm(points[:, :2] - point[:2], axis=1)
        if d.min() > self.config.snap_grasp_m:
            return point
        start = centre = points[np.argmin(d), :2]
        height = points[np.linalg.norm(points[:, :2] - centre, axis=1) < 0.015, 2].max()
        top = points[np.abs(points[:, 2] - height) < 0.003, :2]
        near = top[:0]
        for _ in range(50):
            window = top[np.linalg.norm(top - centre, axis=1) < 0.03]
            if len(window) == 0:  # the window's mean fell in a gap of the object
                break
            mean = window.mean(axis=0)
            near, step, centre = window, np.linalg.norm(mean - centre), mean
            if step < 1e-4:
                break
        move = centre - start
        if len(near) >= 3 and _length(points[:, :2]) > ELONGATED_LENGTH_M:
            spread, axes = np.linalg.eigh(np.cov(near.T))
            if spread[1] > 4.0 * max(spread[0], 1e-12):
                across = axes[:, 0]
                move = across * (move @ across)
        xy = start + move
        below = points[np.linalg.norm(points[:, :2] - xy, axis=1) < 0.03, 2]
        middle = 0.5 * (height + (below.min() if len(below) else height))
        return np.array([*xy, min(point[2], middle + self.config.grasp_depth_m)])

    def _follow(self, waypoints: np.ndarray, closed: np.ndarray, moving: bool) -> Plan:
        """Hand targets along the time-optimal trajectory through ``waypoints``."""
        scene, cfg, robot = self.scene, self.config, self.robot
        traj = time_parameterize(waypoints, robot, velocity_scale=cfg.velocity_scale,
                                 acceleration_scale=cfg.velocity_scale)
        if moving:
            q, qd, qdd = scene.joint_state()
            q = np.clip(q, robot.lower, robot.upper)
            qd = np.clip(qd, -robot.velocity_limit, robot.velocity_limit)
            qdd = np.clip(qdd, -robot.acceleration_limit, robot.acceleration_limit)
            traj = transition(q, qd, qdd, traj, robot)
        t, poses = traj.eef_poses(robot, scene.dt)
        segment = np.clip(np.searchsorted(traj.waypoint_times, t, side="right"), 0, len(closed) - 1)
        grip = np.where(closed[segment], CLOSED, OPEN)
        return Plan(poses[1:, :3, 3], grip[1:], np.ones(len(t) - 1, dtype=bool))

    def plan(self) -> Plan:
        """A new plan from the current state (a hold-still plan when the solve fails, so a replan follows)."""
        scene, cfg = self.scene, self.config
        closed_now = scene.gripper_separation() < cfg.close_ratio * self.open_separation
        here = scene.hand_position()
        t0 = time.perf_counter()
        flows = self.flow_source(scene)
        self._flow_s += time.perf_counter() - t0
        flow, sol = self._solve_best(flows)
        self.last_flow, self.last_solution = flow, sol
        self.first_flow = self.first_flow or flow
        grip_now = CLOSED if closed_now else OPEN
        if not sol.ok:
            return Plan.hold(here, grip_now, cfg.stall_steps)
        closed, seen = self._gripper_closed(flow, sol, closed_now)
        moving = bool(np.linalg.norm(scene.joint_state()[1]) > 1e-2)
        grasp = self._grasp_point(sol, closed, seen)
        if grasp is None:
            return self._follow(sol.waypoints, closed, moving)
        point, w = grasp
        target = point + scene.tcp_offset() - np.array([0.0, 0.0, cfg.grasp_depth_m])
        above = target + np.array([0.0, 0.0, cfg.approach_height_m])
        phase = straight_line(here, above, cfg.grasp_speed_m, OPEN)
        phase = phase.then(straight_line(above, target, cfg.grasp_speed_m, OPEN))
        hold = Plan.hold(target, CLOSED, cfg.hold_steps)
        hold.watch[:] = False
        phase = phase.then(hold)
        rest = sol.waypoints[w:]
        if len(rest) >= 2:
            phase = phase.then(self._follow(rest, np.ones(len(rest), dtype=bool), moving=False))
        return phase

    # ------------------------------------------------------------------------------------ episode
    def _stalled(self, plan: Plan, k: int, since_plan: int, hand_history: list[np.ndarray]) -> bool:
        """The hand moved less than ``stall_distance_m`` over the last ``stall_steps`` steps and is either
        ``stuck_distance_m`` short of its target or at the end of the plan; never during a hold."""
        n, tol = self.config.stall_steps, self.config.stall_distance_m
        if since_plan < n or not plan.watch[min(k, len(plan) - 1)]:
            return False
        if np.linalg.norm(hand_history[-1] - hand_history[-n]) >= tol:
            return False
        if k >= len(plan):
            return True
        return bool(np.linalg.norm(plan.targets[k] - hand_history[-1]) >= self.config.stuck_distance_m)

    def run(self) -> EpisodeResult:
        scene, cfg = self.scene, self.config
        t_start = time.perf_counter()
        plans, failed, success, status = 0, 0, False, "step limit reached"
        plan: Plan | None = None
        k = since_plan = 0
        hand_history: list[np.ndarray] = []
        try:
            while scene.steps < cfg.max_steps:
                stalled = plan is not None and self._stalled(plan, k, since_plan, hand_history)
                if plan is None or stalled:
                    if plans > cfg.max_replans:
                        status = "out of replans"
                        break
                    plan, k, since_plan = self.plan(), 0, 0
                    plans += 1
                    failed += int(not self.last_solution.ok)
                i = min(k, len(plan) - 1)
                prev = plan.targets[i - 1] if i > 0 else plan.targets[0]
                hand = scene.hand_position()
                feed = (plan.targets[i] - prev) / scene.env.action_scale
                action = np.append(feed + cfg.gain * (plan.targets[i] - hand), plan.grip[i])
                success, _ = scene.step(action)
                hand_history.append(scene.hand_position())
                if self.on_step is not None:
                    self.on_step(scene, plan, i)
                k += 1
                since_plan += 1
                if success:
                    status = "success"
                    break
        except ECFlowError as exc:  # a typed failure ends the episode as a failure, with its reason
            success, status = False, f"{type(exc).__name__}: {exc}"
        return EpisodeResult(scene.task.name, scene.seed, bool(success), scene.steps, plans, failed,
                             time.perf_counter() - t_start, self._solve_s, self._flow_s, status,
                             self._solve_status)


def _length(xy: np.ndarray) -> float:
    """Extent (m) of points (M, 2) along their principal axis."""
    if len(xy) < 2:
        return 0.0
    along = (xy - xy.mean(axis=0)) @ np.linalg.eigh(np.cov(xy.T))[1][:, -1]
    return float(along.max() - along.min())
