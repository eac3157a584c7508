"""``per_step`` mode: the paper's Algorithm 1, one frame at a time.

For each frame t, L-BFGS-B searches the end-effector pose as 6 parameters x = (Δp, ω) about the previous
pose, T(x) = (exp(ω) R_{t−1}, p_{t−1} + Δp); each candidate pose becomes joints by damped-least-squares IK
warm-started at q_{t−1}, and is scored by the robust reprojection error Σ_i w_i ρ(‖π(q(x)) p_i − uv_{i,t}‖²)
over all kept points (weights normalised per frame).
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from .ik import solve_ik
from .kinematics import eef_pose
from .losses import robust_loss
from .points import project_link_points
from .prepared import PreparedPoints
from .solution import Solution

MAX_TRANSLATION_M = 0.3  # per frame, the pose search moves the hand at most this far along each axis
MAX_ROTATION_RAD = 1.0  # and turns it at most this far about each axis
LBFGSB_OPTIONS = {"maxiter": 100, "eps": 1e-6, "ftol": 1e-12, "gtol": 1e-8}  # eps: finite-difference step
IK_MAX_ITER = 30
IK_TOL = 1e-6


def solve_per_step(prep: PreparedPoints) -> Solution:
    """Solve ``per_step`` mode for ``prep``'s points."""
    t0 = time.perf_counter()
    idx_all = np.flatnonzero(prep.kept)
    q_prev, qs, n_eval = prep.q0, [], 0
    bounds = [(-MAX_TRANSLATION_M, MAX_TRANSLATION_M)] * 3 + [(-MAX_ROTATION_RAD, MAX_ROTATION_RAD)] * 3
    for t in range(1, prep.T + 1):
        w = prep.weights[idx_all, t - 1]
        idx = idx_all[w > 0]
        frame = _FrameCost(prep, q_prev, idx, w[w > 0] / w[w > 0].sum(), prep.flow.uv[idx, t])
        res = minimize(frame, np.zeros(6), method="L-BFGS-B", bounds=bounds, options=LBFGSB_OPTIONS)
        n_eval += frame.evaluations
        q_prev = frame.joints(res.x)
        qs.append(q_prev)
    stats = {"iterations": n_eval, "solve_time_s": time.perf_counter() - t0, "build_time_s": 0.0}
    return prep.finish(np.array(qs), True, "solved", "per_step", stats)


class _FrameCost:
    """One frame's cost of a pose step x (6,), with the IK of each pose cached."""

    def __init__(self, prep: PreparedPoints, q_prev: np.ndarray, idx: np.ndarray, w: np.ndarray,
                 target: np.ndarray):
        self.prep, self.q_prev, self.idx, self.w, self.target = prep, q_prev, idx, w, target
        self.T_prev = eef_pose(prep.robot, q_prev)
        self._cache: dict[bytes, np.ndarray] = {}
        self.evaluations = 0

    def joints(self, x: np.ndarray) -> np.ndarray:
        key = x.tobytes()
        if key not in self._cache:
            T_ee = self.T_prev.copy()
            T_ee[:3, 3] += x[:3]
            T_ee[:3, :3] = pin.exp3(x[3:]) @ self.T_prev[:3, :3]
            self._cache[key] = solve_ik(self.prep.robot, T_ee, self.q_prev, max_iter=IK_MAX_ITER, tol=IK_TOL)[0]
        return self._cache[key]

    def __call__(self, x: np.ndarray) -> float:
        self.evaluations += 1
        prep, opt = self.prep, self.prep.options
        uv = project_link_points(prep.robot, prep.camera, self.joints(x), prep.link_of[self.idx], prep.p_link[self.idx])
        s = np.sum((uv - self.target) ** 2, axis=1)
        return float(np.dot(self.w, robust_loss(s, opt.loss, opt.loss_scale_px)))
