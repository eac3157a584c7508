"""Benchmark solve_horizon: full mode's structured solver against the symbolic CasADi graph it replaced, in
one run, and the other modes; prints JSON.

For each robot: synthetic scenes (T=8, N=400, 0.5 px noise, 20% occluded points, 10% outlier tracks). After a
warm-up pass that builds every problem, the variants are timed interleaved, scene by scene and round by
round (this machine's speed drifts by tens of percent over minutes: interleaving keeps the ratios fair); each
variant solves each scene ``--repeat`` times in a row, as a control loop calls one solver tick after tick
(``--repeat 1`` alternates the variants call by call, every call after another solver's, its caches cold:
13-18 % slower on the new solver).
Reported: the median and p90 wall time of the whole solve_horizon call (for the new solver split into
preparation, IPOPT itself and the term evaluations), ratios old/new, the end-effector
position error (mm) against ground truth over the solutions reported ok, the largest end-effector
difference between old and new (mm), and the first call in a fresh process (problem build included).
"nostart" rows: the new solver with IPOPT started at q0 repeated (``start_steps=0``, the previous round).
"replan" rows: the next control tick of a receding-horizon loop, the same scene's flow read again (0.3 px of
fresh tracking noise) and solved warm-started from the previous plan (``q_init``).

    python benchmarks/solve_horizon.py --scenes 10 --rounds 3 --repeat 3 --jit
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the target says

from ecflow_opt.horizon_problem import compile_kernels  # noqa: E402
from ecflow_opt.provenance import code_version  # noqa: E402
from ecflow_opt.solve import solve_horizon  # noqa: E402
from ecflow_opt.synthetic import synthetic_scene  # noqa: E402

FIRST_CALL = """
import time, sys
t0 = time.perf_counter()
from ecflow_opt.solve import solve_horizon
from ecflow_opt.synthetic import synthetic_scene
scene = synthetic_scene(sys.argv[1], horizon=8, n_points=400, noise_px=0.5, occluded=0.2, outliers=0.1, seed=99)
t1 = time.perf_counter()
sol = solve_horizon(scene.flow, robot=sys.argv[1], backend=sys.argv[2])
print(time.perf_counter() - t1, sol.stats["build_time_s"], t1 - t0)
"""


REPLAN_NOISE_PX = 0.3


def _variants(jit: bool) -> dict[str, dict]:
    out = {"full_new": {}, "full_nostart": {"start_steps": 0}, "full_old": {"backend": "symbolic"}}
    if jit:
        out.update({"full_jit_new": {"jit": True}, "full_jit_nostart": {"jit": True, "start_steps": 0},
                    "full_jit_old": {"jit": True, "backend": "symbolic"}})
    out.update({"replan_new": {"replan": True}, "replan_old": {"replan": True, "backend": "symbolic"}})
    if jit:
        out["replan_jit_new"] = {"replan": True, "jit": True}
    return {**out, "eef": {"mode": "eef"}, "per_step": {"mode": "per_step"}}


def _solve(robot: str, scene, kwargs: dict, replans: dict):
    """One call of a variant; a replan reads the flow again and starts from that scene's first plan."""
    kwargs = dict(kwargs)
    if kwargs.pop("replan", False):
        flow, q_init = replans[id(scene)]
        return solve_horizon(flow, robot=robot, q_init=q_init, **kwargs)
    return solve_horizon(scene.flow, robot=robot, **kwargs)


def _breakdown(times: list[float], sols: list) -> dict | None:
    """Median milliseconds outside the solver call (checks, filtering, assignment, residuals), finding
    IPOPT's start, in IPOPT and CasADi themselves, and in the callbacks evaluating the terms (full mode's
    structured backend only)."""
    if not sols or sols[0].stats.get("evaluation_time_s") is None:
        return None
    solve = np.array([s.stats["solve_time_s"] * 1000 for s in sols])
    evaluation = np.array([s.stats["evaluation_time_s"] * 1000 for s in sols])
    start = np.array([s.stats["start_time_s"] * 1000 for s in sols])
    return {"preparation_ms": float(np.median(np.array(times) - solve)), "start_ms": float(np.median(start)),
            "ipopt_ms": float(np.median(solve - evaluation - start)), "evaluations_ms": float(np.median(evaluation))}


