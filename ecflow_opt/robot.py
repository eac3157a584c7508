"""The robot model: the arm's pinocchio model, its limits, links with bounding boxes, and its gripper.

:func:`ecflow_opt.load_robot` loads one (:mod:`ecflow_opt.robot_loading`); :mod:`ecflow_opt.robot_builder`
assembles one from a pinocchio model and meshes (a URDF's, or an MJCF's through :mod:`ecflow_opt.mjcf`).

The arm model holds arm joints only: gripper joints are locked at a reference opening, so finger links
remain links (with fixed placements on the hand) while the configuration ``q`` has one coordinate per
arm degree of freedom (an angle in rad for revolute and continuous joints, metres for prismatic ones).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pinocchio as pin
from scipy.spatial import cKDTree

from .errors import InvalidInputError, JointLimitError, RobotModelError
from .validate import as_array

SURFACE_TREE_SPACING_M = 100.0  # links' samples this far apart in Robot.surface_tree (links are under 2 m)


def _read_only(a: np.ndarray) -> np.ndarray:
    """``a``, marked read-only: a robot's cached arrays are shared by every caller."""
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Link:
    """A robot link: its frame, the axis-aligned bounding box of its geometry, and surface samples,
    all in the link's own frame.

    Attributes:
        name: the link's frame name in :attr:`Robot.model`.
        frame_id: pinocchio frame index in :attr:`Robot.model`.
        lower: box corner with the smallest coordinates, (3,), metres, link frame.
        upper: box corner with the largest coordinates, (3,), metres, link frame.
        surface_points: points sampled uniformly (by area) on the link's geometry, (k, 3), metres.
        vertices, faces: the link's geometry as one triangle mesh, (v, 3) metres and (f, 3) vertex indices.
    """

    name: str
    frame_id: int
    lower: np.ndarray
    upper: np.ndarray
    surface_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=int))

    def corners(self) -> np.ndarray:
        """The 8 box corners in the link frame, (8, 3)."""
        idx = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)])
        return np.where(idx == 0, self.lower, self.upper)


@dataclass(frozen=True, eq=False)
class Gripper:
    """The gripper joints, kept out of the arm configuration.

    Attributes:
        joints: gripper joint names in the full model.
        lower, upper: their position limits (m or rad).
        reference: the opening at which the finger links are fixed in the arm model.
    """

    joints: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    reference: np.ndarray


