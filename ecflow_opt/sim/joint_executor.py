"""Closed-loop execution of EC-Flow at the joint level: flow -> joint plan -> TOPP-RA -> torques at 1 kHz.

Per plan: ``solve_horizon`` on the scene's robot gives joint waypoints q_0..q_T (the fingers kept out of the
arm's fit; only up to the frame before the robot leaves the view or the flow stops being a rigid motion of the
arm, where it does: :func:`trusted_frames`; with ``frame_interval_s``, only up to the frame before a joint step no
demo's arm could have made: :func:`feasible_frames`), the flow's finger motion whether the gripper is closed at each of
them (:func:`ecflow_opt.gripper.closed_waypoints`; with ``release_past_held``, fingers that hold something open
only past it; with ``clip_opening``, the flow's separations clipped to the full opening first), TOPP-RA the
trajectory and the :class:`~ecflow_opt.sim.joint_control.JointController` the torques. Where the gripper must
close while it is open, a grasp phase runs instead: the tool centre point to ``approach_height_m`` short of the
grasp point along the plan's own way in (never from below: :mod:`ecflow_opt.sim.plan_grasp`), to it as a
guarded move (``approach_scale``), close and hold, the hand as the plan holds it there (legs as the experts
run them; an approach the reflex stopped does not close); then, with ``after_grasp="follow"``, the plan's own
frames after the grasp, closed as the flow says, or (``"replan"``) the next plan from the grasp. From above,
the grasp is placed on the axis of the object the depth sensor shows there, halfway up
(:func:`ecflow_opt.grasp.grasp_on_object`), and approached straight down; from the side (``side_grasp``), on
the centre of the face ahead of the hand (:func:`ecflow_opt.grasp.grasp_from_side`). A grasp out of the arm's
reach fails its plan; a plan stopped by the reflex keeps the fingers as they were (with ``release_on_stop``, it
opens them where the flow was about to). A grasp that closed on nothing
may be retried from the episode's start (``retry_missed``), and so may a grip lost since (``retry_lost``) and a
plan that failed with the fingers open (``retry_stopped``), the hand first rising out of what it touches
(``retreat_up``) where it has not backed out of a grasp.
Every waypoint and grasp goal stays :data:`LIMIT_MARGIN_RAD` inside the position limits. The episode replans
after each plan, up to ``max_plans``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..errors import ECFlowError, ReachError
from ..flow import Flow
from ..free_space import surface_depth
from ..grasp import along_ray, grasp_from_side, grasp_on_object
from ..gripper import (
    closed_from_separations,
    closed_while_holding,
    finger_names,
    finger_separation,
    flow_separations,
)
from ..kinematics import frame_poses
from ..solve import solve_horizon
from ..tabletop import lift_image
from ..timing import time_parameterize
from .joint_control import REFLEX_ERROR_RAD, JointController, inside_limits
from .joint_executor_config import MISSED_GRASP_M, JointExecutorConfig
from .plan_grasp import grasp_begins, grasp_estimate
from .predicted_flow import best_reproduced
from .robosuite_experts import CLOSED_M, GRASP_HOLD_TICKS, OPEN_M, TCP_FRAME, UP, Leg, run_legs

LIMIT_MARGIN_RAD = REFLEX_ERROR_RAD
"""Every plan's waypoints and grasp goals keep this far inside the position limits: the arm tracks within the
reflex's bound or is stopped, so its measured state stays inside them (on a limit, it read past it on about
half the ticks: robosuite PickPlaceCan validation seed 29, 461 ticks, by < 5e-5 rad)."""
def trusted_frames(sol) -> int | None:
    """The frames 1..k of a failed plan that can still be executed (k ≥ 1), or None: those before the solve's
    ``first_bad_frame``, where the robot leaves the view or the residual first passes the bound (a learned flow
    from a state mid-task may explain the next frames well and drift from rigid motion later: robosuite
    validation seeds 25-29, 12 of 20 episodes)."""
    bad = sol.stats.get("first_bad_frame")
    return bad - 1 if bad is not None and bad > 1 else None


def feasible_frames(waypoints: np.ndarray, robot, interval_s: float | None) -> int | None:
    """The frames 1..k of a plan before the first whose joint step from the one before exceeds, on some joint,
    its velocity limit times ``interval_s`` (the longest time between two of the flow's frames in the demos): a
    step no demo's arm could have made (a solve flipping the wrist, 3.8-4.3 rad between two frames: robosuite
    validation PickPlaceCan seeds 25, 28, 36 and 38). None where every step could be made (or no
    ``interval_s``); 0 where the first cannot."""
    if interval_s is None:
        return None
    jumps = np.any(np.abs(np.diff(waypoints, axis=0)) > robot.velocity_limit * interval_s, axis=1)
    return int(np.argmax(jumps)) if jumps.any() else None


class JointExecutor:
    """Runs one episode in a torque-driven scene, asking ``flow_source(scene)`` for a flow at every plan."""

    def __init__(self, scene, flow_source: Callable[[object], Flow], config: JointExecutorConfig | None = None):
        self.scene, self.flow_source = scene, flow_source
        self.config = config or JointExecutorConfig()
        self.robot = scene.robot
        self.fingers = finger_names(self.robot)
        self.full_opening = finger_separation(self.robot)
        self.controller = JointController(scene, saturation_reflex=self.config.saturation_reflex,
                                          hold_stiffness=self.config.hold_stiffness)
        self.solve_s = self.flow_s = 0.0
        self.home = self.controller.q_c.copy()
        self.start_separation = scene.gripper_separation()  # the Panda's fingers start half open
        self.grasps = self.missed_grasps = self.lost_grips = 0
        self.solve_status: list[str] = []
        self.first_flow: Flow | None = None

    def _opening(self) -> float:
        """The fingers' state now: as last commanded (a robot knows what it told its gripper), open before any
        command (the Panda starts half open, holding nothing)."""
        last = self.controller.opening_c
        return OPEN_M if last is None else last

    def on_object(self, point: np.ndarray, way_in: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the hand coming in along ``way_in`` comes from above: the grasp moved onto the axis of the
        object under ``point`` (with ``grasp_ray``, under where its ray meets what the camera sees), halfway
        up, as the depth sensor shows it now (the robot's own pixels left out), and approached straight down.
        From the side, with ``side_grasp``: onto the centre of the face ahead (:func:`~ecflow_opt.grasp.
        grasp_from_side`), the way in kept. As they are otherwise, or where the depth shows no object there."""
        cfg = self.config
        from_above = way_in[2] >= cfg.from_above_cos
        if not (from_above or cfg.side_grasp):
            return point, way_in
        obs = self.scene.observe(rgb=False)
        points = lift_image(obs.depth, obs.camera, ~obs.robot_mask)[1]
        if not from_above:
            found = grasp_from_side(points, point, way_in)
            return (point if found is None else found), way_in
        estimate = point
        if cfg.grasp_ray:
            on_ray = along_ray(surface_depth(obs.depth, obs.robot_mask), obs.camera, point)
            estimate = point if on_ray is None else on_ray
        found = grasp_on_object(points, estimate, cfg.grasp_search_m)
        return (point, way_in) if found is None else (found, np.array([0.0, 0.0, 1.0]))

    def _solver(self) -> Callable[[Flow], object]:
        """``solve_horizon`` as this plan runs it: the fingers left out, and with ``free_space`` the surfaces
        the depth sensor shows now."""
        cfg = self.config
        surface = None
        if cfg.free_space:
            obs = self.scene.observe(rgb=False)
            surface = surface_depth(obs.depth, obs.robot_mask)
        return lambda f: solve_horizon(f, self.robot, mode=cfg.mode, exclude_links=self.fingers, free_space=surface)

    def plan(self) -> tuple[Flow, object, np.ndarray, np.ndarray, np.ndarray] | None:
        """The next plan: (its flow, its solve, where the flow has the gripper closed and seen at waypoints
        0..T, and the finger separations it shows there), or None where the solve failed (the frames that can
        be trusted planned where a full solve is refused). With ``release_past_held``, fingers that hold
        something now open only past it (:meth:`_held_reading`)."""
        scene, cfg = self.scene, self.config
        t0 = time.perf_counter()
        flows = self.flow_source(scene)
        t1 = time.perf_counter()
        solve = self._solver()
        flow, sol = best_reproduced(flows, solve)
        self.first_flow = self.first_flow or flow
        flow, sol = self._executable(flow, sol, solve)
        self.flow_s, self.solve_s = self.flow_s + t1 - t0, self.solve_s + time.perf_counter() - t1
        self.solve_status.append("a joint step no demo could make at frame 1" if sol is None else sol.status)
        if sol is None or not sol.ok:
            return None
        separations = flow_separations(flow, sol, self.robot, scene.gripper_separation())
        if cfg.clip_opening:  # fingers cannot open past their full opening: a flow showing it shows the hand's roll
            separations = np.clip(separations, 0.0, self.full_opening)
        closed, seen = closed_from_separations(separations, self._opening() == CLOSED_M, cfg.close_ratio,
                                               self.full_opening, cfg.finger_reading, cfg.release_share,
                                               cfg.own_frame)
        if closed[0]:
            closed = self._held_reading(closed, separations, 0)
        return flow, sol, closed, seen, separations

    def _executable(self, flow: Flow, sol, solve: Callable[[Flow], object]) -> tuple[Flow, object]:
        """The flow and solve of the frames that can be executed: where the solve failed, those before its
        first bad frame (:func:`trusted_frames`); then those before a joint step no demo could make
        (:func:`feasible_frames`), the solve None where even the first could not be made."""
        keep = None if sol.ok else trusted_frames(sol)
        if keep is not None:
            flow = flow.truncated(keep)
            sol = solve(flow)
        feasible = feasible_frames(sol.waypoints, self.robot, self.config.frame_interval_s) if sol.ok else None
        if feasible == 0:
            return flow, None
        if feasible is not None:
            flow = flow.truncated(feasible)
            sol = solve(flow)
        return flow, sol

    def _held_reading(self, closed: np.ndarray, separations: np.ndarray, w: int) -> np.ndarray:
        """``closed`` with its waypoints from ``w`` on read as fingers holding what they hold now
        (:func:`~ecflow_opt.gripper.closed_while_holding`), where ``release_past_held`` asks for it and they
        hold something; else as it is."""
        if not self.config.release_past_held or self._holds_nothing():
            return closed
        out = closed.copy()
        out[w:] = closed_while_holding(separations[w:], self.scene.gripper_separation(),
                                       self.config.release_share, self.full_opening, self.config.own_frame)
        return out

    def plan_and_run(self) -> bool:
        """One plan, executed; False when its solve failed or a move was stopped (refused or a reflex), the arm
        then returned to where the episode began where ``retry_stopped`` asks for it and the fingers are open."""
        ok = self._plan_and_run()
        if not ok and self.config.retry_stopped and self._opening() != CLOSED_M:
            self._back_home(hold_open=False)
        return ok

    def _plan_and_run(self) -> bool:
        """One plan, executed (:meth:`plan_and_run`) without the retry of a failed one."""
        cfg, c = self.config, self.controller
        if cfg.retry_lost and self._lost():
            return self._back_home()
        planned = self.plan()
        if planned is None:
            c.hold(cfg.settle_ticks, self._opening())
            return False
        _, sol, closed, seen, separations = planned
        if grasp_begins(closed):
            return self._grasp_and_follow(sol.waypoints, closed, seen, separations)
        return self._follow(sol.waypoints, closed)

    def _grasp_and_follow(self, waypoints: np.ndarray, closed: np.ndarray, seen: np.ndarray,
                          separations: np.ndarray) -> bool:
        """The grasp phase of a plan that closes the gripper, then (``follow``) the plan's frames after the grasp
        closed (with ``release_past_held``, read as holding what the grasp holds); a missed grasp retried from
        the start (``retry_missed``). False when a move was stopped."""
        cfg = self.config
        w, point, way_in, hand = grasp_estimate(self.robot, waypoints, closed, seen)
        point, way_in = self.on_object(point, way_in)
        start = point + cfg.approach_height_m * way_in
        ok = self._grasp(start, point, hand)
        if ok and self._missed() and cfg.retry_missed:
            return self._back_home(Leg(start, OPEN_M, rotation=hand))
        if not ok or cfg.after_grasp == "replan" or w == len(waypoints) - 1:
            return ok  # holding something changes what comes next: plan again from here
        return self._follow(waypoints[w:], self._held_reading(closed, separations, w)[w:])

    def _grasp(self, start: np.ndarray, point: np.ndarray, hand: np.ndarray) -> bool:
        """The tool centre point to ``start``, guarded to ``point``, close and hold, the hand at rotation ``hand``;
        False (and never closed) where the reflex stopped an approach or a target lies out of the arm's reach."""
        c, cfg = self.controller, self.config
        reach = [Leg(start, OPEN_M, rotation=hand)]
        grasp = [Leg(point, OPEN_M, rotation=hand), Leg(point, CLOSED_M, GRASP_HOLD_TICKS, rotation=hand)]
        try:
            ok = run_legs(c, reach, cfg.plan_scale, LIMIT_MARGIN_RAD) and \
                run_legs(c, grasp, cfg.approach_scale, LIMIT_MARGIN_RAD)
        except ReachError:  # a plan's grasp out of the arm's reach fails the plan, not the episode
            ok = False
        c.hold(cfg.settle_ticks, CLOSED_M if ok else self._opening())
        self.grasps += int(ok)
        return ok

    def _holds_nothing(self) -> bool:
        """Whether the fingers have closed under :data:`MISSED_GRASP_M`: nothing between them."""
        return self.scene.gripper_separation() < MISSED_GRASP_M

    def _missed(self) -> bool:
        """Whether the grasp just made holds nothing."""
        missed = self._holds_nothing()
        self.missed_grasps += int(missed)
        return missed

    def _lost(self) -> bool:
        """Whether the gripper, commanded closed, now holds nothing."""
        lost = self._opening() == CLOSED_M and self._holds_nothing()
        self.lost_grips += int(lost)
        return lost

    def _back_home(self, out: Leg | None = None, hold_open: bool = True) -> bool:
        """After a missed grasp the hand out to ``out`` (open), after a lost grip (``out`` None) the fingers
        opened where the hand is (``hold_open``); then the arm to where the episode began, and with
        ``retry_as_started`` the fingers to the separation they began at."""
        c, cfg = self.controller, self.config
        if out is not None and not run_legs(c, [out], cfg.approach_scale, LIMIT_MARGIN_RAD):
            return False
        if out is None and hold_open:
            c.hold(cfg.settle_ticks, OPEN_M)
        if out is None and cfg.retreat_up:
            self._rise()
        fingers = self.start_separation if cfg.retry_as_started else OPEN_M
        return self._follow(np.stack([c.q_c, self.home]), np.zeros(2, dtype=bool), fingers)

    def _rise(self) -> None:
        """The tool centre point straight up by ``approach_height_m``, guarded (``approach_scale``), the hand's
        rotation and the fingers kept: out of what the hand touches, as the experts rise after a release (the
        arm's way back in joint space struck the bin with the can released in it, a placed can's success needing
        the hand 4.2 cm off it: PickPlaceCan validation seed 33). Stopped or out of reach, the arm stays where
        it is."""
        c, cfg = self.controller, self.config
        up = frame_poses(self.robot, c.q_c, [TCP_FRAME])[0][:3, 3] + cfg.approach_height_m * UP
        try:
            run_legs(c, [Leg(up, self._opening())], cfg.approach_scale, LIMIT_MARGIN_RAD)
        except ReachError:
            pass

    def _follow(self, waypoints: np.ndarray, closed: np.ndarray, open_m: float = OPEN_M) -> bool:
        """The arm from where it stands through ``waypoints[1:]`` (TOPP-RA; :data:`LIMIT_MARGIN_RAD` inside the
        position limits), the gripper closed at those the flow reads closed and ``open_m`` apart at the others;
        False when a command was refused. Stopped, the fingers stay as they were, or with ``release_on_stop``
        open where the waypoint after the one the arm was heading to opens them (:meth:`_stopped_opening`)."""
        c, cfg = self.controller, self.config
        here = inside_limits(self.robot, c.q_c, 0.0)  # a stop may end a tolerance past a limit
        ahead = inside_limits(self.robot, waypoints[1:], LIMIT_MARGIN_RAD) if len(waypoints) > 1 else here[None]
        traj = time_parameterize(np.vstack([here, ahead]), self.robot, cfg.plan_scale, cfg.plan_scale)
        times, heading = traj.waypoint_times, 0  # heading: the waypoint the arm last moved towards

        def opening(t: float) -> float:
            nonlocal heading
            heading = min(int(np.searchsorted(times, t, side="right")), len(closed) - 1)
            return CLOSED_M if closed[heading] else open_m

        ok = c.follow(traj, opening)
        c.hold(cfg.settle_ticks, opening(traj.duration) if ok else self._stopped_opening(closed, heading, open_m))
        return ok

    def _stopped_opening(self, closed: np.ndarray, heading: int, open_m: float) -> float:
        """The fingers after a plan stopped on its way to waypoint ``heading``: as they were, or, with
        ``release_on_stop``, ``open_m`` where they are closed there and the next waypoint opens them (what the
        hand lowered has touched down short of where the plan lets go: PickPlaceCan validation seed 25, the can
        in its bin quadrant, lifted out again by the next plan)."""
        c = self.controller
        releases = heading + 1 < len(closed) and closed[heading] and not closed[heading + 1]
        return open_m if self.config.release_on_stop and releases and c.opening_c == CLOSED_M else c.opening_c

    def run(self) -> dict:
        """The episode; its record (success, plans, ticks, tracking errors, refused commands, timings)."""
        scene, cfg, c = self.scene, self.config, self.controller
        t_start, plans, failed, status = time.perf_counter(), 0, 0, "out of plans"
        max_ticks = int(cfg.max_seconds / scene.dt)
        try:
            while plans < cfg.max_plans and c.tracking.ticks < max_ticks and not c.success:
                failed += int(not self.plan_and_run())
                plans += 1
        except ECFlowError as exc:  # a typed failure ends the episode as a failure, with its reason
            status = f"{type(exc).__name__}: {exc}"
        success = bool(c.success or scene.success())
        if success:
            status = "success"
        elif c.tracking.ticks >= max_ticks:
            status = "time limit reached"
        t = c.tracking
        return {"task": scene.task.name, "seed": scene.seed, "success": success, "status": status, "plans": plans,
                "failed_plans": failed, "ticks": t.ticks, "seconds_simulated": t.ticks * scene.dt,
                "tracking_rms_rad": t.rms_rad(), "tracking_max_rad": t.max_rad(),
                "refused_commands": t.refused_commands, "saturated_ticks": t.saturated_ticks, "reflexes": t.reflexes,
                "state_violations": t.state_violations,
                "grasps": self.grasps, "missed_grasps": self.missed_grasps, "lost_grips": self.lost_grips,
                "wall_s": time.perf_counter() - t_start, "solve_s": self.solve_s, "flow_s": self.flow_s,
                "solve_status": self.solve_status}
