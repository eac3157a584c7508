"""Embodiment masks: which pixels of frame 0 show the robot.

Four sources, one result: a bool mask (H, W) and, where known, a label image (H, W) saying which link
(or body) each robot pixel shows (-1 elsewhere), so that points can be spread over links.

- :func:`simulator_mask`: the simulator's segmentation, stored in a simulated :class:`Video`.
- :func:`kinematic_mask`: the robot's own geometry posed at the known joint state and projected through the
  calibrated camera. Each link's triangle mesh is transformed by the link's pose, projected and
  z-buffered (:func:`rasterize`), so the label of the nearest link wins; faces turned away from the camera
  are culled. Objects in front of the robot are
  unknown to it and are not cut out.
- :func:`mask_from_image`: a mask drawn or computed elsewhere (any image; non-zero pixels are the robot).
- :class:`Sam2Masker`: SAM 2 prompted with a box or points, when the user has SAM 2 and a local checkpoint.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from ..camera import Camera
from ..errors import InvalidInputError, MissingDependencyError
from ..kinematics import link_poses
from ..robot import Robot
from ..robot_loading import load_robot
from ..validate import local_weights
from .video import Video

COVER_PX = 0.5  # a triangle covers pixel centres this close to it
_HAVE_NUMBA = importlib.util.find_spec("numba") is not None
# triangles are grouped by the pixel span of their bounding boxes
RASTER_GROUPS = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)
RASTER_BATCH = 2_000_000  # candidate pixels per vectorised batch (memory)
MASK_SOURCES = ("simulator", "kinematic", "image", "sam2")


def simulator_mask(video: Video, frame: int = 0) -> tuple[np.ndarray, np.ndarray | None]:
    """The simulator's robot mask of ``frame`` and its body labels (from :func:`ecflow_opt.sim.record_demo`)."""
    if video.robot_mask is None:
        raise InvalidInputError(f"video {video.name!r} carries no simulator mask (robot_mask); use another mask source")
    labels = video.body_index[frame].astype(int) if video.body_index is not None else None
    return video.robot_mask[frame].astype(bool), labels


OCCLUDER_MARGIN_M = 0.01
"""How far in front of the rendered robot, beyond 3σ of the sensor's noise, a measured surface must lie to hide
it, m."""


def fill_missing(depth: np.ndarray) -> np.ndarray:
    """``depth`` with each missing (0 or NaN) pixel given its nearest valid pixel's value."""
    from scipy.ndimage import distance_transform_edt

    missing = ~(depth > 0.0)
    if not missing.any() or missing.all():
        return depth
    _, (rows, cols) = distance_transform_edt(missing, return_indices=True)
    return depth[rows, cols]


def drop_occluded(labels: np.ndarray, z_robot: np.ndarray, depth: np.ndarray, sigma=None) -> np.ndarray:
    """``labels`` (a kinematic render) less the pixels where the measured ``depth`` lies in front of the rendered
    robot ``z_robot`` by more than ``OCCLUDER_MARGIN_M`` + 3σ(z) (a table or an object between the camera and
    the arm; ``sigma(z)`` the sensor's axial noise, m, default none); missing depth takes its nearest reported
    pixel. A render knows no occluders; the sensor does."""
    seen = labels >= 0
    margin = OCCLUDER_MARGIN_M + (0.0 if sigma is None else 3.0 * sigma(z_robot[seen]))
    hidden = np.zeros_like(seen)
    hidden[seen] = fill_missing(depth)[seen] < z_robot[seen] - margin
    out = labels.copy()
    out[hidden] = -1
    return out


