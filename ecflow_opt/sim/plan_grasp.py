"""Where a solved plan grasps: the grasp point and the way in, read from the plan's own tool centre points and
where the flow has the gripper closed (:class:`~ecflow_opt.sim.joint_executor.JointExecutor`'s grasp phase)."""

from __future__ import annotations

import numpy as np

from ..kinematics import frame_poses
from .robosuite_experts import TCP_FRAME

GRASP_RISE_M = 0.05  # the pick experts rise 8-15 cm before they move over; a lever turns up 2-3 cm
LEVEL_COS = 0.5
"""A way in from below is levelled where at least this much of it is level, else taken from above (a hand
rising to a grasp point over it came up through what holds the object: docs/robosuite.md)."""


def grasp_point(tcps: np.ndarray, last_open: int, first_closed: int, rise_m: float = GRASP_RISE_M) -> np.ndarray:
    """Where the fingers closed, from the tool centre points of a plan whose gripper is open at waypoint
    ``last_open`` and closed at ``first_closed``: the sparse frames rarely catch the moment, so at the lowest
    height between the two, under the first closed waypoint, or, where the hand had already risen by more than
    ``rise_m`` there (a lift or carry under way), under the last open one."""
    low = tcps[last_open: first_closed + 1, 2].min()
    point = (tcps[first_closed] if tcps[first_closed, 2] - low <= rise_m else tcps[last_open]).copy()
    point[2] = low
    return point


def approach_direction(path: np.ndarray, point: np.ndarray, min_m: float = 0.02,
                       level_cos: float = LEVEL_COS) -> np.ndarray:
    """Unit direction from the grasp ``point`` back along the plan's own ``path`` of tool centre points up to
    it: towards the last of them at least ``min_m`` away (straight up when none is). Never from below: what
    lies under a grasp holds the object up, so a way in from below is levelled, d ← (d_x, d_y, 0) / ‖·‖, or,
    where less than ``level_cos`` of it is level, comes straight from above."""
    away = path - point
    far = np.flatnonzero(np.linalg.norm(away, axis=1) >= min_m)
    if len(far) == 0:
        return np.array([0.0, 0.0, 1.0])
    d = away[far[-1]] / np.linalg.norm(away[far[-1]])
    if d[2] >= 0.0:
        return d
    level = np.linalg.norm(d[:2])
    return np.array([d[0] / level, d[1] / level, 0.0]) if level >= level_cos else np.array([0.0, 0.0, 1.0])


def grasp_estimate(robot, waypoints: np.ndarray, closed: np.ndarray, seen: np.ndarray
                   ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """A plan's grasp, read from its waypoints (T+1, n) and where the flow has the gripper ``closed`` and
    ``seen``, open at waypoint 0 and closed at some later one: (the first closed waypoint w, the grasp point
    (:func:`grasp_point`, between the last seen open waypoint and w), the way in (:func:`approach_direction`),
    the hand's rotation (3x3) at the last open waypoint)."""
    w = int(np.argmax(closed))
    last_open = max(1, int(np.flatnonzero(seen[:w])[-1])) if seen[:w].any() else max(w - 1, 1)
    poses = frame_poses(robot, waypoints, [TCP_FRAME])[:, 0]
    tcps = poses[:, :3, 3]
    point = grasp_point(tcps, last_open, w)
    return w, point, approach_direction(tcps[: last_open + 1], point), poses[last_open, :3, :3]


def grasp_begins(closed: np.ndarray) -> bool:
    """Whether a plan's gripper, open at waypoint 0, closes at a later one: the plan starts with a grasp."""
    return bool(not closed[0] and closed.any())
