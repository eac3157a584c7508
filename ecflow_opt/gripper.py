"""How far the gripper closed, read from the flow of points on its fingers.

The arm model holds the fingers at their reference opening, so a solved plan moves each finger rigidly
with the hand. The fingers close together: a closure c (m, the drop in finger separation since frame 0)
moves the prismatic joint k of each finger by σ_k c/2 toward its closed end (σ_k = ±1). A point on finger k
then sits at X_i(c) = X_i + a_k σ_k c/2, where X_i is the point under the plan (q_t, reference opening) and
a_k the joint's world direction. With d_i = ∂π(X_i(c))/∂c (px per m), each visible finger point gives
c_i = d_iᵀ (uv_i − π(X_i)) / ‖d_i‖², and the estimate is their median weighted by ‖d_i‖² (points whose
slide runs along the viewing ray say little and weigh little). Pooling both fingers keeps the estimate
alive when one of them is hidden.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.ndimage import median_filter

from .camera import Camera
from .errors import InvalidInputError
from .flow import VISIBILITY_THRESHOLD, Flow
from .kinematics import full_configuration
from .robot import Robot
from .robot_loading import load_robot
from .solution import Solution


def finger_links(robot: Robot) -> dict[int, int]:
    """Links moved by a gripper joint: {index into ``robot.links``: index into ``robot.gripper.joints``}."""
    fm = robot.full_model
    if fm is None or robot.gripper is None:
        return {}
    joint_ids = [fm.getJointId(j) for j in robot.gripper.joints]
    out = {}
    for j, link in enumerate(robot.links):
        parent = fm.frames[fm.getFrameId(link.name)].parentJoint
        if parent in joint_ids:
            out[j] = joint_ids.index(parent)
    return out


def finger_names(robot: Robot) -> tuple[str, ...]:
    """The names of the links a gripper joint moves (what a solve leaves out: ``exclude_links``)."""
    return tuple(robot.links[j].name for j in finger_links(robot))


def closing_directions(robot: Robot) -> np.ndarray:
    """σ_k (k,): each gripper joint's direction from its reference toward its closed end (the farther limit)."""
    grip = robot.gripper
    return np.where(grip.upper - grip.reference >= grip.reference - grip.lower, 1.0, -1.0)


def finger_separation(robot: str | Robot, g: np.ndarray | None = None) -> float:
    """Distance between the origins of the first two finger links at gripper joints ``g`` (default the
    reference opening), m."""
    robot = load_robot(robot)
    fingers = list(finger_links(robot))
    if len(fingers) < 2:
        raise InvalidInputError(f"robot {robot.name!r} has fewer than two finger links")
    g = robot.gripper.reference if g is None else np.asarray(g, dtype=float)
    fm = robot.full_model
    data = fm.createData()
    pin.framesForwardKinematics(fm, data, full_configuration(robot, np.zeros(robot.n_dof), g))
    a, b = (data.oMf[fm.getFrameId(robot.links[j].name)].translation for j in fingers[:2])
    return float(np.linalg.norm(a - b))


def gripper_closure(flow: Flow, solution: Solution, robot: str | Robot, camera: Camera | None = None,
                    min_points: int = 2, eps: float = 1e-4) -> np.ndarray:
    """Closure of the gripper since frame 0 per future frame, (T,) metres of finger separation
    (positive = closing), NaN where fewer than ``min_points`` visible finger points are seen (see the
    module docstring). Solve with ``exclude_links`` set to the finger links, so that the plan's hand pose
    is not pulled by the fingers' own motion."""
    robot = load_robot(robot)
    camera = camera if camera is not None else flow.camera
    if camera is None:
        raise InvalidInputError("gripper_closure needs the flow's camera")
    fingers = finger_links(robot)
    fm = robot.full_model
    data = fm.createData()
    grip = robot.gripper
    g_ref = grip.reference
    sigma = closing_directions(robot)
    out = np.full(flow.horizon, np.nan)
    for t in range(flow.horizon):
        seen = (flow.visible[:, t + 1] >= VISIBILITY_THRESHOLD) & np.all(np.isfinite(solution.p_link), axis=1)
        c, w = [], []
        for link, k in fingers.items():
            idx = np.flatnonzero(seen & (solution.link_of == link))
            if len(idx) == 0:
                continue
            fid = fm.getFrameId(robot.links[link].name)
            poses = []
            for dg in (0.0, 0.5 * sigma[k] * eps):
                g = g_ref.copy()
                g[k] += dg
                pin.framesForwardKinematics(fm, data, full_configuration(robot, solution.q[t], g))
                poses.append(data.oMf[fid].homogeneous.copy())
            X = solution.p_link[idx] @ poses[0][:3, :3].T + poses[0][:3, 3]
            uv_ref = camera.project(X)[0]
            d = (camera.project(X + poses[1][:3, 3] - poses[0][:3, 3])[0] - uv_ref) / eps  # px per m of closure
            wi = np.sum(d**2, axis=1)
            good = wi > 1e-9
            c.append(np.sum(d * (flow.uv[idx, t + 1] - uv_ref), axis=1)[good] / wi[good])
            w.append(wi[good])
        if not c or sum(len(x) for x in c) < min_points:
            continue
        c, w = np.concatenate(c), np.concatenate(w)
        order = np.argsort(c)
        cw = np.cumsum(w[order])
        out[t] = c[order][np.searchsorted(cw, 0.5 * cw[-1])]
    return out


