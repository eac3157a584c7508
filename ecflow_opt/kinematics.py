"""Forward kinematics: numeric (pinocchio) and symbolic (CasADi, transcribed from the pinocchio Model).

``pinocchio.casadi`` is not in the PyPI wheels, so the symbolic FK is transcribed here from the model's
joint placements ``M_i`` (relative to the parent joint), joint types and axes. For joint i with parent
λ(i):  oM_i(q) = oM_λ(i)(q) · M_i · X_i(q_i),  with X_i a rotation by q_i about the unit axis a
(Rodrigues: R = I + sin q K + (1 − cos q) K², K = [a]×) for revolute and continuous joints, or a
translation q_i a for prismatic joints. A frame f on joint j has oM_f = oM_j · M_f (fixed joints of a
URDF are frames). Continuous joints use one angle in ``q``; pinocchio's (cos, sin) pair is built from it.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

import casadi as ca
import numpy as np
import pinocchio as pin

from .errors import InvalidInputError, RobotModelError
from .robot import Robot
from .validate import as_array

_SCRATCH = threading.local()  # per thread: id(model) -> (model, its pinocchio Data)
SCRATCH_MODELS = 16  # a thread keeps the Data of this many models at most
_AXIS = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


def _subspace_axis(joint) -> np.ndarray:
    """The joint's motion subspace S (6,) = (linear, angular), read off pinocchio (the axis of an
    unbounded unaligned joint is not exposed in Python)."""
    data = joint.createData()
    joint.calc(data, np.array([1.0, 0.0]) if joint.nq == 2 else np.zeros(1))  # (cos, sin) or q at zero
    return np.asarray(data.S, dtype=float).reshape(6)


def joint_kind(joint) -> tuple[str, np.ndarray]:
    """('revolute' | 'continuous' | 'prismatic', unit axis) of a pinocchio joint model."""
    name = joint.shortname()
    if name in ("JointModelRX", "JointModelRY", "JointModelRZ"):
        return "revolute", _AXIS[name[-1]]
    if name in ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ"):
        return "continuous", _AXIS[name[-1]]
    if name in ("JointModelPX", "JointModelPY", "JointModelPZ"):
        return "prismatic", _AXIS[name[-1]]
    if name in ("JointModelRevoluteUnaligned", "JointModelRevoluteUnboundedUnaligned"):
        return ("revolute" if name == "JointModelRevoluteUnaligned" else "continuous"), _subspace_axis(joint)[3:]
    if name == "JointModelPrismaticUnaligned":
        return "prismatic", _subspace_axis(joint)[:3]
    raise RobotModelError(f"joint type {name} is not supported (revolute, continuous, prismatic, fixed only)")


def scratch_data(model: pin.Model) -> pin.Data:
    """A pinocchio ``Data`` for ``model`` reused by this thread's calls (creating one costs about 20 µs, as
    much as one configuration's FK); every function here overwrites what it reads before reading it."""
    cache = _SCRATCH.__dict__.setdefault("data", {})
    held = cache.get(id(model))
    if held is None:
        if len(cache) >= SCRATCH_MODELS:
            cache.clear()
        held = cache[id(model)] = (model, model.createData())  # holding the model keeps its id from reuse
    return held[1]


