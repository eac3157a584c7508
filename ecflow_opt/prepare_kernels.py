"""The points' preparation of ``solve_horizon`` compiled by numba (``jit=True``, ``full`` mode, ``box_3d``).

Loops over the points do what ``ecflow_opt.solve._prepare`` does with numpy: visibility zero outside the
image, the point filter (:func:`~ecflow_opt.points.filter_points`), the ``box_3d`` assignment
(:func:`~ecflow_opt.points.assign_points`; an ambiguous point's nearest surface sample on each candidate link
found by a sweep over the link's samples sorted along its longest extent: exact, what the k-d tree finds), the
link-frame coordinates at q0, the weights and the pre-checks' per-frame counts
(:class:`~ecflow_opt.prepared.PreparedPoints`); a second kernel sorts the kept points by joint for the
terms (:func:`~ecflow_opt.horizon_problem.horizon_points`). Those numpy functions are the reference the kernel is
tested against (``tests/test_prepare_kernels.py``: the same points, links, coordinates and weights); numpy's
per-call overhead on a few dozen small arrays, not arithmetic, is what the kernel saves.
"""

from __future__ import annotations

import weakref

import numpy as np

from .camera import Camera
from .flow import Flow
from .horizon_kernels import kernel
from .horizon_terms import WEIGHT_FLOOR, HorizonPoints
from .points import BOX_MARGIN_M, NEAREST_SURFACE_RATIO, NO_LINK
from .prepared import PreparedPoints
from .robot import Robot
from .solve_options import SolveOptions

# removed[...] slots, in PreparedPoints.removed's order
NOT_VISIBLE, STATIC, INVALID_DEPTH, NO_LINK_FOUND, EXCLUDED = range(5)


@kernel
def _filter(uv, visible, X, size, cam_t, cam_z, threshold, min_pairs, min_motion2, depth_range, enabled, vis,
            inside, kept, removed):
    """vis (N, F): the visibilities, zero outside the image; inside (N, F): in the image; kept (N,): the
    filter's verdict; removed: counts."""
    N, F = visible.shape
    for i in range(N):
        for f in range(F):
            u, v = uv[i, f, 0], uv[i, f, 1]
            inside[i, f] = u >= -0.5 and u <= size[0] - 0.5 and v >= -0.5 and v <= size[1] - 0.5  # NaN: outside
            vis[i, f] = visible[i, f] if inside[i, f] else 0.0
        finite = np.isfinite(X[i, 0]) and np.isfinite(X[i, 1]) and np.isfinite(X[i, 2])
        if not enabled:
            kept[i] = finite
            if not finite:
                removed[INVALID_DEPTH] += 1
            continue
        pairs = 0
        for f in range(1, F):
            if vis[i, f] >= threshold and vis[i, f - 1] >= threshold:
                pairs += 1
        visible_ok = vis[i, 0] >= threshold and pairs >= min_pairs
        moving, largest = True, -1.0  # a NaN pixel makes the largest motion NaN: not moving
        for f in range(F):
            du, dv = uv[i, f, 0] - uv[i, 0, 0], uv[i, f, 1] - uv[i, 0, 1]
            d2 = du * du + dv * dv
            if np.isnan(d2):
                moving = False
            largest = max(largest, d2)
        moving = moving and largest >= min_motion2
        z = (X[i, 0] - cam_t[0]) * cam_z[0] + (X[i, 1] - cam_t[1]) * cam_z[1] + (X[i, 2] - cam_t[2]) * cam_z[2]
        depth_ok = finite and z >= depth_range[0] and z <= depth_range[1]
        kept[i] = visible_ok and moving and depth_ok
        if not visible_ok:
            removed[NOT_VISIBLE] += 1
        elif not moving:
            removed[STATIC] += 1
        elif not depth_ok:
            removed[INVALID_DEPTH] += 1


