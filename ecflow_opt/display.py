"""Pictures for people, right side up: images and pixel tracks turned so that the world's up points up.

The library computes on images as the camera gives them (the flow model was trained on them; see
``docs/metaworld.md``). Some cameras hang upside down, Meta-World's ``corner`` cameras among them: their
image's "up" (−y of the OpenCV camera frame) points down in the world. What is shown to people — rollout
videos, GIFs, flow overlays — is turned by 180° about the optical axis for such a camera, a rotation a real
camera could make (a flip alone would mirror the scene): u' = W − 1 − u, v' = H − 1 − v.
"""

from __future__ import annotations

import numpy as np

from .camera import Camera

WORLD_UP = np.array([0.0, 0.0, 1.0])


def is_upside_down(camera: Camera) -> bool:
    """Whether the world's up direction points towards the bottom of ``camera``'s image (+y_c)."""
    return bool((camera.R_camera_world @ WORLD_UP)[1] > 0.0)


def upright_image(image: np.ndarray, camera: Camera | None) -> np.ndarray:
    """``image`` (H, W, ...) turned by 180° when ``camera`` hangs upside down, else unchanged."""
    if camera is None or not is_upside_down(camera):
        return image
    return np.ascontiguousarray(image[::-1, ::-1])


def upright_uv(uv: np.ndarray, camera: Camera | None) -> np.ndarray:
    """Pixels (..., 2) in the image :func:`upright_image` shows."""
    uv = np.asarray(uv, dtype=float)
    if camera is None or not is_upside_down(camera):
        return uv
    return np.stack([camera.width - 1 - uv[..., 0], camera.height - 1 - uv[..., 1]], axis=-1)
