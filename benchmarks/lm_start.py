"""The jit start in one kernel against the Python loop over the same kernels, in one run; prints JSON.

IPOPT's Levenberg-Marquardt start (``horizon_start.py``) on the solve benchmark's scenes (T=8, N=400, 0.5 px
noise, 20 % occluded, 10 % outliers), with the numba terms: once by ``horizon_start_kernels`` (the loop and
its frame-by-frame solves in one kernel), once by the numpy loop calling the same evaluation kernel (dense
56 x 56 solves), interleaved scene by scene. Reported: median milliseconds of each and their ratio, and the
largest difference between the two starts (rad).

    python benchmarks/lm_start.py --scenes 10 --rounds 6
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from ecflow_opt.horizon_kernels import CompiledHorizonTerms  # noqa: E402
from ecflow_opt.horizon_problem import compile_kernels, horizon_points  # noqa: E402
from ecflow_opt.horizon_start import levenberg_marquardt_start  # noqa: E402
from ecflow_opt.provenance import code_version  # noqa: E402
from ecflow_opt.robot_loading import load_robot  # noqa: E402
from ecflow_opt.solve import _observation, _prepare  # noqa: E402
from ecflow_opt.solve_options import SolveOptions  # noqa: E402
from ecflow_opt.synthetic import synthetic_scene  # noqa: E402

START_STEPS = 8  # SolveOptions' default


def run(robot_name: str, n_scenes: int, rounds: int) -> dict:
    robot = load_robot(robot_name)
    problems = []
    for seed in range(n_scenes):
        flow = synthetic_scene(robot_name, horizon=8, n_points=400, noise_px=0.5, occluded=0.2, outliers=0.1,
                               seed=seed).flow
        camera, q0, depth, points_3d = _observation(flow, robot, None, None, None, None)
        problems.append((horizon_points(_prepare(flow, robot, camera, q0, depth, points_3d, "full",
                                                 SolveOptions(jit=True))), q0))
    terms = CompiledHorizonTerms(robot, 8, "cauchy", 2.0)
    times, gap = {"kernel": [], "python_loop": []}, 0.0
    for _ in range(rounds):
        for pts, q0 in problems:
            starts = {}
            for variant in times:
                terms.load(pts, q0, SolveOptions().smoothness)
                terms.compiled = variant == "kernel"  # False: horizon_start's numpy loop over the kernels
                t0 = time.perf_counter()
                starts[variant] = levenberg_marquardt_start(terms, np.tile(q0, (8, 1)), robot.lower, robot.upper,
                                                            START_STEPS)
                times[variant].append(time.perf_counter() - t0)
            gap = max(gap, float(np.abs(starts["kernel"] - starts["python_loop"]).max()))
    out = {f"{k}_ms_median": 1000 * float(np.median(v)) for k, v in times.items()}
    return {**out, "ratio_python_loop_over_kernel": out["python_loop_ms_median"] / out["kernel_ms_median"],
            "max_start_difference_rad": gap}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=10)
    p.add_argument("--rounds", type=int, default=6)
    args = p.parse_args()
    compile_kernels(block=True)
    print(json.dumps({"code_version": code_version(), "scenes": args.scenes, "rounds": args.rounds,
                      **{name: run(name, args.scenes, args.rounds) for name in ("franka", "sawyer")}}, indent=2))


if __name__ == "__main__":
    main()
