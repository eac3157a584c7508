"""Benchmark solve_horizon's modes on equal inputs; prints JSON.

For each robot: synthetic scenes (T=8, N=400, 0.5 px noise, 20% occluded points, 10% outlier tracks), every
mode solved on the same flows in this run. After a warm-up pass that builds the problems, reports the median
and p90 wall time of the whole solve_horizon call, the ratios full/per_step and full/eef, and the end-effector
position error (mm) against ground truth over the solutions reported ok, with the fraction reported ok.

    python benchmarks/solve_horizon.py --scenes 10 --jit
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the target says

from ecflow_opt.solve import MODES, solve_horizon  # noqa: E402
from ecflow_opt.synthetic import synthetic_scene  # noqa: E402


def run(robot: str, n_scenes: int, jit: bool) -> dict:
    scenes = [synthetic_scene(robot, horizon=8, n_points=400, noise_px=0.5, occluded=0.2, outliers=0.1, seed=s)
              for s in range(n_scenes)]
    variants = [(mode, mode, {}) for mode in MODES] + ([("full_jit", "full", {"jit": True})] if jit else [])
    out: dict = {}
    for label, mode, extra in variants:
        # warm-up pass: builds the problem and lets its slot capacities settle, outside the timings
        builds = [solve_horizon(sc.flow, robot=robot, mode=mode, **extra).stats["build_time_s"] for sc in scenes]
        times, errors, ok = [], [], []
        for sc in scenes:
            t0 = time.perf_counter()
            sol = solve_horizon(sc.flow, robot=robot, mode=mode, **extra)
            times.append((time.perf_counter() - t0) * 1000)  # the whole call: filtering, assignment, solve
            if sol.ok:  # a solution reported not ok is not motion: its error is not counted
                errors.append(1000 * np.linalg.norm(sol.eef_poses[:, :3, 3] - sc.eef_positions(), axis=1).mean())
            ok.append(sol.ok)
        out[label] = {
            "builds": int(np.count_nonzero(builds)),
            "build_s_total": float(np.sum(builds)),
            "time_ms_median": float(np.median(times)),
            "time_ms_p90": float(np.percentile(times, 90)),
            "eef_error_mm_median": float(np.median(errors)) if errors else None,
            "eef_error_mm_p90": float(np.percentile(errors, 90)) if errors else None,
            "ok_fraction": float(np.mean(ok)),
        }
    out["ratio_time_full_over_per_step"] = out["full"]["time_ms_median"] / out["per_step"]["time_ms_median"]
    out["ratio_time_full_over_eef"] = out["full"]["time_ms_median"] / out["eef"]["time_ms_median"]
    if jit:
        out["ratio_time_full_jit_over_per_step"] = out["full_jit"]["time_ms_median"] / out["per_step"]["time_ms_median"]
    out["ratio_error_full_over_per_step"] = out["full"]["eef_error_mm_median"] / out["per_step"]["eef_error_mm_median"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--robots", default="franka,sawyer")
    parser.add_argument("--jit", action="store_true", help="also time full mode compiled with the C compiler")
    args = parser.parse_args()
    report = {"setup": {"T": 8, "N": 400, "noise_px": 0.5, "occluded": 0.2, "outliers": 0.1, "scenes": args.scenes}}
    for robot in args.robots.split(","):
        report[robot] = run(robot, args.scenes, args.jit)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
