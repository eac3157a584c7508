"""Benchmark time_parameterize against a stop-at-every-waypoint baseline; prints JSON.

Baseline: straight joint-space segments between waypoints, each executed with a synchronised trapezoidal
velocity profile (per joint: accelerate at a_max to at most v_max, cruise, decelerate), stopping at every
waypoint: the classic constant-velocity plan that respects the same velocity and acceleration limits.
Reports the duration ratio TOPP-RA / baseline (<= 1 is better) and the time per call of each.

    python benchmarks/timing.py --trials 50
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ecflow_opt import load_robot
from ecflow_opt.timing import time_parameterize


def trapezoid_duration(dq: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> float:
    """Shortest rest-to-rest time over a straight segment, synchronised over joints."""
    d = np.abs(dq)
    reach = vmax**2 / amax  # distance needed to reach v_max and stop again
    t = np.where(d >= reach, d / vmax + vmax / amax, 2.0 * np.sqrt(d / amax))
    return float(t.max())


def baseline_duration(W: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> float:
    return sum(trapezoid_duration(b - a, vmax, amax) for a, b in zip(W[:-1], W[1:], strict=True))


def run(name: str, trials: int) -> dict:
    robot = load_robot(name)
    rng = np.random.default_rng(0)
    ratios, t_topp, t_base = [], [], []
    for _ in range(trials):
        q0 = robot.random_configuration(rng, margin=0.1)
        W = np.clip(q0 + np.vstack([np.zeros(robot.n_dof), np.cumsum(rng.uniform(-0.2, 0.2, (8, robot.n_dof)), 0)]),
                    robot.lower, robot.upper)  # q0 and 8 solved waypoints, as solve_horizon gives
        t0 = time.perf_counter()
        traj = time_parameterize(W, robot)
        t_topp.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        base = baseline_duration(W, robot.velocity_limit, robot.acceleration_limit)
        t_base.append(time.perf_counter() - t0)
        ratios.append(traj.duration / base)
    return {
        "duration_ratio_toppra_over_baseline_median": float(np.median(ratios)),
        "duration_ratio_max": float(np.max(ratios)),
        "toppra_ms_per_call_median": 1000 * float(np.median(t_topp)),
        "baseline_ms_per_call_median": 1000 * float(np.median(t_base)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--robots", default="franka,sawyer")
    args = parser.parse_args()
    report = {"setup": {"waypoints": 9, "step_rad": 0.2, "trials": args.trials}}
    for name in args.robots.split(","):
        report[name] = run(name, args.trials)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
