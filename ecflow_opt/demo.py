"""``ecflow demo``: solve a synthetic EC-Flow scene in every mode, print what each recovers, and time the
full-mode plan with TOPP-RA.

Until the Meta-World pipeline lands, the demo builds a scene from the robot's own geometry (points on the
collision meshes, a smooth random joint trajectory, a camera that sees the arm, 0.5 px noise, 20%
occluded points and 10% outlier tracks) and compares the solved end-effector path with the truth.
"""

from __future__ import annotations

import numpy as np


def run_demo(robot: str = "franka", seed: int = 0) -> int:
    from .solve import MODES, solve_horizon
    from .synthetic import synthetic_scene
    from .timing import time_parameterize

    scene = synthetic_scene(robot, horizon=8, n_points=400, noise_px=0.5, occluded=0.2, outliers=0.1, seed=seed)
    truth = scene.eef_positions()
    print(f"robot {robot}: {scene.flow.n_points} points, horizon T={scene.flow.horizon}, "
          f"camera {scene.flow.camera.width}x{scene.flow.camera.height}")
    full = None
    print(f"{'mode':<9} {'ok':<5} {'kept':>4} {'eef err max [mm]':>17} {'residual [px]':>14} {'time [ms]':>10}  status")
    for mode in MODES:
        sol = solve_horizon(scene.flow, robot=robot, mode=mode)
        err = 1000 * np.linalg.norm(sol.eef_poses[:, :3, 3] - truth, axis=1).max()
        t_ms = 1000 * (sol.stats["solve_time_s"] + sol.stats["build_time_s"])
        res = f"{np.nanmean(sol.residual_px):>14.2f}" if np.any(np.isfinite(sol.residual_px)) else f"{'-':>14}"
        print(f"{mode:<9} {sol.ok!s:<5} {sol.stats['n_kept']:>4} {err:>17.2f} {res} {t_ms:>10.1f}  {sol.status}")
        if mode == "full" and sol.ok:
            full = sol
    if full is None:
        print("full mode did not give a trustworthy solution: nothing to time-parameterise")
        return 1
    traj = time_parameterize(full, scene.robot)
    _, qd, qdd = traj.sample(np.linspace(0.0, traj.duration, 2000))
    print(f"TOPP-RA trajectory through the full solution: {traj.duration:.2f} s, peak |qd|/v_max "
          f"{np.max(np.abs(qd) / scene.robot.velocity_limit):.3f}, peak |qdd|/a_max "
          f"{np.max(np.abs(qdd) / scene.robot.acceleration_limit):.3f}")
    return 0
