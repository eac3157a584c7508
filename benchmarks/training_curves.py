"""Training loss against wall time for several recipes, side by side; prints JSON, draws a PNG.

Each recipe is a chain of runs (a warm restart continues the previous run's clock): ``label=a/loss.csv+b/loss.csv``.
The loss is the logged training loss (flow + 0.4 image, mean over each logging interval), smoothed over 10
intervals. With ``--heldout label=results.json`` the recipe's held-out endpoint error (from
``benchmarks/flow_model.py``) is printed beside its wall time and shown in the legend; ``--limit-minutes``
draws a time budget as a dashed line.

    python benchmarks/training_curves.py \
        --recipe "release (2 x 6,000 steps)=models/metaworld_stage1/loss.csv+models/metaworld/loss.csv" \
        --recipe "one hour (8,000 steps)=models/metaworld_fast/loss.csv" \
        --png docs/figures/training_curves.png
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from ecflow_opt.learn.train import read_log

SMOOTH = 10  # logging intervals in the moving average


def chain(paths: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(wall seconds, loss) of runs one after the other."""
    seconds, losses, offset = [], [], 0.0
    for path in paths:
        rows = read_log(path)
        t = np.array([r["seconds"] for r in rows]) + offset
        seconds.append(t)
        losses.append(np.array([r["loss"] for r in rows]))
        offset = float(t[-1])
    return np.concatenate(seconds), np.concatenate(losses)


def smooth(values: np.ndarray) -> np.ndarray:
    kernel = np.ones(SMOOTH) / SMOOTH
    return np.convolve(np.pad(values, (SMOOTH - 1, 0), mode="edge"), kernel, mode="valid")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--recipe", action="append", required=True, help="label=loss.csv[+loss.csv...]")
    p.add_argument("--heldout", action="append", default=[], help="label=benchmarks/flow_model.py JSON")
    p.add_argument("--png")
    p.add_argument("--limit-minutes", type=float, help="draw this wall-time budget")
    args = p.parse_args()
    heldout = dict(item.split("=", 1) for item in args.heldout)
    report, curves = {}, {}
    for item in args.recipe:
        label, paths = item.split("=", 1)
        t, loss = chain(paths.split("+"))
        curves[label] = (t, smooth(loss))
        report[label] = {"wall_minutes": float(t[-1] / 60), "final_loss_smoothed": float(smooth(loss)[-1])}
        if label in heldout:
            with open(heldout[label]) as f:
                report[label]["heldout_epe_px"] = json.load(f)["by_steps"]["5"]["epe"]
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 4.5))
        for label, (t, loss) in curves.items():
            epe = report[label].get("heldout_epe_px")
            ax.plot(t / 60, loss, label=label if epe is None else f"{label}: {epe:.2f} px held-out")
        if args.limit_minutes:
            ax.axvline(args.limit_minutes, color="0.4", linestyle="--", linewidth=1)
        ax.set(xlabel="wall time (minutes, this 2-core machine)", ylabel="training loss (smoothed)", yscale="log")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.png, dpi=120)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
