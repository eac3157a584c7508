"""Figures: a flow drawn over its image, right side up (:mod:`ecflow_opt.display`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .camera import Camera
from .display import upright_image, upright_uv
from .flow import VISIBILITY_THRESHOLD, Flow


def plot_flow(image: np.ndarray, flow: Flow, path: str | Path, title: str | None = None,
              max_tracks: int = 200, camera: Camera | None = None) -> Path:
    """Save ``image`` with the flow's tracks over it (colour = time, hollow markers = not visible), right side
    up: turned by 180° when the camera (``camera``, else the flow's) hangs upside down."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    camera = camera if camera is not None else flow.camera
    image, uv = upright_image(image, camera), upright_uv(flow.uv, camera)
    h, w = image.shape[:2]
    fig, ax = plt.subplots(figsize=(w / 80, h / 80), dpi=100)
    ax.imshow(image)
    idx = np.linspace(0, flow.n_points - 1, min(max_tracks, flow.n_points)).astype(int)
    colours = plt.cm.viridis(np.linspace(0, 1, flow.horizon + 1))
    for i in idx:
        ax.plot(uv[i, :, 0], uv[i, :, 1], "-", color="white", lw=0.4, alpha=0.6)
        seen = flow.visible[i] >= VISIBILITY_THRESHOLD
        ax.scatter(uv[i, seen, 0], uv[i, seen, 1], s=4, c=colours[seen])
        ax.scatter(uv[i, ~seen, 0], uv[i, ~seen, 1], s=4, facecolors="none", edgecolors=colours[~seen])
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.axis("off")
    if title:
        ax.set_title(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