FINGER_READINGS = ("absolute", "relative", "relative-gap")
"""How a flow's finger separations become gripper states: against a fixed level (:func:`closed_states`) or
by how far they fall from the widest shown, or rise from the narrowest (:func:`closed_states_relative`)."""


def closed_waypoints(flow: Flow, solution: Solution, robot: str | Robot, separation_now: float,
                     closed_now: bool, close_ratio: float, reading: str = "absolute",
                     release_ratio: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Whether the gripper is closed at waypoints 0..T, and whether the flow saw the fingers there.

    The flow's closure (:func:`gripper_closure`) read as states by :func:`closed_states` (``reading``
    ``"absolute"``: closed below ``close_ratio`` of the full opening) or :func:`closed_states_relative`
    (``"relative"``: a change of ``1 − close_ratio`` of it flips the state; on a flow that shows the fingers
    fully open, both close at the same separation; ``"relative-gap"``: so, but opening by ``release_ratio``
    of the gap left to full opening, by default ``1 − close_ratio``).
    """
    robot = load_robot(robot)
    return closed_from_separations(flow_separations(flow, solution, robot, separation_now), closed_now,
                                   close_ratio, finger_separation(robot), reading, release_ratio)


def closed_from_separations(separations: np.ndarray, closed_now: bool, close_ratio: float, full_m: float,
                            reading: str = "absolute", release_ratio: float | None = None,
                            own_frame: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """:func:`closed_waypoints` from the flow's finger ``separations`` at frames 0..T (:func:`flow_separations`,
    m, NaN where unseen) and the full opening ``full_m``: (closed, seen) at each frame (``own_frame``: the
    relative readings' flip needs the frame's own separation past the change too)."""
    if reading not in FINGER_READINGS:
        raise InvalidInputError(f"reading must be one of {FINGER_READINGS}, got {reading!r}")
    now = float(separations[0])
    closure = now - separations
    if reading in ("relative", "relative-gap"):
        closed = closed_states_relative(closure, now, closed_now, (1.0 - close_ratio) * full_m,
                                        full_m if reading == "relative-gap" else None, release_ratio, own_frame)
    else:
        closed = closed_states(closure, now, closed_now, close_ratio * full_m)
    return closed, np.isfinite(closure)


def flow_separations(flow: Flow, solution: Solution, robot: str | Robot, separation_now: float) -> np.ndarray:
    """The finger separation the flow shows at frames 0..T, m: s_t = ``separation_now`` − the closure since
    frame 0 (:func:`gripper_closure`); NaN where unseen, s_0 = ``separation_now``."""
    return separation_now - np.concatenate([[0.0], gripper_closure(flow, solution, load_robot(robot))])


def closed_while_holding(separations: np.ndarray, held_m: float, release_ratio: float, full_m: float,
                         own_frame: bool = False) -> np.ndarray:
    """Closed at frames 0..k of a plan whose fingers, closed at frame 0, hold something ``held_m`` apart
    (measured), from the flow's ``separations`` there (m, NaN where unseen): floored at ``held_m``, since
    fingers closed on an object cannot close through it and a flow that shows them doing so shows something
    else (Door: the hand's roll read as the fingers' closing, 4.8 → 0.3 → 3.9 cm with the lever held at 4.2,
    validation seed 32), then read as :func:`closed_states_relative` reads a closed gripper with the full
    opening ``full_m``: open where the median rises by ``release_ratio`` r of the gap from ``held_m`` to full
    opening, s̃_t > h + r (full − h) (``own_frame``: and s_t too)."""
    s = np.where(np.isfinite(separations), np.maximum(separations, held_m), np.nan)
    s[0] = held_m
    return closed_states_relative(held_m - s, held_m, True, release_ratio * full_m, full_m, own_frame=own_frame)


def _held_closure(closure: np.ndarray) -> np.ndarray:
    """The closure with an unseen frame (NaN) holding the one before it (frame 0 is 0: seen)."""
    closure = np.array(closure, dtype=float)
    for t in range(1, len(closure)):
        if not np.isfinite(closure[t]):
            closure[t] = closure[t - 1]
    return closure


def closed_states(closure: np.ndarray, separation_now: float, closed_now: bool, closed_below_m: float) -> np.ndarray:
    """Closed at frames 0..T, from the flow's ``closure`` there (m, 0 at frame 0, NaN where unseen).

    The separation at frame t is the measured one less the closure, an unseen frame keeping the previous
    closure and a 3-frame median keeping one bad frame from flipping the gripper; closed where it falls below
    ``closed_below_m``. Frame 0 is ``closed_now``. A gripper commanded open that is not open (the Panda starts
    half open, 4.2 cm) stays open until the flow has shown it open: at 4.2 cm, a frame before the fingers
    opened read as closed and started a grasp there (robosuite Door, validation seed 33).
    """
    closure = _held_closure(closure)
    shown_open = np.logical_or.accumulate(separation_now - closure >= closed_below_m)
    closure = median_filter(closure, size=3, mode="nearest")
    closed = separation_now - closure < closed_below_m
    if not closed_now:  # shown open before the median: the opening of a half-open start may last one frame
        closed &= shown_open
    closed[0] = closed_now
    return closed


def closed_states_relative(closure: np.ndarray, separation_now: float, closed_now: bool, change_m: float,
                           full_m: float | None = None, release_ratio: float | None = None,
                           own_frame: bool = False) -> np.ndarray:
    """Closed at frames 0..T, from the flow's ``closure`` there (m, 0 at frame 0, NaN where unseen), by how the
    separation s_t = ``separation_now`` − closure_t moves rather than where it lies: a learned flow shows the
    fingers' motion damped (robosuite PickPlaceCan validation seeds 25-29: opened to 5.1-6.9 cm where the
    expert opens to 7.8, so that no 6.4 cm level was ever passed), but still shows it.

    Open, the gripper closes at the first frame whose 3-frame median s̃_t lies ``change_m`` below the widest
    s since it opened, max s_τ; closed, it opens where s̃_t lies ``change_m`` above the narrowest since it
    closed. The extremes are taken on s itself, so that a one-frame opening still counts; the median keeps
    one bad frame from flipping the state. An unseen frame holds the closure before it; frame 0 is
    ``closed_now``.

    With the full opening ``full_m``, closed, it opens where s̃_t has risen by the fraction ρ (``release_ratio``,
    by default ``change_m`` / ``full_m``) of the gap left to full opening, ρ (``full_m`` − min s_τ): an object
    held keeps the fingers apart, so a release opens them by less than a closing on nothing closes them
    (PickPlaceCan validation seed 27: the can held at 5.0 cm, the flow's release from 4.0 to 5.6 cm, its median
    1.59 cm up: short of 1.6).

    With ``own_frame``, a frame flips the state only where s_t itself lies past the change too: the median
    of a frame at the widest opening so far may lie below it (robosuite Door validation seed 41: 8.0, 11.4,
    9.8 cm, closed at frame 1 with the hand 25 cm short of the lever).
    """
    s = separation_now - _held_closure(closure)
    smooth = median_filter(s, size=3, mode="nearest")
    closed = np.zeros(len(s), dtype=bool)
    closed[0], extreme = closed_now, s[0]

    share = change_m / full_m if full_m is not None and release_ratio is None else release_ratio

    def rise(narrowest: float) -> float:
        return change_m if full_m is None else share * max(full_m - narrowest, 0.0)

    for t in range(1, len(s)):
        was = closed[t - 1]
        extreme = min(extreme, s[t]) if was else max(extreme, s[t])
        level = extreme + rise(extreme) if was else extreme - change_m
        median_past, own_past = (smooth[t] > level, s[t] > level) if was else (smooth[t] < level, s[t] < level)
        flips = median_past and (own_past or not own_frame)
        closed[t] = was != flips
        if flips:
            extreme = s[t]
    return closed