def _summary(times: list[float], sols: list, scenes: list) -> dict:
    errors = [1000 * np.linalg.norm(s.eef_poses[:, :3, 3] - sc.eef_positions(), axis=1).mean()
              for s, sc in zip(sols, scenes, strict=True) if s.ok]  # a solution reported not ok is not motion
    return {"time_ms_median": float(np.median(times)), "time_ms_p90": float(np.percentile(times, 90)),
            "breakdown": _breakdown(times, sols),
            "iterations_median": float(np.median([s.stats["iterations"] for s in sols])),
            "eef_error_mm_median": float(np.median(errors)) if errors else None,
            "ok_fraction": float(np.mean([s.ok for s in sols]))}


def first_call(robot: str, backend: str) -> dict:
    """A fresh interpreter's first solve: seconds of the call, of its problem build, and of the imports."""
    out = subprocess.run([sys.executable, "-c", FIRST_CALL, robot, backend], capture_output=True, text=True,
                         check=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    call, build, imports = (float(v) for v in out.stdout.split())
    return {"first_call_s": call, "build_s": build, "import_s": imports}


def run(robot: str, n_scenes: int, rounds: int, repeat: int, jit: bool) -> dict:
    scenes = [synthetic_scene(robot, horizon=8, n_points=400, noise_px=0.5, occluded=0.2, outliers=0.1, seed=s)
              for s in range(n_scenes)]
    variants = _variants(jit)
    rng = np.random.default_rng(0)
    replans = {id(sc): (sc.flow.replace(uv=sc.flow.uv + rng.normal(0.0, REPLAN_NOISE_PX, sc.flow.uv.shape)),
                        solve_horizon(sc.flow, robot=robot).q) for sc in scenes}
    for kwargs in variants.values():  # warm-up: builds every problem outside the timings
        for sc in scenes:
            _solve(robot, sc, kwargs, replans)
    times = {name: [] for name in variants}
    sols = {name: [] for name in variants}
    solved = {name: [] for name in variants}  # the scene of each call
    for _ in range(rounds):
        for sc in scenes:
            for name, kwargs in variants.items():
                if kwargs.get("mode") == "per_step" and len(sols[name]) >= len(scenes):
                    continue  # the slow baseline once per scene
                for _ in range(1 if kwargs.get("mode") == "per_step" else repeat):
                    t0 = time.perf_counter()
                    sols[name].append(_solve(robot, sc, kwargs, replans))
                    times[name].append((time.perf_counter() - t0) * 1000)  # the whole call
                    solved[name].append(sc)
    out = {name: _summary(times[name], sols[name], solved[name]) for name in variants}
    pairs = [("full_new", "full_old"), ("replan_new", "replan_old"), ("full_new", "full_nostart")]
    pairs += [("full_jit_new", "full_jit_old"), ("full_jit_new", "full_jit_nostart")] if jit else []
    for new, old in pairs:
        tag = new.removesuffix("_new") + ("_nostart" if old.endswith("_nostart") else "")
        out[f"speed-up_{tag}_old_over_new"] = out[old]["time_ms_median"] / out[new]["time_ms_median"]
        out[f"max_eef_difference_{tag}_mm"] = max(
            float(1000 * np.abs(a.eef_poses[:, :3, 3] - b.eef_poses[:, :3, 3]).max())
            for a, b in zip(sols[new], sols[old], strict=True))
    out["first_call_new"] = first_call(robot, "structured")
    out["first_call_old"] = first_call(robot, "symbolic")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=3, help="timing rounds over the scenes")
    parser.add_argument("--repeat", type=int, default=3, help="calls in a row per variant and scene")
    parser.add_argument("--robots", default="franka,sawyer")
    parser.add_argument("--jit", action="store_true", help="also time jit=True (numba new, C compiler old)")
    args = parser.parse_args()
    if args.jit:
        compile_kernels(block=True)
    setup = {"T": 8, "N": 400, "noise_px": 0.5, "occluded": 0.2, "outliers": 0.1, "scenes": args.scenes,
             "rounds": args.rounds, "repeat": args.repeat}
    report = {"code_version": code_version(), "setup": setup}
    for robot in args.robots.split(","):
        report[robot] = run(robot, args.scenes, args.rounds, args.repeat, args.jit)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
