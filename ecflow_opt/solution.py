"""The result of :func:`~ecflow_opt.solve_horizon`: a joint plan that says whether it can be trusted."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import PlanRejectedError


@dataclass(frozen=True, eq=False)
class Solution:
    """Result of :func:`solve_horizon`.

    Attributes:
        ok: whether the motion can be trusted; when False, ``status`` says why and ``q`` must not be executed.
        status: a readable reason.
        q: joint configurations for frames 1..T, (T, n), always within joint limits.
        eef_poses: end-effector poses (world) at frames 1..T, (T, 4, 4).
        residual_px: per frame, the robust mean reprojection error (mean over the best 90% of the visible
            kept points), pixels, (T,).
        kept: which points the solve used (they survived filtering, were assigned, and the mode and
            ``exclude_links`` allow them), (N,) bool.
        link_of: index into ``robot.links`` of each point's link, ``-1`` if filtered out or on no link, (N,).
        mode: the mode used.
        q0: the frame-0 configuration the plan starts from, (n,).
        p_link: each point's coordinates in its link's frame (lifted at ``q0``), m, (N, 3); NaN off-link.
        stats: ``iterations`` (IPOPT iterations for ``full``, cost evaluations for ``per_step``, frames for
            ``eef``), ``solve_time_s``, ``build_time_s`` (0 when a cached problem was reused), ``n_kept``,
            ``removed``: the numbers of points removed by each filter criterion, and for ``full`` mode's
            structured backend ``evaluation_time_s``, the part of ``solve_time_s`` spent evaluating its terms;
            on a solve that failed from some frame on (the robot leaves the view, the residual passes
            ``max_residual_px``), ``first_bad_frame``, that frame (1..T).
    """

    ok: bool
    status: str
    q: np.ndarray
    eef_poses: np.ndarray
    residual_px: np.ndarray
    kept: np.ndarray
    link_of: np.ndarray
    mode: str
    stats: dict
    q0: np.ndarray
    p_link: np.ndarray

    @property
    def waypoints(self) -> np.ndarray:
        """The plan q_0..q_T, (T+1, n), for :func:`ecflow_opt.time_parameterize` (which refuses it when not ok)."""
        return np.vstack([self.q0, self.q])

    def raise_if_failed(self) -> Solution:
        """Return self when ok, else raise :class:`~ecflow_opt.errors.PlanRejectedError` carrying this solution."""
        if not self.ok:
            raise PlanRejectedError(self)
        return self
