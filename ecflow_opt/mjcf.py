"""Robot models from MJCF descriptions, compiled by MuJoCo, so that kinematics equal the simulator's exactly.

pinocchio's MJCF parser returns an empty model for Meta-World's Sawyer XML (includes and defaults), so we
read the compiled ``mujoco.MjModel`` instead: each body of the robot's subtree becomes a body frame, each
hinge/slide joint a revolute/prismatic pinocchio joint about its axis through its anchor ``jnt_pos``.
A MuJoCo body with joints k = 1..K moves as  X_parent · X_body · Π_k [T(p_k) · J_k(q_k) · T(−p_k)].
Bodies keep their mass and inertia, joints their armature and damping, so the dynamics are the simulator's too
(:mod:`ecflow_opt.dynamics`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import MissingDependencyError, RobotModelError
from .optional import require_mujoco
from .robot import Robot, Shape, box_mesh
from .robot_builder import build_robot

_AXES = {(1.0, 0.0, 0.0): "X", (0.0, 1.0, 0.0): "Y", (0.0, 0.0, 1.0): "Z"}
RENDERED_GROUPS = (0, 1, 2)  # the geom groups MuJoCo renders by default


def _se3(quat_wxyz: np.ndarray, pos: np.ndarray) -> pin.SE3:
    w, x, y, z = quat_wxyz / np.linalg.norm(quat_wxyz)
    return pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), np.asarray(pos, dtype=float))


def _joint_model(kind: str, axis: np.ndarray):
    key = tuple(float(a) for a in np.round(axis, 12))
    if key in _AXES:
        return getattr(pin, f"JointModel{'R' if kind == 'hinge' else 'P'}{_AXES[key]}")()
    axis = axis / np.linalg.norm(axis)
    return pin.JointModelRevoluteUnaligned(axis) if kind == "hinge" else pin.JointModelPrismaticUnaligned(axis)


def primitive_mesh(geom_type: int, size: np.ndarray, segments: int = 24):
    """A triangle mesh of a MuJoCo primitive in its geom frame: (vertices (k, 3), faces (m, 3)), or
    ``(None, None)`` for types without a closed surface (plane, height field).

    Sizes follow MJCF: box half-extents; sphere radius; capsule and cylinder radius and half-length
    along z; ellipsoid semi-axes. Curved surfaces are a latitude-longitude grid of ``segments`` sectors.
    """
    mujoco = require_mujoco()
    T = mujoco.mjtGeom
    if geom_type == T.mjGEOM_BOX:
        return box_mesh(-size[:3], size[:3])
    if geom_type not in (T.mjGEOM_SPHERE, T.mjGEOM_CAPSULE, T.mjGEOM_CYLINDER, T.mjGEOM_ELLIPSOID):
        return None, None
    r, half = size[0], size[1]
    if geom_type == T.mjGEOM_CYLINDER:  # rings at both ends, closed by the poles
        rings = [(-half, 0.0), (-half, r), (half, r), (half, 0.0)]
    else:  # sphere-like rings; a capsule's hemispheres are shifted by ±half
        lat = np.linspace(-np.pi / 2, np.pi / 2, segments // 2 + 1)
        shift = half if geom_type == T.mjGEOM_CAPSULE else 0.0
        rings = [(np.sin(a) * r + np.sign(a) * shift, np.cos(a) * r) for a in lat]
        if geom_type == T.mjGEOM_CAPSULE:
            k = len(lat) // 2  # duplicate the equator into the cylinder's two ends
            rings = rings[:k] + [(-half, r), (half, r)] + rings[k + 1:]
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    verts = np.array([[rho * np.cos(p), rho * np.sin(p), z] for z, rho in rings for p in phi])
    if geom_type == T.mjGEOM_ELLIPSOID:
        verts = verts / r * size[:3]
    n, faces = segments, []
    for i in range(len(rings) - 1):
        for j in range(n):
            a, b = i * n + j, i * n + (j + 1) % n
            faces += [(a, b, b + n), (a, b + n, a + n)]
    return verts, np.array(faces, dtype=int)


def pinocchio_from_mujoco(mj_model, root_body: str, rendered_groups: tuple[int, ...] = RENDERED_GROUPS):
    """Transcribe the kinematic subtree rooted at ``root_body`` of a compiled MuJoCo model.

    Returns:
        (model, geometry): the pinocchio model (one body frame per MuJoCo body, named alike) and, per body
        name, each geom of ``rendered_groups`` as a mesh (:data:`ecflow_opt.robot.Shape`).
    """
    mujoco = require_mujoco()
    try:
        root = mj_model.body(root_body).id
    except KeyError:
        raise RobotModelError(f"MJCF model has no body {root_body!r}") from None
    # pose of the root in the world: product of fixed body placements (no joint may lie above the root)
    chain, b = [], root
    while b != 0:
        if mj_model.body_jntnum[b] and b != root:
            raise RobotModelError(f"body {mj_model.body(b).name!r} above the root {root_body!r} has joints")
        chain.append(b)
        b = mj_model.body_parentid[b]
    M_root = pin.SE3.Identity()
    for b in reversed(chain[1:]):
        M_root = M_root * _se3(mj_model.body_quat[b], mj_model.body_pos[b])

    model = pin.Model()
    model.name = root_body
    # body -> (parent joint, body placement relative to that joint, body frame id)
    where: dict[int, tuple[int, pin.SE3, int]] = {}
    geometry: dict[str, list[Shape]] = {}
    for b in range(root, mj_model.nbody):
        parent = mj_model.body_parentid[b]
        if b != root and parent not in where:
            continue  # not in the subtree
        joint, M, prev_frame = (0, M_root, 0) if b == root else where[parent]
        M = M * _se3(mj_model.body_quat[b], mj_model.body_pos[b])
        for j in range(mj_model.body_jntadr[b], mj_model.body_jntadr[b] + mj_model.body_jntnum[b]):
            jtype = mj_model.jnt_type[j]
            if jtype not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                raise RobotModelError(
                    f"joint {mj_model.joint(j).name!r}: only hinge and slide joints are supported"
                )
            if abs(mj_model.qpos0[mj_model.jnt_qposadr[j]]) > 0.0:
                raise RobotModelError(f"joint {mj_model.joint(j).name!r}: a non-zero 'ref' is not supported")
            kind = "hinge" if jtype == mujoco.mjtJoint.mjJNT_HINGE else "slide"
            anchor = pin.SE3(np.eye(3), mj_model.jnt_pos[j].astype(float))
            lo, hi = mj_model.jnt_range[j] if mj_model.jnt_limited[j] else (-np.inf, np.inf)
            big = np.array([1e10])
            joint = model.addJoint(
                joint, _joint_model(kind, mj_model.jnt_axis[j].astype(float)), M * anchor,
                mj_model.joint(j).name, big, big, np.array([lo]), np.array([hi]),
            )
            prev_frame = model.addJointFrame(joint, prev_frame)
            dof = mj_model.jnt_dofadr[j]
            model.armature[model.joints[joint].idx_v] = mj_model.dof_armature[dof]  # rotor inertia, kg·m²
            model.damping[model.joints[joint].idx_v] = mj_model.dof_damping[dof]  # viscous, N·m·s/rad
            M = anchor.inverse()
        R = _se3(mj_model.body_iquat[b], np.zeros(3)).rotation  # principal axes of inertia in the body frame
        inertia = pin.Inertia(
            float(mj_model.body_mass[b]),
            mj_model.body_ipos[b].astype(float),
            R @ np.diag(mj_model.body_inertia[b]).astype(float) @ R.T,
        )
        model.appendBodyToJoint(joint, inertia, M)
        frame = model.addBodyFrame(mj_model.body(b).name, joint, M, prev_frame)
        where[b] = (joint, M, frame)
        shapes = _body_shapes(mj_model, b, M, rendered_groups)
        if shapes:
            geometry.setdefault(mj_model.body(b).name, []).extend(shapes)
    return model, geometry


def _body_shapes(mj_model, b: int, M: pin.SE3, groups: tuple[int, ...]) -> list[Shape]:
    """The rendered geoms (visible, in ``groups``) of body ``b`` as meshes placed relative to its joint (``M``:
    the body's placement)."""
    mujoco = require_mujoco()
    shapes = []
    for g in range(mj_model.body_geomadr[b], mj_model.body_geomadr[b] + mj_model.body_geomnum[b]):
        if mj_model.geom_rgba[g, 3] <= 0.0 or mj_model.geom_group[g] not in groups:
            continue  # not rendered
        if mj_model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = mj_model.geom_dataid[g]
            v0, nv = mj_model.mesh_vertadr[mesh], mj_model.mesh_vertnum[mesh]
            f0, nf = mj_model.mesh_faceadr[mesh], mj_model.mesh_facenum[mesh]
            verts = mj_model.mesh_vert[v0 : v0 + nv].astype(float)
            faces = mj_model.mesh_face[f0 : f0 + nf].astype(int)
        else:
            verts, faces = primitive_mesh(int(mj_model.geom_type[g]), mj_model.geom_size[g].astype(float))
            if verts is None:  # a plane or height field: its bounding box in the geom frame
                center, half = mj_model.geom_aabb[g, :3], mj_model.geom_aabb[g, 3:]
                verts, faces = box_mesh(center - half, center + half)
        shapes.append((M * _se3(mj_model.geom_quat[g], mj_model.geom_pos[g]), verts, faces))
    return shapes


def robot_from_mujoco(mj_model, config: dict, where: str = "MJCF model") -> Robot:
    """Build a :class:`Robot` from a compiled MuJoCo model and a robot config (``source.mjcf.root_body`` and
    optionally ``rendered_groups``, ``eef_frame``, ``gripper``, ``limits``)."""
    src = config.get("source", {}).get("mjcf", {})
    root = src.get("root_body") or config.get("root_body")
    if not root:
        raise RobotModelError(f"{where}: the config must name the robot's root body (source.mjcf.root_body)")
    model, geometry = pinocchio_from_mujoco(mj_model, root, tuple(src.get("rendered_groups", RENDERED_GROUPS)))
    return build_robot(config.get("name", root), model, geometry, config, where)


def mjcf_robot(config: dict) -> Robot:
    """Load the robot a config's ``source.mjcf`` names (``package`` + ``path``, or an absolute ``path``)."""
    mujoco = require_mujoco()
    src = config["source"]["mjcf"]
    path = Path(src["path"])
    if "package" in src:
        try:
            pkg = __import__(src["package"])
        except ImportError as exc:
            raise MissingDependencyError(src["package"], "sim") from exc
        path = Path(os.path.dirname(pkg.__file__)) / path
    if not path.is_file():
        raise RobotModelError(f"MJCF file {path} not found")
    try:
        mj_model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise RobotModelError(f"{path}: MuJoCo could not compile it: {exc}") from exc
    return robot_from_mujoco(mj_model, config, str(path))