@kernel
def _nearest_sample(p, samples, axis, start, stop):
    """Distance from p (3,) to the nearest of samples[start:stop] (S, 3), which are sorted along ``axis``: a
    sweep outward from p's place along that axis, each side stopping once the gap along the axis alone is
    no nearer than the best found (exact, as a k-d tree's query)."""
    lo, hi = start, stop  # the first sample at or beyond p along the axis: binary search
    while lo < hi:
        mid = (lo + hi) // 2
        if samples[mid, axis] < p[axis]:
            lo = mid + 1
        else:
            hi = mid
    best = np.inf
    down, up = lo - 1, lo
    while down >= start or up < stop:
        for s in (down, up):
            if s < start or s >= stop:
                continue
            gap = p[axis] - samples[s, axis]
            if gap * gap >= best:  # every sample further out on this side is further still
                if s == down:
                    down = start - 1
                else:
                    up = stop
                continue
            d0, d1, d2 = p[0] - samples[s, 0], p[1] - samples[s, 1], p[2] - samples[s, 2]
            best = min(best, d0 * d0 + d1 * d1 + d2 * d2)
        down, up = down - 1, up + 1
    return np.sqrt(best)


@kernel
def _assign(X, kept, poses, centre, half, volume, joint_of, samples, sample_axis, sample_bounds, link_of, p):
    """link_of (N,) for the kept points by the ``box_3d`` rule, NO_LINK otherwise; p (L, 3) scratch."""
    L = len(volume)
    candidate = np.empty(L, dtype=np.bool_)
    for i in range(len(X)):
        link_of[i] = NO_LINK
        if not kept[i]:
            continue
        smallest, first, last, n_in = 0, 1 << 30, -1, 0
        for j in range(L):
            inside = True
            for k in range(3):  # p = Rᵀ (X − t), as points.in_link_frames
                p[j, k] = (X[i, 0] * poses[j, 0, k] + X[i, 1] * poses[j, 1, k] + X[i, 2] * poses[j, 2, k]) - (
                    poses[j, 0, 3] * poses[j, 0, k] + poses[j, 1, 3] * poses[j, 1, k] + poses[j, 2, 3] * poses[j, 2, k])
                inside = inside and abs(p[j, k] - centre[j, k]) <= half[j, k]
            candidate[j] = inside
            if inside:
                if n_in == 0 or volume[j] < volume[smallest]:
                    smallest = j
                first, last, n_in = min(first, joint_of[j]), max(last, joint_of[j]), n_in + 1
        if n_in == 0:
            continue
        if first == last:
            link_of[i] = smallest
            continue
        best, second, arg = np.inf, np.inf, 0
        for j in range(L):
            if candidate[j]:
                d = _nearest_sample(p[j], samples, sample_axis[j], sample_bounds[j], sample_bounds[j + 1])
                if d < best:
                    best, second, arg = d, best, j
                elif d < second:
                    second = d
        if best < NEAREST_SURFACE_RATIO * second:
            link_of[i] = arg


@kernel
def _coordinates_and_weights(X, vis, inside, threshold, kept, link_of, ref_poses, excluded, link_balance, p_link,
                             weights, frame_counts, removed):
    """p_link (N, 3) of every assigned point at the reference poses; kept less the points without a link and
    on excluded links; weights (N, T) w_{i,t} = v_{i,t} · mean_{i∈j} v_{i,t} · n_j^(−α); frame_counts (2, T)
    the kept points seen, and those outside the image, per future frame."""
    N, F = vis.shape
    L = len(excluded)
    count, link_sum = np.zeros(L), np.zeros((L, F - 1))
    for i in range(N):
        p_link[i, :] = np.nan
        if kept[i] and link_of[i] == NO_LINK:
            removed[NO_LINK_FOUND] += 1
            kept[i] = False
        j = link_of[i]
        if not kept[i]:
            link_of[i] = NO_LINK
            continue
        for k in range(3):
            p_link[i, k] = ((X[i, 0] - ref_poses[j, 0, 3]) * ref_poses[j, 0, k] + (X[i, 1] - ref_poses[j, 1, 3])
                            * ref_poses[j, 1, k] + (X[i, 2] - ref_poses[j, 2, 3]) * ref_poses[j, 2, k])
        if excluded[j]:
            removed[EXCLUDED] += 1
            kept[i] = False
            continue
        count[j] += 1.0
        for t in range(F - 1):
            link_sum[j, t] += vis[i, t + 1]
    frame_counts[:] = 0
    for i in range(N):
        j = link_of[i]
        for t in range(F - 1):
            if kept[i]:
                frame_counts[0, t] += vis[i, t + 1] >= threshold
                frame_counts[1, t] += not inside[i, t + 1]
                weights[i, t] = vis[i, t + 1] * (link_sum[j, t] * (count[j] ** -link_balance / count[j]))
            else:
                weights[i, t] = 0.0


