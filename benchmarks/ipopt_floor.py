"""What a full-mode solve costs per IPOPT iteration, and what IPOPT through CasADi costs by itself; prints JSON.

1. The benchmark's franka scenes (T=8, N=400) solved with ``max_iter`` capped at 1, 2, 4 and uncapped: the
   whole call, the solver call, the term evaluations inside it (``evaluation_time_s``), so that the cost splits
   into a per-solve intercept and a per-iteration slope (least squares over the caps), for the numpy terms and
   the numba ones (``jit``); IPOPT starts at q0 repeated (``start_steps=0``), as its iterations are what is measured.
2. IPOPT through CasADi on a problem whose evaluations cost nothing: the same 56 variables and bounds, the same
   options, a separable quartic (an SX graph, evaluated in C): the solver's own cost per call and per iteration,
   the floor of any evaluation scheme.

    python benchmarks/ipopt_floor.py --rounds 4
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

import casadi as ca  # noqa: E402

from ecflow_opt.horizon_problem import compile_kernels  # noqa: E402
from ecflow_opt.provenance import code_version  # noqa: E402
from ecflow_opt.robot_loading import load_robot  # noqa: E402
from ecflow_opt.solve import solve_horizon  # noqa: E402
from ecflow_opt.solve_options import SolveOptions, ipopt_options  # noqa: E402
from ecflow_opt.synthetic import synthetic_scene  # noqa: E402

CAPS = (1, 2, 4, 200)


def _fit(iters: np.ndarray, ms: np.ndarray) -> dict:
    slope, intercept = np.polyfit(iters, ms, 1)
    return {"per_solve_ms": float(intercept), "per_iteration_ms": float(slope)}


def solver_rows(robot: str, scenes: list, rounds: int, jit: bool) -> dict:
    """Medians per iteration cap, and the intercept / slope fits, for one robot and evaluation scheme."""
    for cap in CAPS:  # build every problem, load the kernels
        for s in scenes:
            solve_horizon(s.flow, robot=robot, max_iter=cap, jit=jit, start_steps=0)
    rows: dict[int, list] = {cap: [] for cap in CAPS}
    for _ in range(rounds):
        for cap in CAPS:  # interleaved: this machine's speed drifts
            for s in scenes:
                t0 = time.perf_counter()
                sol = solve_horizon(s.flow, robot=robot, max_iter=cap, jit=jit, start_steps=0)
                wall = time.perf_counter() - t0
                st = sol.stats
                rows[cap].append((wall, st["solve_time_s"], st["evaluation_time_s"], st["iterations"]))
    out, pts = {}, []
    for cap, vals in rows.items():
        a = np.array(vals)
        wall, solve, ev = (1000 * a[:, i] for i in range(3))
        out[str(cap)] = {"iterations": float(np.median(a[:, 3])), "call_ms": float(np.median(wall)),
                         "outside_solver_ms": float(np.median(wall - solve)),
                         "solver_less_evaluations_ms": float(np.median(solve - ev)),
                         "evaluations_ms": float(np.median(ev))}
        pts.extend((it, w, s - e, e) for it, w, s, e in zip(a[:, 3], wall, solve, ev, strict=True))
    p = np.array(pts)
    out["fit_call"] = _fit(p[:, 0], p[:, 1])
    out["fit_solver_less_evaluations"] = _fit(p[:, 0], p[:, 2])
    out["fit_evaluations"] = _fit(p[:, 0], p[:, 3])
    return out


def empty_problem(n: int, repeats: int) -> dict:
    """IPOPT through CasADi with full mode's options on a free-to-evaluate problem of n bounded variables."""
    x = ca.SX.sym("x", n)
    target = np.linspace(-0.5, 0.5, n)
    f = ca.sumsqr(x - target) + 0.1 * ca.sum1(x**4)
    out = {}
    for cap in (0, 1, 2, 5):
        solver = ca.nlpsol("empty", "ipopt", {"x": x, "f": f},
                           {**ipopt_options(SolveOptions()), "ipopt.max_iter": cap})
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            solver(x0=np.zeros(n), lbx=-np.ones(n), ubx=np.ones(n))
            times.append(time.perf_counter() - t0)
        out[str(cap)] = {"iterations": int(solver.stats()["iter_count"]), "ms": float(1000 * np.median(times))}
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="franka")
    p.add_argument("--scenes", type=int, default=4)
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--json")
    args = p.parse_args()
    scenes = [synthetic_scene(args.robot, horizon=8, n_points=400, noise_px=0.5, occluded=0.2, outliers=0.1,
                              seed=s) for s in range(args.scenes)]
    compile_kernels(block=True)
    n = scenes[0].flow.horizon * load_robot(args.robot).n_dof
    result = {"code": code_version(), "robot": args.robot, "scenes": args.scenes, "rounds": args.rounds,
              "numpy": solver_rows(args.robot, scenes, args.rounds, jit=False),
              "jit": solver_rows(args.robot, scenes, args.rounds, jit=True),
              "empty_problem": empty_problem(n, 50 * args.rounds)}
    text = json.dumps(result, indent=1)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
