"""Robot models: the arm's pinocchio model, its limits, links with bounding boxes, and its gripper.

``load_robot("franka")`` reads the Panda URDF shipped in ``example-robot-data``; ``load_robot("sawyer")``
builds Meta-World's Sawyer from the compiled MuJoCo model so that its kinematics equal the simulator's;
``load_robot("path/to/robot.urdf")`` loads any URDF (limits from a YAML file beside it when present).

The arm model holds arm joints only: gripper joints are locked at a reference opening, so finger links
remain links (with fixed placements on the hand) while the configuration ``q`` has one coordinate per
arm degree of freedom (an angle in rad for revolute and continuous joints, metres for prismatic ones).
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import yaml

from .errors import InvalidInputError, RobotModelError, UnknownRobotError
from .validate import as_array

BUILTIN_ROBOTS: tuple[str, ...] = ("franka", "sawyer")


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

    @property
    def link_joints(self) -> np.ndarray:
        """The pinocchio joint (0 = fixed base) each of :attr:`links` moves with, (L,) int."""
        return np.array([self.model.frames[link.frame_id].parentJoint for link in self.links])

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

    @property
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
        """Validate an arm configuration (shape (n,) or (T, n), finite, within limits up to ``tol``)."""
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
            raise InvalidInputError(
                f"{name} violates the limits of joint {self.joint_names[j]!r}: {float(arr[index]):.4f} is outside "
                f"the allowed [{self.lower[j]:.4f}, {self.upper[j]:.4f}]"
            )
        return arr


# ----------------------------------------------------------------------------------------- loading


def load_robot(spec: str | Path | Robot, config: str | Path | dict | None = None) -> Robot:
    """Load a robot by built-in name, URDF path, or return a :class:`Robot` unchanged.

    Args:
        spec: ``"franka"``, ``"sawyer"``, a path to a ``.urdf`` file, or a :class:`Robot`.
        config: for URDF paths, a YAML file or dict with ``eef_frame``, ``gripper`` and ``limits``
            (see ``robots/franka.yaml``); defaults to ``<urdf stem>.yaml`` beside the URDF if present.

    Raises:
        UnknownRobotError: ``spec`` is not a known name nor an existing file.
        RobotModelError: the description could not be parsed or is unsupported.
    """
    if isinstance(spec, Robot):
        return spec
    if not isinstance(spec, (str, Path)):
        raise InvalidInputError(f"robot must be a name, a path or a Robot, got {type(spec).__name__}")
    if isinstance(spec, str) and spec.lower() in BUILTIN_ROBOTS:
        return _load_builtin(spec.lower())
    path = Path(spec)
    if not path.is_file():
        raise UnknownRobotError(str(spec), BUILTIN_ROBOTS)
    if path.suffix.lower() != ".urdf":
        raise RobotModelError(f"{path}: only .urdf files can be loaded by path (got {path.suffix!r})")
    cfg = _read_config(config if config is not None else path.with_suffix(".yaml"), required=config is not None)
    return robot_from_urdf(path, cfg, package_dirs=[str(path.parent), *_package_share_dirs()])


@functools.cache
def _load_builtin(name: str) -> Robot:
    cfg = _read_config(resources.files("ecflow_opt.robots").joinpath(f"{name}.yaml"), required=True)
    src = cfg.get("source", {})
    if "urdf" in src:
        share = _find_share_dir(src["urdf"]["share"])
        return robot_from_urdf(share / src["urdf"]["path"], cfg, package_dirs=[str(share.parent)])
    if "mjcf" in src:
        from .sim.mujoco_model import mjcf_robot

        return mjcf_robot(cfg)
    raise RobotModelError(f"robots/{name}.yaml: 'source' must name a urdf or mjcf")


def _read_config(path: Any, required: bool) -> dict:
    if isinstance(path, dict):
        return path
    try:
        text = (path if hasattr(path, "read_text") else Path(path)).read_text()
    except (FileNotFoundError, IsADirectoryError) as exc:
        if required:
            raise RobotModelError(f"robot config {path} not found") from exc
        return {}
    try:
        cfg = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise RobotModelError(f"robot config {path} is not valid YAML: {exc}") from exc
    if not isinstance(cfg, dict):
        raise RobotModelError(f"robot config {path} must be a mapping, got {type(cfg).__name__}")
    return cfg


def _package_share_dirs() -> list[str]:
    return [str(Path(p) / "cmeel.prefix" / "share") for p in sys.path if (Path(p) / "cmeel.prefix").is_dir()]


def _find_share_dir(name: str) -> Path:
    for share in _package_share_dirs():
        if (Path(share) / name).is_dir():
            return Path(share) / name
    raise RobotModelError(f"data package {name!r} not found; install it: pip install {name}")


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


Shape = tuple[pin.SE3, np.ndarray, np.ndarray]
"""A triangle mesh: (placement relative to the parent joint, vertices (k, 3), faces (m, 3) int)."""

SURFACE_SAMPLES_PER_LINK = 400


def box_mesh(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (8, 3) and outward triangles (12, 3) of an axis-aligned box."""
    verts = Link("", 0, np.asarray(lower, float), np.asarray(upper, float)).corners()
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = np.array([f for a, b, c, d in quads for f in ((a, b, c), (a, c, d))], dtype=int)
    return verts, faces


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
    grip_cfg = config.get("gripper") or {}
    grip_names = tuple(grip_cfg.get("joints", ()))
    missing = [j for j in grip_names if not full.existJointName(j)]
    if missing:
        raise RobotModelError(f"{where}: gripper joints {missing} not in the model")
    grip_ids = [full.getJointId(j) for j in grip_names]
    q_full = pin.neutral(full)
    gripper = None
    if grip_ids:
        lo = np.array([full.lowerPositionLimit[full.joints[j].idx_q] for j in grip_ids])
        hi = np.array([full.upperPositionLimit[full.joints[j].idx_q] for j in grip_ids])
        ref = np.asarray(grip_cfg.get("reference", hi), dtype=float)
        for j, r in zip(grip_ids, ref, strict=True):
            q_full[full.joints[j].idx_q] = r
        gripper = Gripper(grip_names, lo, hi, ref)
        arm = pin.buildReducedModel(full, grip_ids, q_full)
    else:
        arm = full
    if arm.nv == 0:
        raise RobotModelError(f"{where}: no arm joints left after removing the gripper")
    joint_names = tuple(arm.names[j] for j in range(1, arm.njoints))
    lower, upper = _position_limits(arm)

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
    links.sort(key=lambda link: link.frame_id)

    lim = config.get("limits") or {}
    vel = np.asarray(lim.get("velocity", arm.velocityLimit[: arm.nv]), dtype=float)
    acc = lim.get("acceleration")
    jerk = lim.get("jerk")
    source = lim.get("source", "")
    if acc is None or jerk is None:
        source = (source + "; " if source else "") + (
            "acceleration = 5 x velocity and jerk = 50 x acceleration per second are ecflow_opt defaults, "
            "not vendor figures"
        )
    acc = np.asarray(acc if acc is not None else 5.0 * vel, dtype=float)
    jerk = np.asarray(jerk if jerk is not None else 50.0 * acc, dtype=float)
    eef = config.get("eef_frame") or _deepest_body_frame(arm)
    try:
        return Robot(
            name=name,
            model=arm,
            joint_names=joint_names,
            lower=lower,
            upper=upper,
            velocity_limit=vel,
            acceleration_limit=acc,
            jerk_limit=jerk,
            limits_source=source,
            eef_frame=eef,
            links=tuple(links),
            gripper=gripper,
            full_model=full,
        )
    except RobotModelError as exc:
        raise RobotModelError(f"{where}: {exc}") from exc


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