@kernel
def _layout(kept, link_of, p_link, weights, uv, joint_of_link, link_in_joint, K, weight_floor, x, uvT, w, order,
            bounds):
    """The kept points sorted by joint (stably, a counting sort over the K joints): x (M, 4) in their joint's
    frame, uvT (T, M, 2) targets, w (T, M) normalised weights, order (M,) their places among the kept points,
    bounds (K + 1,) each joint's run."""
    N, T = weights.shape
    bounds[:] = 0
    for i in range(N):
        if kept[i]:
            bounds[joint_of_link[link_of[i]] + 1] += 1
    for k in range(K):
        bounds[k + 1] += bounds[k]
    fill, rank, total = bounds[:K].copy(), 0, 0.0
    for i in range(N):
        if not kept[i]:
            continue
        j = link_of[i]
        m = fill[joint_of_link[j]]
        fill[joint_of_link[j]] += 1
        order[m] = rank
        rank += 1
        for r in range(4):
            x[m, r] = (link_in_joint[j, r, 0] * p_link[i, 0] + link_in_joint[j, r, 1] * p_link[i, 1]
                       + link_in_joint[j, r, 2] * p_link[i, 2] + link_in_joint[j, r, 3])
        for t in range(T):
            uvT[t, m, 0], uvT[t, m, 1] = uv[i, t + 1, 0], uv[i, t + 1, 1]
            w[t, m] = weights[i, t]
            total += weights[i, t]
    scale = 1.0 / max(total, weight_floor)
    for t in range(T):
        for m in range(len(order)):
            w[t, m] *= scale


class RobotConstants:
    """What the kernels read of a robot, gathered once: box centres and half sizes with the margin, volumes,
    joints, and every link's surface samples laid end to end, each link's sorted along its longest extent."""

    def __init__(self, robot: Robot):
        lower, upper = robot.link_boxes
        self.centre = (upper + lower) / 2
        self.half = (upper - lower) / 2 + BOX_MARGIN_M
        self.volume = np.prod(upper - lower, axis=1)
        self.joint_of = np.asarray(robot.link_joints, dtype=np.int64)
        self.link_in_joint = np.ascontiguousarray(robot.link_in_joint, dtype=float)
        sorted_samples, axes = [], []
        for link in robot.links:
            pts = np.asarray(link.surface_points, dtype=float).reshape(-1, 3)
            axis = int(np.argmax(np.ptp(pts, axis=0))) if len(pts) else 0
            sorted_samples.append(pts[np.argsort(pts[:, axis], kind="stable")])
            axes.append(axis)
        self.samples = np.ascontiguousarray(np.concatenate(sorted_samples))
        self.sample_axis = np.array(axes, dtype=np.int64)
        self.sample_bounds = np.cumsum([0] + [len(link.surface_points) for link in robot.links]).astype(np.int64)


_CONSTANTS: weakref.WeakKeyDictionary[Robot, RobotConstants] = weakref.WeakKeyDictionary()


def robot_constants(robot: Robot) -> RobotConstants:
    """The robot's :class:`RobotConstants`, gathered on first use and kept while the robot lives."""
    if robot not in _CONSTANTS:
        _CONSTANTS[robot] = RobotConstants(robot)
    return _CONSTANTS[robot]


