"""Flow overlay figure."""

from __future__ import annotations

import numpy as np

from ecflow_opt import Flow
from ecflow_opt.plots import plot_flow


def test_plot_flow_writes_an_image_of_the_frame(tmp_path):
    import matplotlib.image as mpimg

    rng = np.random.default_rng(0)
    uv = np.cumsum(rng.normal(0, 3, (30, 9, 2)), axis=1) + [80, 60]
    vis = (rng.random((30, 9)) > 0.2).astype(float)
    image = np.full((120, 160, 3), 90, dtype=np.uint8)
    path = plot_flow(image, Flow(uv, vis), tmp_path / "flow.png", title="test")
    img = mpimg.imread(path)
    assert img.shape[0] >= 100 and img.shape[1] >= 140
    assert img[..., :3].std() > 0.01  # tracks drawn over the flat image
