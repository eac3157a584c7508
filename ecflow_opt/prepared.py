"""The points every solve mode starts from: filtered, lifted, assigned to links, weighted; and the checks and
residuals that decide whether a plan can be trusted.

Weights: w_{i,t} = v_{i,t} · w_{j,t} for a kept point i on link j, with v the point's visibility and
w_{j,t} = mean_{i∈j} v_{i,t} · n_j^(−α) its link's visibility weight (α = ``link_balance``, n_j the
link's kept points).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .camera import Camera
from .flow import Flow
from .kinematics import eef_pose
from .points import project_link_points
from .robot import Robot
from .solution import Solution
from .solve_options import SolveOptions

RESIDUAL_BEST_FRACTION = 0.9  # a frame's residual is the mean over its best 90 % of visible points


@dataclass
class PreparedPoints:
    """Filtered, lifted and assigned points plus per-point per-frame weights, ready for any mode.

    Attributes:
        vis: (N, T+1) visibility, zero outside the image. kept: (N,) the points the solve uses.
        link_of: (N,) link index or -1. p_link: (N, 3) link-frame coordinates at q0 (NaN off-link).
        removed: points removed per filter criterion. weights: (N, T) w_{i,t} for frames 1..T.
        frame_counts: (2, T) the kept points seen, and those outside the image, at frames 1..T.
        weights and frame_counts are computed when not given (the ``jit`` preparation gives them).
        free_space: (H, W) the scene's surfaces seen at frame 0, m, NaN where unknown, or None
            (:mod:`ecflow_opt.free_space`; ``full`` mode).
        seen: (N, T+1) whether each point counts as visible (``point_filter.visibility_threshold``).
    """

    robot: Robot
    camera: Camera
    flow: Flow
    vis: np.ndarray
    q0: np.ndarray
    kept: np.ndarray
    link_of: np.ndarray
    p_link: np.ndarray
    options: SolveOptions
    removed: dict
    weights: np.ndarray | None = None
    frame_counts: np.ndarray | None = None
    free_space: np.ndarray | None = None
    seen: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.seen = self.vis >= self.options.point_filter.visibility_threshold
        if self.frame_counts is None:
            outside = ~self.camera.in_image(self.flow.uv[self.kept, 1:])
            self.frame_counts = np.stack([self.seen[self.kept, 1:].sum(axis=0), outside.sum(axis=0)])
        if self.weights is None:
            self.weights = self._weights()

    def _weights(self) -> np.ndarray:
        v = self.vis[:, 1:] * self.kept[:, None]
        L, link = len(self.robot.links), np.where(self.kept, self.link_of, 0)
        on_link = np.arange(L)[:, None] == link[self.kept][None, :]  # (L, n_kept)
        count = on_link.sum(axis=1).astype(float)
        link_sum = on_link.astype(float) @ self.vis[self.kept, 1:]  # (L, T): Σ_{i∈j} v_{i,t}
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = count[:, None] ** -self.options.link_balance / count[:, None]
            link_w = np.where(count[:, None] > 0, link_sum * scale, 0.0)
        return v * np.where(self.kept[:, None], link_w[np.maximum(self.link_of, 0)], 0.0)

    @property
    def T(self) -> int:
        return self.flow.horizon

    def precheck(self, min_points: int) -> tuple[str | None, int | None]:
        """Why a solve would not be trustworthy before it starts (too few points, too few seen at a frame, flow
        leaving the image), or None; and the first future frame that fails, where one does."""
        n_kept = int(self.kept.sum())
        if n_kept < min_points:
            return (f"too few points on visible links: {n_kept} kept, at least {min_points} needed "
                    f"({self.removed})", None)
        seen, outside = self.frame_counts[0], self.frame_counts[1] / n_kept
        for t in range(self.T):
            if seen[t] < min_points:
                return f"too few visible points at frame {t + 1}: {int(seen[t])} < {min_points}", t + 1
            if outside[t] > self.options.max_outside_fraction:
                return f"flow leaves the image: {outside[t]:.0%} of the kept points are outside at frame {t + 1}", t + 1
        return None, None

    def residuals(self, q: np.ndarray, errors: np.ndarray | None = None) -> np.ndarray:
        """Per frame robust mean reprojection error (mean of the best 90% visible kept points), (T,), from
        the kept points' pixel errors at q (T, n_kept) when the solver has them."""
        idx = np.flatnonzero(self.kept)
        if errors is None:
            uv = project_link_points(self.robot, self.camera, q, self.link_of[idx], self.p_link[idx])  # T, n, 2
            errors = np.linalg.norm(uv - self.flow.uv[idx, 1:].transpose(1, 0, 2), axis=-1)
        err = np.sort(np.where(self.seen[idx, 1:].T, errors, np.inf), axis=1)  # unseen points sort last
        n_seen = np.sum(np.isfinite(err), axis=1)
        n_best = np.maximum(1, np.ceil(RESIDUAL_BEST_FRACTION * n_seen)).astype(int)
        best = np.arange(err.shape[1])[None, :] < n_best[:, None]
        with np.errstate(invalid="ignore"):
            out = np.sum(np.where(best, err, 0.0), axis=1) / n_best
        return np.where(n_seen > 0, out, np.nan)

    def finish(self, q: np.ndarray, solver_ok: bool, status: str, mode: str, stats: dict,
               errors: np.ndarray | None = None) -> Solution:
        """The :class:`Solution` of a solve that ran: q clipped to the limits, residuals checked (from the
        kept points' pixel ``errors`` at q when given); refused for its residual, ``stats`` names the first
        frame over the bound (``first_bad_frame``)."""
        q = np.clip(q, self.robot.lower, self.robot.upper)  # never outside joint limits
        res = self.residuals(q, errors)
        ok = solver_ok and bool(np.all(np.isfinite(res)))
        if ok and np.nanmax(res) > self.options.max_residual_px:
            t = int(np.nanargmax(res)) + 1
            ok, status = False, f"untrustworthy: residual {np.nanmax(res):.1f} px at frame {t} " \
                                f"exceeds max_residual_px={self.options.max_residual_px}"
            stats = {**stats, "first_bad_frame": int(np.flatnonzero(res > self.options.max_residual_px)[0]) + 1}
        return self._solution(ok, status, q, eef_pose(self.robot, q), res, mode, stats)

    def failed(self, status: str, mode: str, frame: int | None = None) -> Solution:
        """The :class:`Solution` of a solve that could not run or gave up: not ok, q0 held; ``stats`` names the
        first failing ``frame`` (``first_bad_frame``) where one did."""
        q = np.tile(self.q0, (self.T, 1))
        eef = np.tile(eef_pose(self.robot, self.q0), (self.T, 1, 1))
        stats = {"iterations": 0, "solve_time_s": 0.0, "build_time_s": 0.0, "first_bad_frame": frame}
        return self._solution(False, status, q, eef, np.full(self.T, np.nan), mode, stats)

    def _solution(self, ok: bool, status: str, q: np.ndarray, eef_poses: np.ndarray, residual_px: np.ndarray,
                  mode: str, stats: dict) -> Solution:
        return Solution(ok=ok, status=status, q=q, eef_poses=eef_poses, residual_px=residual_px,
                        kept=self.kept.copy(), link_of=self.link_of.copy(), mode=mode,
                        stats={**stats, "removed": self.removed, "n_kept": int(self.kept.sum())},
                        q0=self.q0.copy(), p_link=self.p_link.copy())