def pinocchio_configuration(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Map ``q`` (one coordinate per DoF) to pinocchio's configuration vector (cos/sin for continuous)."""
    model = robot.model
    if model.nq == model.nv:
        return np.asarray(q, dtype=float)
    out = np.zeros(model.nq)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == 2:
            out[jm.idx_q], out[jm.idx_q + 1] = np.cos(q[jm.idx_v]), np.sin(q[jm.idx_v])
        else:
            out[jm.idx_q] = q[jm.idx_v]
    return out


def frame_poses(robot: Robot, q: object, frames: Sequence[str] | None = None) -> np.ndarray:
    """Numeric world poses of frames (default: every link in ``robot.links``) via pinocchio.

    Args:
        robot: the robot.
        q: arm configuration (n,), or a batch of them (T, n).
        frames: frame names; default the robot's links.

    Returns:
        (F, 4, 4) homogeneous transforms, world from frame; (T, F, 4, 4) for a batch.
    """
    qv = np.asarray(q, dtype=float)
    batch = qv.reshape(-1, robot.n_dof)
    ids = [link.frame_id for link in robot.links] if frames is None else [robot.frame_id(f) for f in frames]
    data = scratch_data(robot.model)
    out = np.empty((len(batch), len(ids), 4, 4))
    for t, qt in enumerate(batch):
        pin.forwardKinematics(robot.model, data, pinocchio_configuration(robot, qt))
        for f, i in enumerate(ids):
            out[t, f] = pin.updateFramePlacement(robot.model, data, i).homogeneous
    return out[0] if qv.ndim == 1 else out


def point_jacobians(robot: Robot, q: object, link_of: np.ndarray, p_link: np.ndarray) -> np.ndarray:
    """Jacobians (N, 3, n) of link-attached points' world positions, ∂X_i/∂q, at a configuration ``q`` (n,).

    With frame j's world-aligned Jacobian [v_j; ω_j] (pinocchio, LOCAL_WORLD_ALIGNED), a point X_i rigidly on
    link j moves as Ẋ_i = v_j + ω_j × (X_i − o_j), so ∂X_i/∂q = J_v − [X_i − o_j]× J_ω.
    """
    q = as_array(q, "q", (robot.n_dof,))
    link_of, p_link = np.asarray(link_of, dtype=int), as_array(p_link, "p_link", (len(link_of), 3))
    model, data = robot.model, scratch_data(robot.model)
    pin.computeJointJacobians(model, data, pinocchio_configuration(robot, q))
    pin.updateFramePlacements(model, data)
    out = np.empty((len(link_of), 3, model.nv))
    for j in np.unique(link_of):
        sel = link_of == j
        fid = robot.links[j].frame_id
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        pose = data.oMf[fid]
        r = p_link[sel] @ pose.rotation.T  # X_i − o_j
        out[sel] = J[None, :3, :] - np.cross(r[:, :, None], J[None, 3:, :], axis=1)  # r × each column of J_ω
    return out


def full_configuration(robot: Robot, q: np.ndarray, g: np.ndarray | None = None) -> np.ndarray:
    """Configuration vector of ``robot.full_model`` for arm joints ``q`` and gripper joints ``g`` (default
    the reference opening)."""
    fm = robot.full_model
    arm = pinocchio_configuration(robot, q)
    out = pin.neutral(fm)
    for name in robot.joint_names:
        dst, src = fm.getJointId(name), robot.model.getJointId(name)
        out[fm.idx_qs[dst] : fm.idx_qs[dst] + fm.nqs[dst]] = \
            arm[robot.model.idx_qs[src] : robot.model.idx_qs[src] + robot.model.nqs[src]]
    if robot.gripper is not None:
        g = robot.gripper.reference if g is None else np.asarray(g, dtype=float)
        if g.shape != (len(robot.gripper.joints),):
            raise InvalidInputError(f"gripper must have shape [{len(robot.gripper.joints)}], got {list(g.shape)}")
        for name, value in zip(robot.gripper.joints, g, strict=True):
            out[fm.idx_qs[fm.getJointId(name)]] = value
    return out


def link_poses(robot: Robot, q: object, g: object | None = None) -> np.ndarray:
    """World poses of ``robot.links`` with the gripper joints at ``g`` (default the reference opening), where
    :func:`frame_poses` holds the fingers at the reference: (L, 4, 4)."""
    q = as_array(q, "q", (robot.n_dof,))
    fm = robot.full_model if robot.full_model is not None else robot.model
    data = scratch_data(fm)
    qf = full_configuration(robot, q, g) if robot.full_model is not None else pinocchio_configuration(robot, q)
    pin.framesForwardKinematics(fm, data, qf)
    return np.stack([data.oMf[fm.getFrameId(link.name)].homogeneous for link in robot.links])


def eef_pose(robot: Robot, q: object) -> np.ndarray:
    """World pose of the end-effector frame: (4, 4) for a configuration (n,), (T, 4, 4) for a batch (T, n)."""
    return frame_poses(robot, q, [robot.eef_frame])[..., 0, :, :]


def _rotation(axis: np.ndarray, angle):
    """Rodrigues' rotation about a constant unit axis by a symbolic angle (3x3 CasADi expression)."""
    K = ca.DM([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    K2 = ca.DM(np.outer(axis, axis) - np.eye(3))  # K² for a unit axis
    return ca.DM.eye(3) + ca.sin(angle) * K + (1.0 - ca.cos(angle)) * K2


def symbolic_joint_poses(robot: Robot, q, joints: Sequence[int] | None = None) -> list[tuple[object, object]]:
    """Symbolic world poses (R 3x3, p 3x1) of pinocchio joints (default all, 0 = universe) for a CasADi
    configuration ``q`` (n x 1); works with ``casadi.SX`` and ``casadi.MX``."""
    model = robot.model
    wanted = list(range(model.njoints)) if joints is None else list(joints)
    needed: set[int] = set()
    for j in wanted:
        while j > 0 and j not in needed:
            needed.add(j)
            j = model.parents[j]
    poses: dict[int, tuple[object, object]] = {0: (ca.DM.eye(3), ca.DM.zeros(3, 1))}
    for j in sorted(needed):  # pinocchio orders joints so that parents come first
        R_par, p_par = poses[model.parents[j]]
        M = model.jointPlacements[j]
        R = R_par @ ca.DM(M.rotation)
        p = p_par + R_par @ ca.DM(M.translation)
        kind, axis = joint_kind(model.joints[j])
        qj = q[model.joints[j].idx_v]
        if kind == "prismatic":
            p = p + R @ ca.DM(axis) * qj
        else:
            R = R @ _rotation(axis, qj)
        poses[j] = (R, p)
    return [poses[j] for j in wanted]


def symbolic_frame_poses(robot: Robot, q, frame_ids: Sequence[int]) -> list[tuple[object, object]]:
    """Symbolic world poses (R 3x3, p 3x1) of pinocchio frames for a CasADi configuration ``q`` (n x 1).

    Works with ``casadi.SX`` and ``casadi.MX``. Joints are evaluated once each and shared by frames.
    """
    model = robot.model
    parents = sorted({model.frames[fid].parentJoint for fid in frame_ids})
    joint_pose = dict(zip(parents, symbolic_joint_poses(robot, q, parents), strict=True))
    out = []
    for fid in frame_ids:
        f = model.frames[fid]
        R_j, p_j = joint_pose[f.parentJoint]
        out.append((R_j @ ca.DM(f.placement.rotation), p_j + R_j @ ca.DM(f.placement.translation)))
    return out


def casadi_fk(robot: Robot, frames: Sequence[str] | None = None) -> ca.Function:
    """CasADi function ``q -> (T_1, ..., T_F)``: world poses (4x4) of frames, default every link.

    Outputs are named after the frames. Built with SX symbols; call it with numbers, SX or MX.
    """
    names = list(robot.link_names if frames is None else frames)
    ids = [robot.frame_id(f) for f in names]
    q = ca.SX.sym("q", robot.n_dof)
    outs = []
    for R, p in symbolic_frame_poses(robot, q, ids):
        outs.append(ca.vertcat(ca.horzcat(R, p), ca.DM([[0.0, 0.0, 0.0, 1.0]])))
    return ca.Function("fk", [q], outs, ["q"], [n.replace("/", "_") for n in names])