@dataclass(frozen=True, eq=False)
class Robot:
    """A robot arm: kinematics, limits, links and gripper.

    Attributes:
        name: robot name.
        model: pinocchio model of the arm (gripper joints locked at ``gripper.reference``).
        joint_names: arm joint names, in configuration order.
        lower, upper: position limits, (n,), rad or m (``±inf`` for continuous joints).
        velocity_limit: (n,), rad/s. acceleration_limit: (n,), rad/s². jerk_limit: (n,), rad/s³.
        limits_source: where the velocity/acceleration/jerk figures come from.
        eef_frame: name of the end-effector frame in ``model``.
        links: the links that carry geometry, each with a link-frame bounding box.
        gripper: the gripper joints, or ``None``.
        full_model: the pinocchio model including gripper joints.
    """

    name: str
    model: pin.Model
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    acceleration_limit: np.ndarray
    jerk_limit: np.ndarray
    limits_source: str
    eef_frame: str
    links: tuple[Link, ...]
    gripper: Gripper | None = None
    full_model: pin.Model | None = None
    _frame_ids: dict[str, int] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        n = self.model.nv
        for attr in ("lower", "upper", "velocity_limit", "acceleration_limit", "jerk_limit"):
            val = np.asarray(getattr(self, attr), dtype=float)
            if val.shape != (n,):
                raise RobotModelError(f"robot {self.name!r}: {attr} must have {n} entries, got {val.shape}")
            object.__setattr__(self, attr, val)
        for attr in ("velocity_limit", "acceleration_limit", "jerk_limit"):
            val = getattr(self, attr)
            if not np.all(np.isfinite(val) & (val > 0)):
                raise RobotModelError(f"robot {self.name!r}: {attr} must be finite and positive, got {val}")
        if np.any(self.lower >= self.upper):
            raise RobotModelError(f"robot {self.name!r}: lower limits must be below upper limits")
        self._frame_ids.update({f.name: i for i, f in enumerate(self.model.frames)})
        if self.eef_frame not in self._frame_ids:
            raise RobotModelError(
                f"robot {self.name!r}: end-effector frame {self.eef_frame!r} not in the model"
            )

    @property
    def n_dof(self) -> int:
        """Number of arm degrees of freedom."""
        return int(self.model.nv)

    @property
    def link_names(self) -> tuple[str, ...]:
        return tuple(link.name for link in self.links)

    @cached_property
    def link_joints(self) -> np.ndarray:
        """The pinocchio joint (0 = fixed base) each of :attr:`links` moves with, (L,) int (read-only)."""
        return _read_only(np.array([self.model.frames[link.frame_id].parentJoint for link in self.links]))

    @cached_property
    def link_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """Every link's box corners (lower, upper), each (L, 3), link frames (read-only)."""
        return (_read_only(np.stack([link.lower for link in self.links])),
                _read_only(np.stack([link.upper for link in self.links])))

    @cached_property
    def surface_tree(self) -> tuple[cKDTree, np.ndarray]:
        """One k-d tree over every link's surface samples, link j's in its own frame shifted by offsets[j]
        (L, 3), ``SURFACE_TREE_SPACING_M`` apart: the nearest sample to p + offsets[j] is link j's nearest
        to p, so one query serves points of many links."""
        extent = max((float(np.abs(link.surface_points).max(initial=0.0)) for link in self.links), default=0.0)
        if extent >= SURFACE_TREE_SPACING_M / 4:
            raise RobotModelError(f"robot {self.name!r}: a link's surface samples reach {extent:.1f} m from its frame")
        offsets = _read_only(np.arange(len(self.links))[:, None] * np.array([SURFACE_TREE_SPACING_M, 0.0, 0.0]))
        samples = [link.surface_points + offsets[j] for j, link in enumerate(self.links)]
        return cKDTree(np.concatenate(samples)), offsets

    @cached_property
    def link_in_joint(self) -> np.ndarray:
        """Each link's placement in its joint's frame, (L, 4, 4) (read-only)."""
        return _read_only(np.stack([self.model.frames[link.frame_id].placement.homogeneous for link in self.links]))

    def frame_id(self, name: str) -> int:
        """Pinocchio frame index of ``name``; raises :class:`InvalidInputError` listing the frames."""
        try:
            return self._frame_ids[name]
        except KeyError:
            raise InvalidInputError(
                f"robot {self.name!r} has no frame {name!r}; links are {', '.join(self.link_names)}"
            ) from None

    def link_index(self, name: str) -> int:
        """Index of link ``name`` in :attr:`links`."""
        for i, link in enumerate(self.links):
            if link.name == name:
                return i
        raise InvalidInputError(f"robot {self.name!r} has no link {name!r}; links are {self.link_names}")

    @property
    def eef_link(self) -> int:
        """Index in :attr:`links` of the end-effector link: of :attr:`eef_links`, the one nearest the
        end-effector frame (the hand)."""
        return self.eef_links[0]

    @cached_property
    def eef_links(self) -> tuple[int, ...]:
        """Indices in :attr:`links` of links moving rigidly with the end-effector frame (hand and fingers,
        fingers being fixed in the arm model), the hand first."""
        joint = self.model.frames[self.frame_id(self.eef_frame)].parentJoint
        rigid = [int(i) for i in np.flatnonzero(self.link_joints == joint)]
        if not rigid:
            raise RobotModelError(f"robot {self.name!r}: no link moves with the end-effector frame")
        eef_pos = self.model.frames[self.frame_id(self.eef_frame)].placement.translation
        rigid.sort(key=lambda i: np.linalg.norm(self.model.frames[self.links[i].frame_id].placement.translation
                                               - eef_pos))
        return tuple(rigid)

    def finite_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Position limits with continuous joints bounded to [-pi, pi] (for sampling)."""
        return np.where(np.isfinite(self.lower), self.lower, -np.pi), np.where(
            np.isfinite(self.upper), self.upper, np.pi
        )

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        """Uniform random configuration inside the limits shrunk by ``margin`` (fraction of the range)."""
        lo, hi = self.finite_limits()
        span = hi - lo
        return rng.uniform(lo + margin * span, hi - margin * span)

    def check_configuration(self, q: object, name: str = "q", tol: float = 1e-9) -> np.ndarray:
        """Validate an arm configuration (shape (n,) or (T, n), finite, within limits up to ``tol``).

        Raises:
            InvalidInputError: wrong shape or not finite.
            JointLimitError: a value outside its joint's limits (the joint, value and bounds are attributes).
        """
        arr = as_array(q, name)
        if arr.shape[-1:] != (self.n_dof,) or arr.ndim > 2:
            raise InvalidInputError(
                f"{name} must have shape [{self.n_dof}] or [T, {self.n_dof}] for robot {self.name!r}, "
                f"got {list(arr.shape)}"
            )
        bad = (arr < self.lower - tol) | (arr > self.upper + tol)
        if np.any(bad):
            index = tuple(np.argwhere(bad)[0])
            j = int(index[-1])
            raise JointLimitError(name, self.joint_names[j], float(arr[index]), self.lower[j], self.upper[j],
                                  tuple(int(i) for i in index))
        return arr


Shape = tuple[pin.SE3, np.ndarray, np.ndarray]
"""A triangle mesh: (placement relative to the parent joint, vertices (k, 3), faces (m, 3) int)."""


def box_mesh(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (8, 3) and outward triangles (12, 3) of an axis-aligned box."""
    verts = Link("", 0, np.asarray(lower, float), np.asarray(upper, float)).corners()
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = np.array([f for a, b, c, d in quads for f in ((a, b, c), (a, c, d))], dtype=int)
    return verts, faces