def kinematic_mask(robot: str | Robot, camera: Camera, q: np.ndarray, gripper: np.ndarray | None = None,
                   near: float = 0.01, depth: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Render the robot's silhouette from its kinematics.

    Args:
        robot: the robot (its links' meshes are used).
        camera: the calibrated camera of the video.
        q: arm joint positions at the frame (rad or m), (n,).
        gripper: gripper joint positions, default the robot's reference opening.
        near: triangles with a vertex closer than this to the camera plane (m) are skipped.
        depth: the frame's measured depth (H, W), m: where given, pixels it shows hidden behind something
            are dropped (:func:`drop_occluded`).

    Returns:
        (mask, labels): (H, W) bool, and (H, W) int index into ``robot.links`` (-1 off the robot).
    """
    labels, z_robot = kinematic_render(robot, camera, q, gripper, near, depth=True)
    if depth is not None:
        labels = drop_occluded(labels, z_robot, np.asarray(depth, dtype=float))
    return labels >= 0, labels


def kinematic_render(robot: str | Robot, camera: Camera, q: np.ndarray, gripper: np.ndarray | None = None,
                     near: float = 0.01, depth: bool = False, links=None,
                     compiled: bool | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """The robot's link labels (H, W) (-1 off the robot) and, with ``depth``, its depth image (H, W), metres
    (+inf off the robot): see :func:`kinematic_mask` and :func:`rasterize`. ``links``: the link indices drawn
    (default all). ``compiled``: rasterise with numba (:mod:`ecflow_opt.data.raster_kernels`, the same rule;
    default: where numba is installed) or in numpy."""
    robot = load_robot(robot)
    poses = link_poses(robot, q, gripper)
    drawn = np.ones(len(robot.links), dtype=bool) if links is None else np.isin(np.arange(len(robot.links)), links)
    if compiled is None:
        compiled = _HAVE_NUMBA
    if compiled:
        return _render_compiled(robot, camera, poses, drawn, near, depth)
    tris, tri_z, label = [np.zeros((0, 3, 2))], [np.zeros((0, 3))], [np.zeros(0, dtype=int)]
    for j, (link, T) in enumerate(zip(robot.links, poses, strict=True)):
        if len(link.faces) == 0 or not drawn[j]:
            continue
        uv, z = camera.project(link.vertices @ T[:3, :3].T + T[:3, 3])
        t_uv, t_z = uv[link.faces], z[link.faces]
        e1, e2 = t_uv[:, 1] - t_uv[:, 0], t_uv[:, 2] - t_uv[:, 0]
        keep = np.all(t_z > near, axis=1) & (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0)  # facing the camera
        tris.append(t_uv[keep])
        tri_z.append(t_z[keep])
        label.append(np.full(int(keep.sum()), j))
    labels, zbuf = rasterize(np.concatenate(tris), np.concatenate(tri_z), np.concatenate(label),
                             camera.width, camera.height)
    return labels, (zbuf if depth else None)


def _render_compiled(robot: Robot, camera: Camera, poses: np.ndarray, drawn: np.ndarray, near: float,
                     depth: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`kinematic_render` in the numba kernels: the drawn links' meshes posed, projected and rasterised."""
    from .raster_kernels import project_vertices, render

    vertices, vertex_range, faces, face_range = _robot_mesh(robot)
    uv, z = np.empty((len(vertices), 2)), np.empty(len(vertices))
    project_vertices(vertices, vertex_range, drawn, np.ascontiguousarray(poses, dtype=float), camera.T_world_camera,
                     camera.K, uv, z)
    labels = np.full((camera.height, camera.width), -1, dtype=np.int32)
    zbuf = np.full((camera.height, camera.width), np.inf, dtype=np.float32)
    render(uv, z, faces, face_range, drawn, float(near), COVER_PX, np.array(RASTER_GROUPS, dtype=np.int64), labels,
           zbuf)
    return labels, (zbuf if depth else None)


_MESHES: dict[int, tuple] = {}  # id(robot) -> (robot, its links' meshes in one), built once per robot


def _robot_mesh(robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every link's mesh in one, in link order: link-frame vertices (V, 3), each link's [start, stop) of them
    (L, 2), faces (F, 3) into the vertices, each link's [start, stop) of them (L, 2)."""
    cached = _MESHES.get(id(robot))
    if cached is None or cached[0] is not robot:
        links = robot.links
        n_vertices = np.array([len(link.vertices) if len(link.faces) else 0 for link in links])
        n_faces = np.array([len(link.faces) for link in links])
        v_end, f_end = np.cumsum(n_vertices), np.cumsum(n_faces)
        vertices = np.concatenate([np.zeros((0, 3))] + [link.vertices for link in links if len(link.faces)])
        faces = np.concatenate([np.zeros((0, 3), np.int64)] + [link.faces + v_end[j] - n_vertices[j]
                                                                for j, link in enumerate(links) if len(link.faces)])
        cached = _MESHES[id(robot)] = (robot, np.ascontiguousarray(vertices, dtype=float),
                                       np.column_stack([v_end - n_vertices, v_end]).astype(np.int64),
                                       np.ascontiguousarray(faces, dtype=np.int64),
                                       np.column_stack([f_end - n_faces, f_end]).astype(np.int64))
    return cached[1:]


def rasterize(tri_uv: np.ndarray, tri_z: np.ndarray, label: np.ndarray, width: int,
              height: int) -> tuple[np.ndarray, np.ndarray]:
    """Z-buffered triangles: each pixel the label and depth of the nearest triangle covering its centre.

    A triangle covers a pixel centre within :data:`COVER_PX` of it (so that a thin or small triangle still
    shows, as it does on a sensor's pixel); the depth there is interpolated perspective-correctly,
    1/z = Σ_k b_k / z_k over the barycentric weights b, and kept within the triangle's own depths.
    Triangles are processed in groups of similar pixel size, all of a group at once.

    Args:
        tri_uv: (M, 3, 2) vertex pixels; tri_z: (M, 3) their depths, metres; label: (M,) int.
    """
    labels = np.full((height, width), -1, dtype=np.int32)
    zbuf = np.full((height, width), np.inf, dtype=np.float32)
    e1, e2 = tri_uv[:, 1] - tri_uv[:, 0], tri_uv[:, 2] - tri_uv[:, 0]
    area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]  # twice the signed area, px²
    keep = np.abs(area) > 1e-9
    tri_uv, tri_z, label, area = tri_uv[keep], tri_z[keep], label[keep], area[keep]
    lines, scale = _edge_lines(tri_uv, np.sign(area))
    lo = np.ceil(_least(tri_uv) - COVER_PX).astype(np.int64)
    span = np.floor(-_least(-tri_uv) + COVER_PX).astype(np.int64) - lo + 1
    span = np.maximum(span[:, 0], span[:, 1])
    on_screen = (lo[:, 0] < width) & (lo[:, 1] < height) & (lo[:, 0] + span > 0) & (lo[:, 1] + span > 0)
    found = []
    for smaller, size in zip((0, *RASTER_GROUPS), RASTER_GROUPS, strict=False):
        group = np.flatnonzero(on_screen & (span <= size) & (span > smaller))
        for chunk in np.array_split(group, max(1, len(group) * size * size // RASTER_BATCH)):
            found.append(_cover(lines, lo, chunk, size, width, height))
    for i in np.flatnonzero(on_screen & (span > RASTER_GROUPS[-1])):  # few and large: one at a time
        found.append(_cover(lines, lo, np.array([i]), int(span[i]), width, height))
    u, v, t = (np.concatenate(parts) for parts in zip(*found, strict=True)) if found else (np.zeros(0, int),) * 3
    # barycentric weights b_k = d_k ℓ_k / |2A| from the distances d_k to the edges opposite each vertex
    w = np.clip((lines[t, :, 0] * u[:, None] + lines[t, :, 1] * v[:, None] + lines[t, :, 2]) * scale[t], 0.0, 1.0)
    inv_z = 1.0 / tri_z[t]
    z = (w[:, 0] + w[:, 1] + w[:, 2]) / np.maximum(w[:, 0] * inv_z[:, 0] + w[:, 1] * inv_z[:, 1]
                                                   + w[:, 2] * inv_z[:, 2], 1e-12)
    z = np.clip(z, _least(tri_z)[t], -_least(-tri_z)[t]).astype(np.float32)
    pix = v * width + u
    np.minimum.at(zbuf.reshape(-1), pix, z)
    nearest = z == zbuf.reshape(-1)[pix]
    labels.reshape(-1)[pix[nearest]] = label[t[nearest]]
    return labels, zbuf


def _least(per_vertex: np.ndarray) -> np.ndarray:
    """The least of each triangle's three vertex values (M, 3, ...) -> (M, ...) (faster than ``min(axis=1)``)."""
    return np.minimum(np.minimum(per_vertex[:, 0], per_vertex[:, 1]), per_vertex[:, 2])


def _edge_lines(tri_uv: np.ndarray, sign: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per triangle and vertex k, the line (A, B, C) of the opposite edge with A u + B v + C the signed distance
    (px, positive inside), and ℓ_k / |2A| that turns the distance into vertex k's barycentric weight."""
    lines, scale = np.empty((len(tri_uv), 3, 3)), np.empty((len(tri_uv), 3))
    area = np.abs((tri_uv[:, 1, 0] - tri_uv[:, 0, 0]) * (tri_uv[:, 2, 1] - tri_uv[:, 0, 1])
                  - (tri_uv[:, 1, 1] - tri_uv[:, 0, 1]) * (tri_uv[:, 2, 0] - tri_uv[:, 0, 0]))
    for k in range(3):
        p, q = tri_uv[:, (k + 1) % 3], tri_uv[:, (k + 2) % 3]
        edge = q - p
        length = np.maximum(np.hypot(edge[:, 0], edge[:, 1]), 1e-12)
        A, B = -sign * edge[:, 1] / length, sign * edge[:, 0] / length
        lines[:, k] = np.stack([A, B, -(A * p[:, 0] + B * p[:, 1])], axis=1)
        scale[:, k] = length / area
    return lines, scale


def _cover(lines: np.ndarray, lo: np.ndarray, tris: np.ndarray, size: int, width: int,
           height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, v, triangle) of the pixel centres in ``size`` x ``size`` boxes from ``lo`` that triangles ``tris``
    cover (every edge's signed distance at least −COVER_PX)."""
    g = np.arange(size, dtype=np.float32)
    cu = lo[tris, 0, None, None].astype(np.float32) + g[None, None, :]
    cv = lo[tris, 1, None, None].astype(np.float32) + g[None, :, None]
    L = lines[tris].astype(np.float32)
    inside = (cu >= 0) & (cu < width) & (cv >= 0) & (cv < height)
    for k in range(3):
        inside &= L[:, k, 0, None, None] * cu + L[:, k, 1, None, None] * cv + L[:, k, 2, None, None] >= -COVER_PX
    t, r, c = np.nonzero(inside)
    return lo[tris[t], 0] + c, lo[tris[t], 1] + r, tris[t]


def mask_from_image(path: str | Path, size: tuple[int, int]) -> np.ndarray:
    """A mask image as bool (non-zero pixels are the robot); ``size`` = (width, height) it must have."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InvalidInputError(f"{path}: not a readable mask image")
    if img.ndim == 3:
        img = img.max(axis=2)
    if (img.shape[1], img.shape[0]) != tuple(size):
        raise InvalidInputError(f"{path}: the mask is {img.shape[1]}x{img.shape[0]}, the video {size[0]}x{size[1]}")
    mask = img > 0
    if not mask.any():
        raise InvalidInputError(f"{path}: the mask is empty")
    return mask


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two bool masks."""
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


class Sam2Masker:
    """SAM 2 image masks from a local checkpoint (the ``sam2`` package is not a dependency of ecflow_opt).

    Args:
        checkpoint: path of a SAM 2 checkpoint (``.pt``).
        config: the model config name matching the checkpoint (e.g. ``"configs/sam2.1/sam2.1_hiera_t.yaml"``).
        device: torch device.
    """

    INSTALL = "pip install 'git+https://github.com/facebookresearch/sam2' and download a checkpoint"

    def __init__(self, checkpoint: str | Path, config: str, device: str = "cpu"):
        checkpoint = local_weights(checkpoint, "SAM 2")
        try:
            from sam2.build_sam import build_sam2
            from sam2.sam2_image_predictor import SAM2ImagePredictor
        except ImportError as exc:
            raise MissingDependencyError("sam2", install=self.INSTALL) from exc
        self.predictor = SAM2ImagePredictor(build_sam2(config, str(checkpoint), device=device))

    def __call__(self, rgb: np.ndarray, box: np.ndarray | None = None, points: np.ndarray | None = None) -> np.ndarray:
        """The best mask (H, W) bool for a prompt: ``box`` [u0, v0, u1, v1] and/or positive ``points`` (k, 2)."""
        if box is None and points is None:
            raise InvalidInputError("SAM 2 needs a prompt: a box around the robot or points on it")
        self.predictor.set_image(np.asarray(rgb))
        labels = None if points is None else np.ones(len(points), dtype=int)
        masks, scores, _ = self.predictor.predict(point_coords=points, point_labels=labels, box=box,
                                                  multimask_output=False)
        return np.asarray(masks[int(np.argmax(scores))]).astype(bool)


def frame0_mask(video: Video, source: str, robot: str | Robot | None = None, mask_dir: str | Path | None = None,
                sam2: Sam2Masker | None = None, box: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """The embodiment mask of ``video``'s frame 0 from ``source`` (one of :data:`MASK_SOURCES`).

    Args:
        robot: for ``"kinematic"`` (and to prompt SAM 2 with the kinematic mask's box): the robot.
        mask_dir: for ``"image"``: a folder holding ``<video name>.png``.
        sam2: for ``"sam2"``: a :class:`Sam2Masker`; ``box`` [u0, v0, u1, v1] prompts it (default: the
            bounding box of the kinematic mask, when the camera and joint state are known).

    Returns:
        (mask, labels): (H, W) bool and (H, W) int link/body labels, or None where the source has none.
    """
    if source == "simulator":
        return simulator_mask(video)
    if source == "image":
        if mask_dir is None:
            raise InvalidInputError("the image mask needs a folder of <video name>.png masks (mask_dir)")
        return mask_from_image(Path(mask_dir) / f"{video.name}.png", video.size), None
    if source == "kinematic":
        return _video_kinematic_mask(video, robot)
    if source == "sam2":
        if sam2 is None:
            raise InvalidInputError("the sam2 mask needs a Sam2Masker (a local SAM 2 checkpoint)")
        if box is None:  # prompt with the box around the robot's rendered silhouette
            v, u = np.nonzero(_video_kinematic_mask(video, robot)[0])
            box = np.array([u.min(), v.min(), u.max(), v.max()], dtype=float)
        return sam2(video.frames[0], box=box), None
    raise InvalidInputError(f"unknown mask source {source!r}; choose one of {MASK_SOURCES}")


def _video_kinematic_mask(video: Video, robot: str | Robot | None) -> tuple[np.ndarray, np.ndarray]:
    if robot is None or video.camera is None or video.q is None:
        raise InvalidInputError(f"video {video.name!r}: a kinematic mask needs the robot, the camera and the "
                                "frame-0 joint state")
    return kinematic_mask(robot, video.camera, video.q[0], None if video.gripper is None else video.gripper[0],
                          depth=None if video.depth is None else video.depth[0])
