"""Assembling a :class:`~ecflow_opt.robot.Robot` from a full pinocchio model and per-frame meshes.

The gripper joints are locked at their reference opening (``pin.buildReducedModel``), each frame that
carries geometry becomes a :class:`~ecflow_opt.robot.Link` with its bounding box and seeded surface samples,
and the velocity, acceleration and jerk limits come from the robot's config.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import RobotModelError
from .robot import Gripper, Link, Robot, Shape, box_mesh

SURFACE_SAMPLES_PER_LINK = 400
# defaults where a config gives no acceleration or jerk limits: ecflow_opt choices, not vendor figures
DEFAULT_ACCELERATION_PER_VELOCITY = 5.0  # rad/s² per rad/s
DEFAULT_JERK_PER_ACCELERATION = 50.0  # rad/s³ per rad/s²


def robot_from_urdf(path: str | Path, config: dict, package_dirs: list[str] | None = None) -> Robot:
    """Build a :class:`Robot` from a URDF and a config dict (``eef_frame``, ``gripper``, ``limits``)."""
    path = Path(path)
    try:
        full = pin.buildModelFromUrdf(str(path))
        geom = pin.buildGeomFromUrdf(full, str(path), pin.COLLISION, package_dirs=package_dirs or [])
    except (ValueError, RuntimeError) as exc:
        raise RobotModelError(f"{path}: cannot build the model: {exc}") from exc
    if full.nq == 0:
        raise RobotModelError(f"{path}: the URDF has no movable joints")
    shapes: dict[str, list[Shape]] = {}
    for go in geom.geometryObjects:
        g = go.geometry
        if hasattr(g, "tri_indices"):  # triangle mesh
            verts = np.asarray(g.vertices(), dtype=float)
            faces = np.array([[g.tri_indices(i)[k] for k in range(3)] for i in range(g.num_tris)], dtype=int)
        else:  # primitive: its local bounding box (exact for boxes)
            g.computeLocalAABB()
            lo, hi = np.asarray(g.aabb_local.min_), np.asarray(g.aabb_local.max_)
            if not np.all(np.isfinite(lo)) or np.any(lo > hi):
                continue
            verts, faces = box_mesh(lo, hi)
        shapes.setdefault(full.frames[go.parentFrame].name, []).append((go.placement, verts, faces))
    return build_robot(config.get("name", path.stem), full, shapes, config, str(path))


def sample_surface(verts: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniform by area on a triangle mesh, (n, 3)."""
    tri = verts[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if area.sum() <= 0:
        return verts[rng.integers(0, len(verts), n)]
    idx = rng.choice(len(tri), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s1 = np.sqrt(r1)
    a, b, c = tri[idx, 0], tri[idx, 1], tri[idx, 2]
    return (1 - s1)[:, None] * a + (s1 * (1 - r2))[:, None] * b + (s1 * r2)[:, None] * c


def build_robot(
    name: str,
    full: pin.Model,
    geometry: dict[str, list[Shape]],
    config: dict,
    where: str,
) -> Robot:
    """Assemble a :class:`Robot` from a full pinocchio model and per-frame geometry meshes.

    Args:
        name: robot name.
        full: pinocchio model including gripper joints.
        geometry: per frame name, the meshes (:data:`Shape`) whose bounding box defines the link box and
            on which surface points are sampled (seeded, so a robot loads identically every time).
        config: ``eef_frame``, ``gripper: {joints, reference}``, ``limits: {velocity, acceleration, jerk,
            source}``; missing limits fall back to the model's velocity limits (see ``limits_source``).
        where: description of the source, for error messages.
    """
    arm, gripper = _lock_gripper(full, config.get("gripper") or {}, where)
    lower, upper = _position_limits(arm)
    vel, acc, jerk, source = _motion_limits(arm, config.get("limits") or {})
    try:
        return Robot(
            name=name,
            model=arm,
            joint_names=tuple(arm.names[j] for j in range(1, arm.njoints)),
            lower=lower,
            upper=upper,
            velocity_limit=vel,
            acceleration_limit=acc,
            jerk_limit=jerk,
            limits_source=source,
            eef_frame=config.get("eef_frame") or _deepest_body_frame(arm),
            links=_links(full, arm, geometry, where),
            gripper=gripper,
            full_model=full,
        )
    except RobotModelError as exc:
        raise RobotModelError(f"{where}: {exc}") from exc


def _lock_gripper(full: pin.Model, grip_cfg: dict, where: str) -> tuple[pin.Model, Gripper | None]:
    """The arm model with the gripper joints locked at their reference opening, and the gripper."""
    grip_names = tuple(grip_cfg.get("joints", ()))
    missing = [j for j in grip_names if not full.existJointName(j)]
    if missing:
        raise RobotModelError(f"{where}: gripper joints {missing} not in the model")
    grip_ids = [full.getJointId(j) for j in grip_names]
    arm, gripper = full, None
    if grip_ids:
        q_full = pin.neutral(full)
        lo = np.array([full.lowerPositionLimit[full.joints[j].idx_q] for j in grip_ids])
        hi = np.array([full.upperPositionLimit[full.joints[j].idx_q] for j in grip_ids])
        ref = np.asarray(grip_cfg.get("reference", hi), dtype=float)
        for j, r in zip(grip_ids, ref, strict=True):
            q_full[full.joints[j].idx_q] = r
        gripper = Gripper(grip_names, lo, hi, ref)
        arm = pin.buildReducedModel(full, grip_ids, q_full)
    if arm.nv == 0:
        raise RobotModelError(f"{where}: no arm joints left after removing the gripper")
    return arm, gripper


def _links(full: pin.Model, arm: pin.Model, geometry: dict[str, list[Shape]], where: str) -> tuple[Link, ...]:
    """One :class:`Link` per frame of the arm model that carries geometry, in frame order."""
    links = []
    rng = np.random.default_rng(0)
    for fname, items in geometry.items():
        if not full.existFrame(fname) or not arm.existFrame(fname):
            continue
        to_link = full.frames[full.getFrameId(fname)].placement.inverse()
        meshes = [(_transform_points(to_link * M, v), f) for M, v, f in items]
        pts = np.vstack([v for v, _ in meshes])
        offsets = np.cumsum([0] + [len(v) for v, _ in meshes[:-1]])
        faces = np.vstack([f + o for (_, f), o in zip(meshes, offsets, strict=True)])
        surface = sample_surface(pts, faces, SURFACE_SAMPLES_PER_LINK, rng)
        links.append(Link(fname, arm.getFrameId(fname), pts.min(axis=0), pts.max(axis=0), surface, pts, faces))
    if not links:
        raise RobotModelError(f"{where}: no link carries geometry; bounding boxes cannot be computed")
    return tuple(sorted(links, key=lambda link: link.frame_id))


def _motion_limits(arm: pin.Model, lim: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Velocity, acceleration and jerk limits from the config (the model's velocity limits where it has
    none), and where they come from."""
    vel = np.asarray(lim.get("velocity", arm.velocityLimit[: arm.nv]), dtype=float)
    acc, jerk, source = lim.get("acceleration"), lim.get("jerk"), lim.get("source", "")
    if acc is None or jerk is None:
        source = (source + "; " if source else "") + (
            f"acceleration = {DEFAULT_ACCELERATION_PER_VELOCITY:g} x velocity and jerk = "
            f"{DEFAULT_JERK_PER_ACCELERATION:g} x acceleration per second are ecflow_opt defaults, not vendor figures"
        )
    acc = np.asarray(acc if acc is not None else DEFAULT_ACCELERATION_PER_VELOCITY * vel, dtype=float)
    jerk = np.asarray(jerk if jerk is not None else DEFAULT_JERK_PER_ACCELERATION * acc, dtype=float)
    return vel, acc, jerk, source


def _transform_points(M: pin.SE3, pts: np.ndarray) -> np.ndarray:
    return pts @ M.rotation.T + M.translation


def _position_limits(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    lower, upper = np.full(model.nv, -np.inf), np.full(model.nv, np.inf)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == jm.nv:  # bounded joint: pinocchio limits are in configuration coordinates
            lower[jm.idx_v] = model.lowerPositionLimit[jm.idx_q]
            upper[jm.idx_v] = model.upperPositionLimit[jm.idx_q]
    return lower, upper


def _deepest_body_frame(model: pin.Model) -> str:
    bodies = [f for f in model.frames if f.type == pin.FrameType.BODY]
    return max(bodies, key=lambda f: (f.parentJoint, bodies.index(f))).name
