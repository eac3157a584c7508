"""A depth sensor model: what an active-stereo RGB-D camera of the Intel RealSense D400 class reports.

A stereo camera measures disparity d = f B / z (focal length f in pixels of its depth imager, baseline B);
an error of δ px in disparity is a depth error δz = z² δ / (f B). Hence the axial noise grows with z²:

    σ_z(z) = σ_0 + z² · δ_rms / (f B),

the RMS depth error of Grunnet-Jepsen, Sweetser and Woodfill, "Best-Known-Methods for Tuning Intel RealSense
D400 Depth Cameras for Best Performance" (Intel white paper, 2018, section "RMS error"), with δ_rms ≈ 0.08 px
the subpixel RMS they measure on a well-textured target, and σ_0 a floor for the reflectance-dependent bias
(Ahn et al., "Analysis and Noise Modeling of the Intel RealSense D435 for Mobile Robots", UR 2019, who fit
the same quadratic growth). The model also reproduces what such a camera does not report (it outputs 0 there):

- **depth edges**: stereo matching fails in the band where one imager sees a surface the other does not;
  pixels whose 3x3 neighbourhood spans more than ``edge_jump_m`` are dropped with ``edge_dropout``;
- **dark and specular surfaces**: too little texture or a saturated projector pattern; pixels whose luminance
  is below ``dark_level`` or above ``bright_level`` (of 255) are dropped with ``surface_dropout``;
- **random misses** with ``dropout``;

and it quantises to the camera's depth unit (1 mm by default). Everything random comes from ``seed``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError

LUMA = np.array([0.299, 0.587, 0.114])  # ITU-R BT.601 luminance weights


@dataclass(frozen=True)
class DepthSensor:
    """Parameters of the sensor model (see the module docstring); the defaults are a D435's.

    Attributes:
        focal_px: f of the depth imager, pixels (D435 at 848x480: 0.5 · 848 / tan(87°/2) ≈ 447).
        baseline_m: B, metres (D435: 50 mm; D415: 55 mm).
        subpixel_rms_px: δ_rms, pixels of disparity.
        floor_m: σ_0, metres.
        depth_unit_m: quantisation step of the reported depth, metres.
        edge_jump_m, edge_dropout: depth discontinuities and the chance a pixel beside one is lost.
        dark_level, bright_level, surface_dropout: luminance bounds (0-255) and the chance of a miss beyond them.
        dropout: chance of a random miss.
    """

    focal_px: float = 447.0
    baseline_m: float = 0.050
    subpixel_rms_px: float = 0.08
    floor_m: float = 0.001
    depth_unit_m: float = 0.001
    edge_jump_m: float = 0.03
    edge_dropout: float = 0.5
    dark_level: float = 12.0
    bright_level: float = 250.0
    surface_dropout: float = 0.5
    dropout: float = 0.02

    def __post_init__(self) -> None:
        for name in ("focal_px", "baseline_m", "edge_jump_m"):
            if not getattr(self, name) > 0:
                raise InvalidInputError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("subpixel_rms_px", "floor_m", "depth_unit_m"):
            if getattr(self, name) < 0:
                raise InvalidInputError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("edge_dropout", "surface_dropout", "dropout"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise InvalidInputError(f"{name} must be a probability in [0, 1], got {getattr(self, name)}")

    def sigma(self, z: np.ndarray) -> np.ndarray:
        """Axial noise σ_z (m) at depth ``z`` (m)."""
        return self.floor_m + np.asarray(z) ** 2 * self.subpixel_rms_px / (self.focal_px * self.baseline_m)

    def measure(self, depth: np.ndarray, rgb: np.ndarray | None = None, seed: int = 0) -> np.ndarray:
        """The depth image (H, W) the sensor reports for the true ``depth`` (m) and the scene's ``rgb``: noisy,
        quantised, and 0 where it reports nothing."""
        z = np.asarray(depth, dtype=float)
        if z.ndim != 2:
            raise InvalidInputError(f"depth must be an (H, W) image, got shape {list(z.shape)}")
        if rgb is not None and np.asarray(rgb).shape[:2] != z.shape:
            raise InvalidInputError(f"rgb must be {list(z.shape)} like the depth, got {list(np.shape(rgb))}")
        rng = np.random.default_rng(seed)
        valid = np.isfinite(z) & (z > 0)
        noisy = np.where(valid, z + rng.standard_normal(z.shape) * self.sigma(np.where(valid, z, 0.0)), 0.0)
        if self.depth_unit_m > 0:
            noisy = np.round(noisy / self.depth_unit_m) * self.depth_unit_m
        lost = rng.random(z.shape) < self.dropout
        lost |= self.edges(np.where(valid, z, 0.0)) & (rng.random(z.shape) < self.edge_dropout)
        if rgb is not None:
            luma = np.asarray(rgb, dtype=float)[..., :3] @ LUMA
            poor = (luma < self.dark_level) | (luma > self.bright_level)
            lost |= poor & (rng.random(z.shape) < self.surface_dropout)
        return np.where(valid & ~lost & (noisy > 0), noisy, 0.0)

    def edges(self, z: np.ndarray) -> np.ndarray:
        """Pixels whose 3x3 neighbourhood spans a depth jump over ``edge_jump_m`` (or borders a missing pixel)."""
        pad = np.pad(z, 1, mode="edge")
        h, w = z.shape
        shifted = np.stack([pad[i : i + h, j : j + w] for i in range(3) for j in range(3)])
        return (shifted.max(axis=0) - shifted.min(axis=0)) > self.edge_jump_m
