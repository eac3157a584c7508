"""How flows become joint motion in :class:`~ecflow_opt.sim.joint_executor.JointExecutor`: its options, each
chosen on validation seeds (docs/robosuite.md), with their bounds."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import InvalidInputError
from ..gripper import FINGER_READINGS
from ..solve import MODES
from .robosuite_experts import PLAN_SCALE

APPROACH_SCALE = 0.1
"""The grasp's last ``approach_height_m`` at this fraction of the limits, a third of ``PLAN_SCALE``: a guarded
move, so that what the hand strikes there it strikes slowly."""
AFTER_GRASP = ("replan", "follow")
"""After a grasp: plan afresh from the grasp, or go on with the plan's own frames after it first."""
MISSED_GRASP_M = 0.02
"""A grasp whose fingers closed to under this separation holds nothing: closed on the thinnest thing grasped,
Door's 3 cm lever, they read 4.1 cm; on nothing, 0.1-0.4 cm (robosuite validation seeds 25-28)."""


@dataclass(frozen=True)
class JointExecutorConfig:
    """How flows become joint motion.

    Attributes:
        mode: ``solve_horizon`` mode. max_plans: plans per episode. max_seconds: the episode's time limit.
        plan_scale: fraction of the velocity and acceleration limits the plans use.
        close_ratio: closed below this fraction of the open finger separation (the Panda closed on Lift's
            4 cm cube: 0.70-0.72 of its 8 cm; 0.7 missed 1 of 10 grasps on validation seeds 25-34, 0.8 none).
        release_ratio: the relative-gap reading: a closed gripper opens where the flow's separation rises by
            this share of the gap left to full opening (None: 1 − ``close_ratio``, the share by which an open
            one closes).
        approach_height_m: grasp phase: how far short of the grasp point the approach starts (m).
        approach_scale: grasp phase: fraction of the limits for the last ``approach_height_m`` to the grasp, a
            guarded move (a cube struck at the plans' 30 % pushed the wrist 0.032 rad off its command before
            the reflex's stop took hold).
        from_above_cos: grasp phase: a way in whose direction has at least this upward component comes from
            above, and the grasp is placed on the object the depth image shows there (the sparse frames
            blend the last 10 cm straight down with the travel before: 0.67 on PickPlaceCan validation seed
            48; a lever's way in is level).
        settle_ticks: ticks held still after each plan before the next flow is asked for.
        grasp_search_m: grasp phase, from above: where the depth shows nothing under the grasp point, the
            nearest object within this distance of it is grasped (m; 0: none;
            :func:`~ecflow_opt.grasp.grasp_on_object`).
        after_grasp: one of :data:`AFTER_GRASP`: ``"replan"`` asks for a new flow from the grasp;
            ``"follow"`` first runs the rest of the plan that led to it, its frames after the first closed
            one, since a flow predicted from the task's start has seen the whole task while one asked for
            mid-task starts from a state a model saw far less often in training.
        free_space: each plan's visible points held in front of the surfaces the depth sensor shows at its
            start, the robot's own pixels left out (:mod:`ecflow_opt.free_space`): the image cannot see an
            error along the camera's ray.
        grasp_ray: grasp phase, from above: the grasp estimate first moved along the camera's ray to the
            surface the depth sensor shows at its pixel (:func:`~ecflow_opt.grasp.along_ray`), then placed on
            the object there.
        side_grasp: grasp phase, from the side (a way in below ``from_above_cos``): the grasp moved across
            the way in onto the centre of the face the depth sensor shows ahead of the hand
            (:func:`~ecflow_opt.grasp.grasp_from_side`; Door's lever stands centimetres off a flow's estimate).
        retry_missed: a grasp whose fingers closed on nothing (measured separation under
            :data:`MISSED_GRASP_M`) is retried: the hand backs out along its way in, opens, the arm returns to
            where the episode began, and the next plan is asked from there, a state like those the demos start
            from, with a fresh sample of the flow.
        retry_lost: a grip lost after its grasp (the gripper commanded closed, its measured separation under
            :data:`MISSED_GRASP_M` at the start of a plan: what it held slipped out) is retried as a missed
            one: the fingers open where the hand is, the arm returns to where the episode began and the next
            plan is asked from there.
        frame_interval_s: the longest time between two of the flow's frames in the demos the model learned
            from (s; :func:`~ecflow_opt.data.training.longest_frame_interval_s`): a plan's frames are cut before
            the first whose joint step exceeds the velocity limit times it
            (:func:`~ecflow_opt.sim.joint_executor.feasible_frames`; None: never).
        retry_stopped: a plan that failed with the fingers open (a reflex stopped its approach or its move, a
            grasp lay out of reach, its solve failed) is retried as a missed grasp: the arm returns to where
            the episode began and the next plan is asked from there, not from where the arm stopped, a state
            the demos never show.
        retreat_up: a retry after a lost grip or a stopped plan (``retry_lost``, ``retry_stopped``) first raises
            the tool centre point straight up by ``approach_height_m``, guarded, before the arm returns (a
            missed grasp already backs out along its way in).
        release_on_stop: a plan stopped (a reflex) with the fingers closed on its way to a waypoint after which
            the flow opens them opens them where it stopped (:meth:`~ecflow_opt.sim.joint_executor.
            JointExecutor._stopped_opening`).
        retry_as_started: a retry (``retry_missed``, ``retry_lost``, ``retry_stopped``) also returns the
            fingers to the separation they began the episode at (the Panda's half-open 4.2 cm, as every demo
            begins), not fully open.
        saturation_reflex: the reflex also trips where a tick's torque saturates with the tracking error past
            :data:`~ecflow_opt.sim.joint_control.SATURATED_REFLEX_RAD` (the arm pressed on what its motors
            cannot move: stopped early, the braking stays within the tracking bound).
        release_past_held: fingers that hold something (measured separation at least :data:`MISSED_GRASP_M`)
            open only where the flow shows them opening past it (:func:`~ecflow_opt.gripper.
            closed_while_holding`): a flow showing them closing through a held lever shows the hand's roll.
        hold_stiffness: the joint impedance's stiffness while the fingers are commanded closed, a share of
            its free-space stiffness, the reflexes scaled alike (:class:`~ecflow_opt.sim.joint_control.
            JointController`; 1: as in free space): a lever gripped on its axis leads the hand along its own arc.
        finger_reading: one of :data:`~ecflow_opt.gripper.FINGER_READINGS`: the gripper closed where the
            flow's finger separation lies below ``close_ratio`` of the full opening (``"absolute"``), or where
            it has fallen by ``1 − close_ratio`` of it from the widest the flow showed (``"relative"``: a
            learned flow shows the fingers' motion damped); ``"relative-gap"`` opens again where it has risen
            by ``1 − close_ratio`` of the gap left to full opening (a held object keeps the fingers apart).
        clip_opening: the flow's finger separations clipped to [0, the full opening] before they are read
            (fingers cannot open wider: a flow showing 9.5-11.9 cm shows something else, robosuite Door
            validation seeds 41 and 43).
        own_frame: the relative readings flip the gripper only where a frame's own separation, not only its
            3-frame median, lies past the change (:func:`~ecflow_opt.gripper.closed_states_relative`).
    """

    mode: str = "full"
    max_plans: int = 3
    max_seconds: float = 20.0
    plan_scale: float = PLAN_SCALE
    close_ratio: float = 0.8
    release_ratio: float | None = None
    approach_height_m: float = 0.10
    approach_scale: float = APPROACH_SCALE
    from_above_cos: float = 0.5
    settle_ticks: int = 100
    after_grasp: str = "replan"
    grasp_search_m: float = 0.0
    free_space: bool = False
    grasp_ray: bool = False
    side_grasp: bool = False
    retry_missed: bool = False
    retry_lost: bool = False
    frame_interval_s: float | None = None
    retry_stopped: bool = False
    retry_as_started: bool = False
    retreat_up: bool = False
    release_on_stop: bool = False
    saturation_reflex: bool = False
    release_past_held: bool = False
    hold_stiffness: float = 1.0
    finger_reading: str = "absolute"
    clip_opening: bool = False
    own_frame: bool = False

    @property
    def release_share(self) -> float:
        """The share of the gap to full opening by which a closed gripper's separation rises to open."""
        return 1.0 - self.close_ratio if self.release_ratio is None else self.release_ratio

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidInputError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.after_grasp not in AFTER_GRASP:
            raise InvalidInputError(f"after_grasp must be one of {AFTER_GRASP}, got {self.after_grasp!r}")
        if self.finger_reading not in FINGER_READINGS:
            raise InvalidInputError(f"finger_reading must be one of {FINGER_READINGS}, got {self.finger_reading!r}")
        if self.max_plans < 1 or self.max_seconds <= 0 or not 0 < self.plan_scale <= 1 \
                or not 0 < self.approach_scale <= 1 or not self.grasp_search_m >= 0 \
                or not 0 < self.hold_stiffness <= 1 or not 0 < self.close_ratio < 1 \
                or not 0 < self.release_share < 1 \
                or not (self.frame_interval_s is None or self.frame_interval_s > 0):
            raise InvalidInputError("max_plans >= 1, max_seconds > 0, plan_scale, approach_scale and hold_stiffness "
                                    "in (0, 1], close_ratio and release_ratio in (0, 1), grasp_search_m >= 0 "
                                    "and frame_interval_s > 0 are required")
