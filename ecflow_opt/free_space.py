"""Free space seen by a depth sensor: a point the camera sees lies in front of the surface it saw there.

The image cannot see an error along a camera's ray: a flow whose hand points shrink a little reads, to the
arm's fit, as a hand moving away, and on robosuite's Lift a learned flow's plan put the hand 32 cm along the
ray, through the table, where the cube stood in its pixels (docs/robosuite.md). The depth image of frame 0
shows the scene's surfaces: d(u, v), the camera-frame depth of what each pixel saw, unknown (NaN) where the
robot itself stood and where the sensor saw nothing (0). A point the flow marks visible at its target pixel
uv_{i,t} stands no deeper than that surface, up to the sensor's noise and the margin m:

    z_{i,t}(q_t) ≤ zmax_{i,t} = d(uv_{i,t}) + m.

``full`` mode adds the hinge

    c_free = Σ_{i,t} k_{i,t} max(0, z_{i,t} − zmax_{i,t})²,   k_{i,t} = W w_{i,t} (f_x / d)²,

an excess weighed like a lateral error of the same length at that depth (f_x / d pixels per metre) with the
point's own data weight w_{i,t}; W is ``SolveOptions.free_space_weight``. Its gradient in the projection
h = G x is (0, 0, 2 k e) and its Gauss-Newton term 2 k on h_z h_z where the excess e > 0: it enters the same
per-point sums as the reprojection term (:mod:`ecflow_opt.horizon_terms`).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_dilation

from .camera import Camera
from .errors import InvalidInputError

ROBOT_BORDER_PX = 2
"""The robot's mask is widened by this much before its pixels are dropped: a kinematic mask's border pixels
may show the robot itself, which moves."""


def surface_depth(depth: np.ndarray, robot_mask: np.ndarray, border_px: int = ROBOT_BORDER_PX) -> np.ndarray:
    """The scene's surfaces (H, W), m, from a depth image and the robot's mask (H, W): NaN on the robot
    (widened by ``border_px``) and where the sensor saw nothing (depth ≤ 0 or not finite)."""
    depth, mask = np.asarray(depth, dtype=float), np.asarray(robot_mask, dtype=bool)
    if depth.ndim != 2 or mask.shape != depth.shape:
        raise InvalidInputError(f"depth and robot_mask must be two images of one shape, got {depth.shape} and "
                                f"{mask.shape}")
    robot = binary_dilation(mask, iterations=border_px) if border_px > 0 and mask.any() else mask
    return np.where(robot | ~(depth > 0), np.nan, depth)


def check_surface(surface: np.ndarray, camera: Camera) -> np.ndarray:
    """``surface`` as a float (H, W) image of the camera's size; a typed error otherwise."""
    surface = np.asarray(surface, dtype=float)
    if surface.shape != (camera.height, camera.width):
        raise InvalidInputError(f"free_space must have shape [{camera.height}, {camera.width}] (the camera's), "
                                f"got {list(surface.shape)}")
    return surface


def free_space_limits(surface: np.ndarray, camera: Camera, uv: np.ndarray, w: np.ndarray, margin_m: float,
                      weight: float) -> tuple[np.ndarray, np.ndarray]:
    """zmax (T, M), m (+inf where the surface is unknown or the target leaves the image), and k (T, M), the
    hinge's weights, for targets ``uv`` (T, M, 2) of data weights ``w`` (T, M) (see the module docstring)."""
    d = camera.sample_depth(surface, uv)
    known = np.isfinite(d) & (d > 0) & (w > 0)
    safe = np.where(known, d, 1.0)
    zmax = np.where(known, safe + margin_m, np.inf)
    k = np.where(known, weight * w * (camera.K[0, 0] / safe) ** 2, 0.0)
    return np.ascontiguousarray(zmax), np.ascontiguousarray(k)
