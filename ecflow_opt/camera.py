"""Pinhole camera with OpenCV conventions.

Camera frame: x right, y down, z forward (optical axis). Pixels: origin at the top-left, u to the right,
v down, pixel centres at integer coordinates (pixel (0, 0) covers [-0.5, 0.5]²). A world point X maps to
x_c = R_cw (X − t_wc) with T_world_camera = [R_wc | t_wc], and to pixels
u = f_x x_c / z_c + c_x,  v = f_y y_c / z_c + c_y. ``depth`` is z_c (the optical-axis distance, as
MuJoCo and RGB-D sensors report it), not the ray length.

MuJoCo cameras look along −z with y up; :meth:`Camera.from_mujoco` converts once, here.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .errors import InvalidInputError
from .validate import as_array, as_transform

# MuJoCo camera axes (x right, y up, z backward) to OpenCV axes (x right, y down, z forward).
_MUJOCO_TO_OPENCV = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated pinhole camera.

    Attributes:
        K: 3x3 intrinsics [[f_x, 0, c_x], [0, f_y, c_y], [0, 0, 1]], pixels.
        T_world_camera: 4x4 pose of the camera in the world (OpenCV axes), metres.
        width, height: image size, pixels.
    """

    K: np.ndarray
    T_world_camera: np.ndarray
    width: int
    height: int

    def __post_init__(self) -> None:
        K = as_array(self.K, "K", (3, 3))
        if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0:
            raise InvalidInputError("K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "T_world_camera", as_transform(self.T_world_camera, "T_world_camera"))
        for name in ("width", "height"):
            val = getattr(self, name)
            if int(val) != val or val <= 0:
                raise InvalidInputError(f"{name} must be a positive integer, got {val!r}")
            object.__setattr__(self, name, int(val))

    @classmethod
    def from_fov(cls, fovy_deg: float, width: int, height: int, T_world_camera: np.ndarray) -> Camera:
        """Square-pixel camera with vertical field of view ``fovy_deg`` and the principal point centred."""
        if not 0.0 < fovy_deg < 180.0:
            raise InvalidInputError(f"fovy_deg must be in (0, 180), got {fovy_deg}")
        f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2.0)
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
        return cls(K, T_world_camera, width, height)

    @classmethod
    def from_mujoco(cls, model, data, camera_name: str, width: int, height: int) -> Camera:
        """The camera ``camera_name`` of a MuJoCo model at the state in ``data`` (after mj_forward).

        Uses ``cam_xpos`` / ``cam_xmat`` and ``cam_fovy`` (or the sensor's intrinsics when the camera
        defines ``sensorsize``), with MuJoCo's −z viewing axis converted to OpenCV's +z.
        """
        try:
            cam = model.camera(camera_name)
        except KeyError:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise InvalidInputError(f"no camera {camera_name!r}; the model has {names}") from None
        i = cam.id
        T = np.eye(4)
        T[:3, :3] = np.asarray(data.cam_xmat[i]).reshape(3, 3) @ _MUJOCO_TO_OPENCV
        T[:3, 3] = data.cam_xpos[i]
        sensor = np.asarray(model.cam_sensorsize[i])
        if np.all(sensor > 0):  # physical sensor: focal length and principal offset in length units
            fx_l, fy_l, px_l, py_l = model.cam_intrinsic[i]
            fx, fy = fx_l / sensor[0] * width, fy_l / sensor[1] * height
            cx = (width - 1) / 2.0 - px_l / sensor[0] * width
            cy = (height - 1) / 2.0 + py_l / sensor[1] * height
            K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
            return cls(K, T, width, height)
        return cls.from_fov(float(model.cam_fovy[i]), width, height, T)

    # ------------------------------------------------------------------------------------ geometry
    @property
    def R_camera_world(self) -> np.ndarray:
        return self.T_world_camera[:3, :3].T

    @cached_property
    def projection_matrix(self) -> np.ndarray:
        """P = K [R_cw | t_cw] (3x4): a world point X projects to (P [X; 1])_xy / (P [X; 1])_z (read-only)."""
        P = self.K @ np.linalg.inv(self.T_world_camera)[:3]
        P.setflags(write=False)
        return P

    def world_to_camera(self, points: object) -> np.ndarray:
        """World points (..., 3) to camera-frame points (..., 3)."""
        X = as_array(points, "points")
        if X.shape[-1:] != (3,):
            raise InvalidInputError(f"points must have shape [..., 3], got {list(X.shape)}")
        return (X - self.T_world_camera[:3, 3]) @ self.T_world_camera[:3, :3]

    def project(self, points: object) -> tuple[np.ndarray, np.ndarray]:
        """Project world points (..., 3) to pixels.

        Returns:
            (uv, depth): pixels (..., 2) and camera-frame depth z_c (..., ), metres. Points with
            z_c <= 0 (behind the camera) get NaN pixels.
        """
        Xc = self.world_to_camera(points)
        z = Xc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = Xc[..., 0] / z
            y = Xc[..., 1] / z
        u = self.K[0, 0] * x + self.K[0, 1] * y + self.K[0, 2]
        v = self.K[1, 1] * y + self.K[1, 2]
        uv = np.stack([u, v], axis=-1)
        uv[z <= 0] = np.nan
        return uv, z

    def project_jacobian(self, points: object) -> np.ndarray:
        """∂uv/∂X (..., 2, 3) of :meth:`project` at world points (..., 3): with x_c = R_cw (X − t_wc),
        ∂(u, v)/∂x_c = [[f_x, s, c_x − u], [0, f_y, c_y − v]] / z_c (with u, v from x_c) times R_cw."""
        Xc = self.world_to_camera(points)
        x, y, z = Xc[..., 0], Xc[..., 1], Xc[..., 2]
        fx, s, fy = self.K[0, 0], self.K[0, 1], self.K[1, 1]
        d = np.zeros(Xc.shape[:-1] + (2, 3))
        with np.errstate(divide="ignore", invalid="ignore"):
            d[..., 0, 0], d[..., 0, 1], d[..., 0, 2] = fx / z, s / z, -(fx * x + s * y) / z**2
            d[..., 1, 1], d[..., 1, 2] = fy / z, -fy * y / z**2
        return d @ self.R_camera_world

    def unproject(self, uv: object, depth: object) -> np.ndarray:
        """Pixels (..., 2) with camera-frame depths z_c (...,) in metres to world points (..., 3)."""
        pix = as_array(uv, "uv")
        if pix.shape[-1:] != (2,):
            raise InvalidInputError(f"uv must have shape [..., 2], got {list(pix.shape)}")
        z = as_array(depth, "depth")
        if z.shape != pix.shape[:-1]:
            raise InvalidInputError(f"depth must have shape {list(pix.shape[:-1])}, got {list(z.shape)}")
        if np.any(z <= 0):
            raise InvalidInputError("depth must be positive (metres along the optical axis)")
        y = (pix[..., 1] - self.K[1, 2]) / self.K[1, 1]
        x = (pix[..., 0] - self.K[0, 2] - self.K[0, 1] * y) / self.K[0, 0]
        Xc = np.stack([x * z, y * z, z], axis=-1)
        return Xc @ self.T_world_camera[:3, :3].T + self.T_world_camera[:3, 3]

    def in_image(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Boolean mask of pixels inside the image (shrunk by ``margin`` pixels)."""
        uv = np.asarray(uv, dtype=float)
        with np.errstate(invalid="ignore"):
            return (
                (uv[..., 0] >= -0.5 + margin)
                & (uv[..., 0] <= self.width - 0.5 - margin)
                & (uv[..., 1] >= -0.5 + margin)
                & (uv[..., 1] <= self.height - 0.5 - margin)
            )

    def sample_depth(self, depth_image: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """Depth at pixels from a depth image (nearest pixel); NaN outside the image."""
        D = as_array(depth_image, "depth_image", (self.height, self.width), finite=False)
        uv = np.asarray(uv, dtype=float)
        inside = self.in_image(uv)
        out = np.full(uv.shape[:-1], np.nan)
        cols = np.clip(np.rint(uv[..., 0][inside]).astype(int), 0, self.width - 1)
        rows = np.clip(np.rint(uv[..., 1][inside]).astype(int), 0, self.height - 1)
        out[inside] = D[rows, cols]
        return out

    def to_dict(self) -> dict:
        return {
            "K": self.K.tolist(),
            "T_world_camera": self.T_world_camera.tolist(),
            "width": self.width,
            "height": self.height,
        }

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        try:
            return cls(np.asarray(d["K"]), np.asarray(d["T_world_camera"]), d["width"], d["height"])
        except KeyError as exc:
            raise InvalidInputError(f"camera dict is missing {exc}") from None
