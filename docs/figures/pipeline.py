"""Draw the pipeline figure of the README: ``python docs/figures/pipeline.py`` writes ``docs/figures/pipeline.png``.

Each box is one step and names the module that does it; the top row builds a dataset from videos and trains
the flow model, the bottom row turns one observation into robot motion.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyBboxPatch  # noqa: E402

OUT = Path(__file__).with_suffix(".png")
LEARN = [("video", "data/video.py"), ("embodiment mask", "data/masks.py"), ("query points", "data/sampling.py"),
         ("tracks", "data/trackers.py"), ("flow dataset", "data/store.py"), ("flow model", "learn/train.py")]
ACT = [("observation\nRGB-D, q0, instruction", "sim/scene.py"), ("predicted EC-Flow", "learn/predictor.py"),
       ("solve_horizon", "solve.py"), ("time_parameterize", "timing.py"),
       ("controller /\nsimulator", "sim/executor.py")]
BOX_W, BOX_H, GAP = 1.7, 0.9, 0.45


def _row(ax, items, y, colour):
    centres = []
    for i, (title, module) in enumerate(items):
        x = i * (BOX_W + GAP)
        ax.add_patch(FancyBboxPatch((x, y), BOX_W, BOX_H, boxstyle="round,pad=0.03", fc=colour, ec="#333333"))
        ax.text(x + BOX_W / 2, y + 0.58 * BOX_H, title, ha="center", va="center", fontsize=8.5, weight="bold")
        ax.text(x + BOX_W / 2, y + 0.2 * BOX_H, module, ha="center", va="center", fontsize=7, family="monospace")
        if i:
            ax.annotate("", (x, y + BOX_H / 2), (x - GAP, y + BOX_H / 2), arrowprops={"arrowstyle": "->", "lw": 1.2})
        centres.append((x + BOX_W / 2, y))
    return centres


def main() -> Path:
    fig, ax = plt.subplots(figsize=(12.5, 3.4))
    top = _row(ax, LEARN, 1.6, "#dbe9f6")
    bottom = _row(ax, ACT, 0.0, "#fde6cf")
    mid = (BOX_H + 1.6) / 2  # between the rows: the checkpoint goes down, left, and into the predictor
    ax.plot([top[-1][0], top[-1][0], bottom[1][0]], [1.6, mid, mid], color="black", lw=1.2)
    ax.annotate("", (bottom[1][0], BOX_H), (bottom[1][0], mid), arrowprops={"arrowstyle": "->", "lw": 1.2})
    ax.text(top[-1][0] - 0.1, mid + 0.06, "checkpoint (models/)", fontsize=7.5, ha="right", style="italic")
    ax.text(-0.1, 2.75, "learn from action-free videos", fontsize=9, style="italic")
    ax.text(-0.1, -0.3, "act: flow -> joint plan -> executable trajectory (ecflow_opt/...)", fontsize=9,
            style="italic")
    ax.set_xlim(-0.2, len(LEARN) * (BOX_W + GAP))
    ax.set_ylim(-0.5, 2.95)
    ax.axis("off")
    fig.tight_layout()
    fig.savefig(OUT, dpi=110)
    plt.close(fig)
    return OUT


if __name__ == "__main__":
    print(main())