def prepare_arrays(robot: Robot, camera: Camera, flow: Flow, X: np.ndarray, poses: np.ndarray,
                   ref_poses: np.ndarray, options: SolveOptions) -> dict:
    """:class:`~ecflow_opt.prepared.PreparedPoints`' arrays (vis, kept, link_of, p_link, weights, frame_counts,
    removed) for ``flow``'s points lifted to ``X`` (N, 3), assigned with the links at ``poses`` (L, 4, 4) and
    expressed in them at ``ref_poses`` (see the module docstring)."""
    c, pf = robot_constants(robot), options.point_filter
    N, F = flow.visible.shape
    vis, inside, kept = np.empty((N, F)), np.empty((N, F), dtype=np.bool_), np.empty(N, dtype=np.bool_)
    removed = np.zeros(5, dtype=np.int64)
    Tc = camera.T_world_camera
    X, uv, visible = (np.ascontiguousarray(a, dtype=float) for a in (X, flow.uv, flow.visible))  # one signature
    _filter(uv, visible, X, np.array([camera.width, camera.height], dtype=float), Tc[:3, 3], Tc[:3, 2],
            pf.visibility_threshold, pf.min_consistent_pairs, pf.min_motion_px**2,
            np.asarray(pf.depth_range, dtype=float), pf.enabled, vis, inside, kept, removed)
    link_of = np.empty(N, dtype=np.int64)
    _assign(X, kept, np.ascontiguousarray(poses), c.centre, c.half, c.volume, c.joint_of, c.samples,
            c.sample_axis, c.sample_bounds, link_of, np.empty((len(c.volume), 3)))
    excluded = np.zeros(len(c.volume), dtype=np.bool_)
    excluded[[robot.link_index(name) for name in options.exclude_links]] = True
    p_link, weights, counts = np.empty((N, 3)), np.empty((N, F - 1)), np.empty((2, F - 1), dtype=np.int64)
    _coordinates_and_weights(X, vis, inside, pf.visibility_threshold, kept, link_of, np.ascontiguousarray(ref_poses),
                             excluded, float(options.link_balance), p_link, weights, counts, removed)
    names = (["not_visible", "static", "invalid_depth"] if pf.enabled else ["invalid_depth"]) + ["no_link"]
    slots = ([NOT_VISIBLE, STATIC, INVALID_DEPTH] if pf.enabled else [INVALID_DEPTH]) + [NO_LINK_FOUND]
    if options.exclude_links:
        names, slots = [*names, "excluded_link"], [*slots, EXCLUDED]
    return {"vis": vis, "kept": kept, "link_of": link_of, "p_link": p_link, "weights": weights, "frame_counts": counts,
            "removed": {n: int(removed[s]) for n, s in zip(names, slots, strict=True)}}


def horizon_points(prep: PreparedPoints) -> HorizonPoints:
    """:func:`ecflow_opt.horizon_problem.horizon_points` in one kernel."""
    robot, c = prep.robot, robot_constants(prep.robot)
    M, T, K = int(prep.kept.sum()), prep.T, robot.model.njoints
    x, uv, w = np.empty((M, 4)), np.empty((T, M, 2)), np.empty((T, M))
    order, bounds = np.empty(M, dtype=np.int64), np.empty(K + 1, dtype=np.int64)
    _layout(prep.kept, prep.link_of, prep.p_link, prep.weights, np.ascontiguousarray(prep.flow.uv, dtype=float),
            c.joint_of, c.link_in_joint, K, WEIGHT_FLOOR, x, uv, w, order, bounds)
    segments = [(k, int(bounds[k]), int(bounds[k + 1])) for k in range(K) if bounds[k + 1] > bounds[k]]
    return HorizonPoints(x=x, uv=uv, w=w, segments=segments, P=prep.camera.projection_matrix, order=order)


def warm() -> None:
    """Run the kernels once on a small problem: compiles them, or loads them from numba's cache."""
    from .robot_loading import load_robot
    from .synthetic import synthetic_scene

    robot = load_robot("franka")
    scene = synthetic_scene("franka", horizon=2, n_points=8, seed=0)
    poses = np.repeat(np.eye(4)[None], len(robot.links), axis=0)
    arrays = prepare_arrays(robot, scene.flow.camera, scene.flow, scene.flow.points_3d, poses, poses, SolveOptions())
    horizon_points(PreparedPoints(robot, scene.flow.camera, scene.flow, q0=scene.flow.q0, options=SolveOptions(),
                                  **arrays))
