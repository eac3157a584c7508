"""solve_horizon: from EC-Flow to joint waypoints q_1..q_T.

Modes (all share filtering, lifting and link assignment, see :mod:`ecflow_opt.points`):

``full`` (default): one NLP over the whole horizon,

    min_{q_1..q_T}  Σ_t Σ_i w_{i,t} ρ(‖π(P · T_{j(i)}(q_t) · p_i) − uv_{i,t}‖²) / Σ w
                    + λ Σ_t ‖q_t − q_{t−1}‖²        s.t.  q_min ≤ q_t ≤ q_max  (and |q_t − q_{t−1}| ≤ Δ),

  with p_i the point's link-frame coordinates at q_0, P = K [R_cw | t_cw] the camera, ρ a robust loss of
  scale c (Cauchy: ρ(s) = c² log(1 + s/c²)), and w_{i,t} = v_{i,t} · w_{j,t} the point's visibility times
  its link's visibility weight w_{j,t} (the mean visibility of the link's points at frame t). Solved by
  IPOPT through CasADi with an exact gradient and, by default, the Gauss-Newton Hessian
  Σ 2 w ρ'(s) Jᵀ J (positive semi-definite; ``hessian="exact"`` gives CasADi's exact Hessian). Both are
  written through the joints' 3x4 projection matrices G_k = P · oM_k(q_t): a point i on joint k projects as
  G_k [x_i; 1], x_i its coordinates in the joint frame, so per-point derivatives are summed per joint and then
  chained through ∂G_k/∂q. The symbolic problem is built once per (robot, T, slots per joint, options) and
  cached: camera, points, targets, weights and which point sits in which slot are parameters. Slot
  capacities carry 20 % head-room and only grow, so after a few calls one problem serves every flow.

``eef``: end-effector points only (the links rigid with the end-effector frame): per frame a robust PnP
  (RANSAC, then Levenberg-Marquardt on the inliers) gives the end-effector pose, then IK gives q_t.

``per_step``: the paper's Algorithm 1, sequential: for each frame, L-BFGS-B searches the end-effector pose
  (6 parameters about the previous pose); each candidate pose is turned into joints by damped-least-squares
  IK warm-started at q_{t−1}, and scored by the same robust reprojection error over all kept points.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import cv2
import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from .camera import Camera
from .compiled import compiled_functions
from .errors import InvalidInputError, SolverError
from .flow import Flow
from .ik import solve_ik
from .kinematics import eef_pose, frame_poses, pinocchio_configuration, symbolic_joint_poses
from .points import (
    NO_LINK,
    PointFilter,
    assign_points,
    filter_points,
    lift_points,
    link_coordinates,
    link_points_to_world,
    project_link_points,
)
from .robot import Robot, load_robot

MODES = ("full", "eef", "per_step")
LOSSES = ("cauchy", "huber", "l2")


# a measured q0 may sit this far past a limit (encoder noise, a simulator's soft joint limits); it is clipped
Q0_TOLERANCE_RAD = 0.01


@dataclass(frozen=True)
class SolveOptions:
    """Options of :func:`solve_horizon`.

    Attributes:
        loss: robust loss ρ on squared pixel residuals: ``"cauchy"``, ``"huber"`` (pseudo-Huber) or ``"l2"``.
        loss_scale_px: the loss scale c, pixels.
        smoothness: λ, weight of Σ‖q_t − q_{t−1}‖² (px² per rad²).
        max_step: optional bound on |q_t − q_{t−1}| per joint and frame, rad.
        point_filter: thresholds of the point filter (``PointFilter.off()`` disables it).
        assignment: ``"box_3d"`` or ``"image_box"`` (the paper's rule), see :mod:`ecflow_opt.points`.
        min_points: fewest kept points (and visible points per frame) for a trustworthy solve.
        max_residual_px: a solve whose per-frame robust residual exceeds this is reported not ok.
        max_outside_fraction: a frame where more of the kept points leave the image is reported not ok.
        max_pose_uncertainty_m: ``eef`` mode: a frame whose end-effector position its points determine only
            to worse than this (3σ, metres) is reported not ok.
        exclude_links: names of links whose points the solve ignores (they keep ``link_of`` and ``p_link``),
            e.g. the fingers, whose motion the arm model (fingers locked) cannot explain; see
            :func:`ecflow_opt.gripper.gripper_closure`.
        link_balance: α in [0, 1]: each point's weight is scaled by n_link^(−α), n_link the kept points on its
            link; 0 weighs every point alike (big links dominate), 1 gives every link the same total weight
            (a hand with a few points counts as much as the upper arm).
        max_iter: IPOPT iteration limit.
        tol: IPOPT's convergence tolerance on the scaled KKT error; the cost is a weighted mean of px². The
            solve stops at the first iterate within 10 x tol (IPOPT's "acceptable" level): on the benchmark
            the end-effector errors equal those at tol = 1e-4 to 0.001 mm, with two iterations fewer.
        hessian: ``"gauss-newton"`` (Σ 2 w ρ'(s) JᵀJ through the joints' projection rows: positive
            semi-definite and cheap) or ``"exact"`` (CasADi's exact Hessian of the Lagrangian).
        jit: compile the gradient and Hessian to C with the system compiler, cached on disk
            (:mod:`ecflow_opt.compiled`): about 20 s the first time a problem is met, milliseconds in later
            processes, then 2-3x faster solves (benchmarks/solve_horizon.py --jit). Without it every function
            runs in CasADi's SX virtual machine.
    """

    loss: str = "cauchy"
    loss_scale_px: float = 2.0
    smoothness: float = 1e-3
    max_step: float | None = None
    point_filter: PointFilter = field(default_factory=PointFilter)
    assignment: str = "box_3d"
    min_points: int = 6
    max_residual_px: float = 6.0
    max_outside_fraction: float = 0.5
    max_pose_uncertainty_m: float = 0.05
    exclude_links: tuple[str, ...] = ()
    link_balance: float = 0.0
    max_iter: int = 200
    tol: float = 1e-3
    hessian: str = "gauss-newton"
    jit: bool = False

    def __post_init__(self) -> None:
        if self.loss not in LOSSES:
            raise InvalidInputError(f"loss must be one of {LOSSES}, got {self.loss!r}")
        if self.loss_scale_px <= 0 or self.smoothness < 0:
            raise InvalidInputError("loss_scale_px must be > 0 and smoothness >= 0")
        if self.max_step is not None and self.max_step <= 0:
            raise InvalidInputError("max_step must be positive (rad per frame) or None")
        if not 0.0 <= self.link_balance <= 1.0:
            raise InvalidInputError(f"link_balance must be in [0, 1], got {self.link_balance}")
        if not 0 < self.tol < 1:
            raise InvalidInputError(f"tol must be in (0, 1), got {self.tol}")
        if self.hessian not in ("gauss-newton", "exact"):
            raise InvalidInputError(f"hessian must be 'gauss-newton' or 'exact', got {self.hessian!r}")
        if self.jit and self.hessian == "exact":
            raise InvalidInputError("jit=True compiles the Gauss-Newton Hessian: use hessian='gauss-newton'")
        if self.assignment not in ("box_3d", "image_box"):
            raise InvalidInputError(f"assignment must be 'box_3d' or 'image_box', got {self.assignment!r}")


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
            ``eef``), ``solve_time_s``, ``build_time_s`` (0 when a cached problem was reused), ``n_kept``, and
            ``removed``: the numbers of points removed by each filter criterion.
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
        """Return self when ok, else raise :class:`SolverError` carrying this solution."""
        if not self.ok:
            raise SolverError(self.status, problem=self)
        return self


# ------------------------------------------------------------------------------------------ entry point


def solve_horizon(
    flow: Flow,
    robot: str | Robot = "franka",
    camera: Camera | None = None,
    q0: np.ndarray | None = None,
    depth: np.ndarray | None = None,
    points_3d: np.ndarray | None = None,
    mode: str = "full",
    q_init: np.ndarray | None = None,
    options: SolveOptions | None = None,
    **option_overrides,
) -> Solution:
    """Joint waypoints that reproduce a predicted EC-Flow (see the module docstring for the maths).

    Args:
        flow: the flow [N, T+1]; it may carry ``camera``, ``q0``, ``depth`` or ``points_3d``.
        robot: a built-in robot name, a URDF path or a :class:`Robot`.
        camera, q0, depth, points_3d: the observation; each overrides what the flow carries.
            ``points_3d`` (N, 3) world coordinates take precedence over ``depth`` (H, W) metres.
        mode: ``"full"``, ``"eef"`` or ``"per_step"``.
        q_init: warm start (T, n) for ``full`` mode, e.g. a previous solution; default q0 repeated.
        options: :class:`SolveOptions`; keyword arguments override single fields.

    Returns:
        A :class:`Solution`; check ``ok`` before executing ``q``.
    """
    if not isinstance(flow, Flow):
        raise InvalidInputError(f"flow must be a Flow, got {type(flow).__name__}")
    if mode not in MODES:
        raise InvalidInputError(f"mode must be one of {MODES}, got {mode!r}")
    options = options or SolveOptions()
    if option_overrides:
        try:
            options = SolveOptions(**{**options.__dict__, **option_overrides})
        except TypeError as exc:
            raise InvalidInputError(f"unknown solve option: {exc}") from None
    robot = load_robot(robot)
    camera = camera if camera is not None else flow.camera
    if camera is None:
        raise InvalidInputError("a camera is needed: pass camera= or use a flow that carries one")
    if not isinstance(camera, Camera):
        raise InvalidInputError(f"camera must be a Camera, got {type(camera).__name__}")
    q0 = q0 if q0 is not None else flow.q0
    if q0 is None:
        raise InvalidInputError("the frame-0 joint state is needed: pass q0= or use a flow that carries it")
    q0 = robot.check_configuration(q0, "q0", tol=Q0_TOLERANCE_RAD)
    q0 = np.clip(q0, robot.lower, robot.upper)
    if points_3d is None and depth is None:
        points_3d, depth = flow.points_3d, flow.depth
    if points_3d is not None:
        points_3d = np.asarray(points_3d, dtype=float)
        if points_3d.shape != (flow.n_points, 3):
            raise InvalidInputError(f"points_3d must have shape [{flow.n_points}, 3], got {list(points_3d.shape)}")
    elif depth is not None:
        depth = np.asarray(depth, dtype=float)
        if depth.shape != (camera.height, camera.width):
            raise InvalidInputError(
                f"depth must have shape [{camera.height}, {camera.width}] (the camera's), got {list(depth.shape)}"
            )
    else:
        raise InvalidInputError("lifting needs depth= (frame-0 depth image) or points_3d= (world coordinates)")

    # visibility: a point outside the image cannot be observed
    inside = camera.in_image(flow.uv)
    vis = np.where(inside, flow.visible, 0.0)
    X = lift_points(flow, camera, depth, points_3d)
    kept, removed = filter_points(flow.replace(visible=vis), camera, X, options.point_filter)
    link_of = np.full(flow.n_points, NO_LINK)
    link_of[kept] = assign_points(robot, camera, q0, flow.uv[kept, 0], X[kept], options.assignment)
    removed["no_link"] = int(np.sum(kept & (link_of == NO_LINK)))
    kept &= link_of != NO_LINK
    link_of[~kept] = NO_LINK
    p_link = link_coordinates(robot, q0, X, link_of)  # every assigned point, used in the solve or not
    if options.exclude_links:
        excluded = np.isin(link_of, [robot.link_index(name) for name in options.exclude_links])
        removed["excluded_link"] = int(np.sum(kept & excluded))
        kept &= ~excluded
    if mode == "eef":
        eef = np.isin(link_of, robot.eef_links)
        removed["not_end_effector"] = int(np.sum(kept & ~eef))
        kept &= eef

    problem = _Prepared(robot, camera, flow, vis, q0, kept, link_of, p_link, options, removed)
    failure = problem.precheck(min_points=4 if mode == "eef" else options.min_points)
    if failure:
        return problem.failed(failure, mode)
    if mode == "full":
        return _solve_full(problem, q_init)
    if mode == "eef":
        return _solve_eef(problem)
    return _solve_per_step(problem)


# ------------------------------------------------------------------------------------------ shared state


def robust_loss(s, loss: str, c: float):
    """ρ(s) of a squared residual s (px²): Cauchy c² log(1 + s/c²), pseudo-Huber 2c²(√(1 + s/c²) − 1), or s.

    Works on numpy arrays and CasADi expressions alike.
    """
    symbolic = isinstance(s, (ca.MX, ca.SX, ca.DM))
    log, sqrt = (ca.log, ca.sqrt) if symbolic else (np.log, np.sqrt)
    c2 = c * c
    if loss == "cauchy":
        return c2 * log(1 + s / c2)
    if loss == "huber":
        return 2 * c2 * (sqrt(1 + s / c2) - 1)
    return s


@dataclass
class _Prepared:
    """Filtered, lifted and assigned points plus per-point per-frame weights, ready for any mode."""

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
    weights: np.ndarray = field(init=False)  # (N, T) for frames 1..T

    def __post_init__(self) -> None:
        T = self.flow.horizon
        v = self.vis[:, 1:] * self.kept[:, None]
        link_w = np.zeros((len(self.robot.links), T))
        alpha = self.options.link_balance
        for j in np.unique(self.link_of[self.kept]):
            on_link = self.kept & (self.link_of == j)
            link_w[j] = self.vis[on_link, 1:].mean(axis=0) * float(on_link.sum()) ** -alpha
        self.weights = v * np.where(self.kept[:, None], link_w[np.maximum(self.link_of, 0)], 0.0)

    @property
    def T(self) -> int:
        return self.flow.horizon

    def precheck(self, min_points: int) -> str | None:
        n_kept = int(self.kept.sum())
        if n_kept < min_points:
            return f"too few points on visible links: {n_kept} kept, at least {min_points} needed ({self.removed})"
        seen = self.vis[self.kept, 1:] >= 0.5
        for t in range(self.T):
            if seen[:, t].sum() < min_points:
                return f"too few visible points at frame {t + 1}: {int(seen[:, t].sum())} < {min_points}"
        inside = self.camera.in_image(self.flow.uv[self.kept, 1:])
        outside = 1.0 - inside.mean(axis=0)
        if np.any(outside > self.options.max_outside_fraction):
            t = int(np.argmax(outside)) + 1
            return f"flow leaves the image: {outside.max():.0%} of the kept points are outside at frame {t}"
        return None

    def residuals(self, q: np.ndarray) -> np.ndarray:
        """Per frame robust mean reprojection error (mean of the best 90% visible kept points), (T,)."""
        idx = np.flatnonzero(self.kept)
        uv = project_link_points(self.robot, self.camera, q, self.link_of[idx], self.p_link[idx])  # T, n, 2
        err = np.linalg.norm(uv - self.flow.uv[idx, 1:].transpose(1, 0, 2), axis=-1)
        err = np.sort(np.where(self.vis[idx, 1:].T >= 0.5, err, np.inf), axis=1)  # unseen points sort last
        n_seen = np.sum(np.isfinite(err), axis=1)
        n_best = np.maximum(1, np.ceil(0.9 * n_seen)).astype(int)
        best = np.arange(err.shape[1])[None, :] < n_best[:, None]
        with np.errstate(invalid="ignore"):
            out = np.sum(np.where(best, err, 0.0), axis=1) / n_best
        return np.where(n_seen > 0, out, np.nan)

    def finish(self, q: np.ndarray, solver_ok: bool, status: str, mode: str, stats: dict) -> Solution:
        q = np.clip(q, self.robot.lower, self.robot.upper)  # never outside joint limits
        res = self.residuals(q)
        ok = solver_ok and bool(np.all(np.isfinite(res)))
        if ok and np.nanmax(res) > self.options.max_residual_px:
            t = int(np.nanargmax(res)) + 1
            ok, status = False, f"untrustworthy: residual {np.nanmax(res):.1f} px at frame {t} " \
                                f"exceeds max_residual_px={self.options.max_residual_px}"
        return Solution(ok, status, q, eef_pose(self.robot, q), res, self.kept.copy(), self.link_of.copy(), mode,
                        {**stats, "removed": self.removed, "n_kept": int(self.kept.sum())}, self.q0.copy(),
                        self.p_link.copy())

    def failed(self, status: str, mode: str) -> Solution:
        q = np.tile(self.q0, (self.T, 1))
        eef = np.tile(eef_pose(self.robot, self.q0), (self.T, 1, 1))
        return Solution(False, status, q, eef, np.full(self.T, np.nan), self.kept.copy(), self.link_of.copy(),
                        mode, {"iterations": 0, "solve_time_s": 0.0, "build_time_s": 0.0,
                               "removed": self.removed, "n_kept": int(self.kept.sum())}, self.q0.copy(),
                        self.p_link.copy())


# ------------------------------------------------------------------------------------------ full mode


class HorizonProblem:
    """The parametric multi-horizon NLP for one (robot, T, point budget, options); built once, solved often.

    The point budget is a number of slots per joint (``capacity``): slots are laid out in contiguous blocks,
    one block per joint, so that a slot's joint is structural and gathering a point's joint pose or summing
    derivatives per joint costs nothing. Which points fill the slots, their coordinates, their links within
    the joint, targets and weights are parameters; unused slots carry zero weight.
    """

    def __init__(self, robot: Robot, T: int, capacity: tuple[int, ...], options: SolveOptions):
        t0 = time.perf_counter()
        n, K = robot.n_dof, robot.model.njoints  # joints 0 (the fixed base) .. n
        if len(capacity) != K:
            raise InvalidInputError(f"capacity needs one entry per joint ({K}), got {len(capacity)}")
        self.robot, self.T, self.capacity = robot, T, tuple(int(c) for c in capacity)
        self.budget = budget = sum(self.capacity)
        self._starts = np.concatenate([[0], np.cumsum(self.capacity)[:-1]]).astype(int)
        # joint projection rows: q, P (3x4) -> G (12 x K), G_k = row-major P · oM_k(q); a point is expressed
        # in the frame of its link's joint
        q_s, P_s = ca.SX.sym("q", n), ca.SX.sym("P", 3, 4)
        cols = []
        for R, p in symbolic_joint_poses(robot, q_s):
            G = P_s[:, :3] @ ca.horzcat(R, p) + ca.horzcat(ca.SX.zeros(3, 3), P_s[:, 3])
            cols.append(ca.reshape(G.T, 12, 1))  # row-major 3x4
        G_s = ca.horzcat(*cols)  # 12 x K
        joint_rows = ca.Function("joint_rows", [q_s, P_s], [G_s])
        joint_rows_jac = ca.Function("joint_rows_jac", [q_s, P_s], [ca.jacobian(ca.vec(G_s), q_s)])  # 12K x n
        # per link: its joint, and its placement in that joint's frame (points are moved there once per solve)
        self._joint_of_link = robot.link_joints
        self._link_in_joint = np.stack([robot.model.frames[link.frame_id].placement.homogeneous
                                        for link in robot.links])

        # One point: its joint's projection row g (12), joint-frame coordinates x (4), target uv, weight w.
        # h = [g_0:4·x, g_4:8·x, g_8:12·x], r = h_xy / h_z − uv, cost w ρ(‖r‖²). With J_π = ∂r/∂h (2x3) and
        # a = 2 w ρ'(‖r‖²): ∂cost/∂g = (a J_πᵀ r) ⊗ x, and the Gauss-Newton block in g is (a J_πᵀ J_π) ⊗ (x xᵀ).
        g_s, x_s, uv_s, w_s = ca.SX.sym("g", 12), ca.SX.sym("x", 4), ca.SX.sym("uv", 2), ca.SX.sym("w")
        h = ca.vertcat(ca.dot(g_s[0:4], x_s), ca.dot(g_s[4:8], x_s), ca.fmax(ca.dot(g_s[8:12], x_s), 1e-6))
        r = h[:2] / h[2] - uv_s
        J_pi = ca.vertcat(ca.horzcat(1 / h[2], 0, -h[0] / h[2] ** 2), ca.horzcat(0, 1 / h[2], -h[1] / h[2] ** 2))
        sq = ca.SX.sym("s")
        rho = ca.Function("rho", [sq], [robust_loss(sq, options.loss, options.loss_scale_px)])
        drho = ca.Function("drho", [sq], [ca.gradient(rho(sq), sq)])
        s_sq = ca.sumsqr(r)
        a_s = 2 * w_s * drho(s_sq)
        grad_g = ca.vec(x_s @ (a_s * (J_pi.T @ r)).T)  # 12, ordered (row a of the 3x4, column b): 4a + b
        hess_h = a_s * (J_pi.T @ J_pi)
        iu = [(i, j) for i in range(3) for j in range(i, 3)]
        ju = [(i, j) for i in range(4) for j in range(i, 4)]
        hess_terms = ca.vertcat(*[hess_h[i, j] * x_s[k] * x_s[m] for i, j in iu for k, m in ju])  # 60
        args = [g_s, x_s, uv_s, w_s]
        point_cost = ca.Function("point_cost", args, [w_s * rho(s_sq)]).map(budget)
        point_grad = ca.Function("point_grad", args, [grad_g]).map(budget)
        point_hess = ca.Function("point_hess", args, [hess_terms]).map(budget)
        # chain rule through J_k = ∂g_k/∂q (12 x n) of every joint k, from per-joint sums over its points
        JG_s = ca.SX.sym("JG", 12 * K, n)
        GG_s, HG_s = ca.SX.sym("GG", 12, K), ca.SX.sym("HG", 60, K)
        grad_q = sum(JG_s[12 * k : 12 * (k + 1), :].T @ GG_s[:, k] for k in range(K))
        hess_q = 0
        for k in range(K):
            Hk = ca.SX.zeros(12, 12)
            for idx, ((i, j), (kk, m)) in enumerate((p, q) for p in iu for q in ju):
                val = HG_s[idx, k]
                for (i1, j1), (k1, m1) in {((i, j), (kk, m)), ((j, i), (kk, m)), ((i, j), (m, kk)), ((j, i), (m, kk))}:
                    Hk[4 * i1 + k1, 4 * j1 + m1] = val
            Jk = JG_s[12 * k : 12 * (k + 1), :]
            hess_q += Jk.T @ Hk @ Jk
        chain_grad = ca.Function("chain_grad", [GG_s, JG_s], [grad_q])
        chain_hess = ca.Function("chain_hess", [HG_s, JG_s], [hess_q])

        Q = ca.MX.sym("Q", n, T)
        P = ca.MX.sym("P", 3, 4)
        Xh = ca.MX.sym("X", 4, budget)
        UV = ca.MX.sym("UV", 2, budget * T)
        W = ca.MX.sym("W", 1, budget * T)
        q0, lam = ca.MX.sym("q0", n), ca.MX.sym("lam")
        G_all = joint_rows.map(T)(Q, ca.repmat(P, 1, T))  # 12 x KT
        JG_all = joint_rows_jac.map(T)(Q, ca.repmat(P, 1, T))  # 12K x nT
        used = [k for k in range(K) if self.capacity[k] > 0]

        def spread(G_t: ca.MX) -> ca.MX:
            """Each joint's row copied over its block of slots: (12 x K) -> (12 x budget)."""
            return ca.horzcat(*[ca.repmat(G_t[:, k], 1, self.capacity[k]) for k in used])

        def per_joint(values: ca.MX) -> ca.MX:
            """Sum over each joint's block of slots: (m x budget) -> (m x K)."""
            m = values.shape[0]
            cols = {k: ca.sum2(values[:, self._starts[k] : self._starts[k] + self.capacity[k]]) for k in used}
            return ca.horzcat(*[cols.get(k, ca.MX.zeros(m, 1)) for k in range(K)])

        rows_of = [spread(G_all[:, K * t : K * (t + 1)]) for t in range(T)]  # per t: 12 x budget
        frame = [slice(budget * t, budget * (t + 1)) for t in range(T)]
        pts = [(rows_of[t], Xh, UV[:, frame[t]], W[:, frame[t]]) for t in range(T)]
        data = sum(ca.sum2(point_cost(*pts[t])) for t in range(T))
        dQ = Q - ca.horzcat(q0, Q[:, :-1])
        smooth = lam * ca.sumsqr(dQ)
        params = [P, Xh, UV, W, q0, lam]
        self._param_shapes = [p.shape for p in params]
        x, p_all = ca.vec(Q), ca.vertcat(*[ca.vec(p) for p in params])
        cost = data + smooth
        nlp = {"x": x, "p": p_all, "f": cost}
        if options.max_step is not None:
            nlp["g"] = ca.vec(dQ)
        JG_t = [JG_all[:, n * t : n * (t + 1)] for t in range(T)]
        grad = ca.vertcat(*[chain_grad(per_joint(point_grad(*pts[t])), JG_t[t]) for t in range(T)])
        grad += ca.gradient(smooth, x)
        extra: dict = {"grad_f": ca.Function("nlp_grad_f", [x, p_all], [cost, grad], ["x", "p"], ["f", "grad_f_x"])}
        if options.hessian == "gauss-newton":
            blocks = [chain_hess(per_joint(point_hess(*pts[t])), JG_t[t]) for t in range(T)]
            lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", nlp["g"].numel() if "g" in nlp else 0)
            H = lam_f * (ca.diagcat(*blocks) + ca.hessian(smooth, x)[0])
            extra["hess_lag"] = ca.Function("nlp_hess_l", [x, p_all, lam_f, lam_g], [ca.triu(H)],
                                            ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        opts = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.max_iter": options.max_iter,
            "ipopt.tol": options.tol,
            "ipopt.acceptable_tol": 10 * options.tol,
            "ipopt.acceptable_iter": 1,  # stop at the first acceptable iterate: later ones only polish (< 0.001 mm)
            "ipopt.bound_relax_factor": 0.0,  # joint limits are hard
            "ipopt.mu_strategy": "monotone",
            "ipopt.mu_init": 1e-4,
        }
        if not options.jit:  # CasADi's SX virtual machine: far fewer, cheaper operations than the MX graph
            opts["expand"] = True
            extra = {option: fn.expand() for option, fn in extra.items()}
        else:  # compile the MX graphs to C, cached on disk (their maps stay loops; expanded SX would be unrolled)
            cost_fn = ca.Function("cost", [x, p_all], [cost], ["x", "p"], ["f"])
            fns = [cost_fn, cost_fn.jacobian(), *extra.values()]  # jac_cost: derivatives of the external cost
            loaded, _ = compiled_functions({fn.name(): fn for fn in fns})
            nlp["f"] = loaded["cost"](x, p_all)
            extra = {option: loaded[fn.name()] for option, fn in extra.items()}
        opts.update(extra)
        self.solver = ca.nlpsol("horizon", "ipopt", nlp, opts)
        self.max_step = options.max_step
        self.build_time_s = time.perf_counter() - t0

    def fits(self, counts: np.ndarray) -> bool:
        """Whether points per joint ``counts`` fit in this problem's slots."""
        return bool(np.all(np.asarray(counts) <= self.capacity))

    def solve(self, prep: _Prepared, q_init: np.ndarray) -> tuple[np.ndarray, bool, str, int]:
        robot, T, B = self.robot, self.T, self.budget
        idx = np.flatnonzero(prep.kept)
        joint = self._joint_of_link[prep.link_of[idx]]
        # joint-frame coordinates of the kept points: x_joint = M_link · x_link
        x_joint = np.einsum("nij,nj->ni", self._link_in_joint[prep.link_of[idx]],
                            np.column_stack([prep.p_link[idx], np.ones(len(idx))]))
        # unused slots hold a real point re-expressed in their joint's frame (in front of the camera), weight 0
        data = robot.model.createData()
        pin.forwardKinematics(robot.model, data, pinocchio_configuration(robot, prep.q0))
        X_ref = np.append(link_points_to_world(frame_poses(robot, prep.q0), prep.link_of[idx[:1]],
                                               prep.p_link[idx[:1]])[0], 1.0)
        fill = np.full(B, idx[0])
        Xh = np.empty((4, B))
        real = np.zeros(B, dtype=bool)
        for k, (start, cap) in enumerate(zip(self._starts, self.capacity, strict=True)):
            mine = np.flatnonzero(joint == k)
            fill[start : start + len(mine)] = idx[mine]
            Xh[:, start : start + len(mine)] = x_joint[mine].T
            real[start : start + len(mine)] = True
            Xh[:, start + len(mine) : start + cap] = (np.linalg.inv(data.oMi[k].homogeneous) @ X_ref)[:, None]
        UV = prep.flow.uv[fill, 1:].transpose(2, 1, 0).reshape(2, T * B)  # column t*B + i
        W = prep.weights[fill] * real[:, None]
        W = (W / max(W.sum(), 1e-12)).T.reshape(1, T * B)
        P = prep.camera.K @ np.linalg.inv(prep.camera.T_world_camera)[:3]
        values = [P, Xh, UV, W, prep.q0, prep.options.smoothness]
        p = np.concatenate([np.asarray(v, dtype=float).reshape(s).ravel(order="F")
                            for v, s in zip(values, self._param_shapes, strict=True)])
        lbx, ubx = np.tile(robot.lower, T), np.tile(robot.upper, T)
        args = {"x0": np.clip(q_init, robot.lower, robot.upper).ravel(), "p": p, "lbx": lbx, "ubx": ubx}
        if self.max_step is not None:
            args["lbg"], args["ubg"] = -self.max_step, self.max_step
        res = self.solver(**args)
        st = self.solver.stats()
        q = np.asarray(res["x"]).reshape(T, robot.n_dof)
        return q, bool(st["success"]), str(st["return_status"]), int(st.get("iter_count", 0))


_PROBLEMS: dict[tuple, list[HorizonProblem]] = {}
_SLOT_BLOCK = 8


def slot_capacity(counts: np.ndarray, floor: np.ndarray | None = None) -> tuple[int, ...]:
    """Slots per joint for ``counts`` points per joint: 20 % head-room rounded up to a multiple of 8,
    and at least ``floor`` (the capacity of a problem that did not fit), so capacities only grow."""
    cap = (_SLOT_BLOCK * np.ceil(1.2 * np.asarray(counts) / _SLOT_BLOCK)).astype(int)
    if floor is not None:
        cap = np.maximum(cap, floor)
    return tuple(int(c) for c in cap)


def horizon_problem(robot: Robot, T: int, counts: np.ndarray, options: SolveOptions) -> tuple[HorizonProblem, bool]:
    """The cached problem for this set-up with room for ``counts`` points per joint (the smallest that
    fits), and whether this call built it."""
    key = (id(robot), robot.name, T, options.loss, options.loss_scale_px, options.max_step, options.max_iter,
           options.tol, options.hessian, options.jit)
    cached = _PROBLEMS.setdefault(key, [])
    fitting = [p for p in cached if p.fits(counts)]
    if fitting:
        return min(fitting, key=lambda p: p.budget), False
    floor = np.max([p.capacity for p in cached], axis=0) if cached else None
    problem = HorizonProblem(robot, T, slot_capacity(counts, floor), options)
    cached.append(problem)
    return problem, True


def _solve_full(prep: _Prepared, q_init: np.ndarray | None) -> Solution:
    T, n = prep.T, prep.robot.n_dof
    if q_init is None:
        q_init = np.tile(prep.q0, (T, 1))
    else:
        q_init = np.asarray(q_init, dtype=float)
        if q_init.shape != (T, n) or not np.all(np.isfinite(q_init)):
            raise InvalidInputError(f"q_init must be a finite [{T}, {n}] array, got {list(q_init.shape)}")
    counts = np.bincount(prep.robot.link_joints[prep.link_of[prep.kept]], minlength=prep.robot.model.njoints)
    problem, built = horizon_problem(prep.robot, T, counts, prep.options)
    t0 = time.perf_counter()
    q, success, status, iters = problem.solve(prep, q_init)
    stats = {"iterations": iters, "solve_time_s": time.perf_counter() - t0,
             "build_time_s": problem.build_time_s if built else 0.0}
    if not success:
        status = f"solver failed: {status}"
    return prep.finish(q, success, status if not success else "solved", "full", stats)


# ------------------------------------------------------------------------------------------ eef mode


def _solve_eef(prep: _Prepared) -> Solution:
    robot, cam = prep.robot, prep.camera
    t0 = time.perf_counter()
    T_we0 = eef_pose(robot, prep.q0)
    idx = np.flatnonzero(prep.kept)
    # end-effector-frame coordinates of the kept (end-effector) points
    X = link_points_to_world(frame_poses(robot, prep.q0), prep.link_of[idx], prep.p_link[idx])
    obj = ((X - T_we0[:3, 3]) @ T_we0[:3, :3]).astype(np.float64)
    T_cw = np.linalg.inv(cam.T_world_camera)
    T_ce = T_cw @ T_we0
    rvec, tvec = cv2.Rodrigues(T_ce[:3, :3])[0], T_ce[:3, 3].reshape(3, 1).copy()
    q_prev, qs, spread = prep.q0, [], []
    thr = 3.0 * prep.options.loss_scale_px
    for t in range(1, prep.T + 1):
        seen = prep.vis[idx, t] >= 0.5
        if seen.sum() < 4:
            return prep.failed(f"end-effector points occluded at frame {t}: {int(seen.sum())} visible, "
                               "at least 4 needed", "eef")
        img = prep.flow.uv[idx[seen], t].astype(np.float64)
        ok, rvec_t, tvec_t, inliers = cv2.solvePnPRansac(
            obj[seen], img, cam.K, None, rvec.copy(), tvec.copy(), useExtrinsicGuess=True,
            iterationsCount=100, reprojectionError=thr, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok or inliers is None or len(inliers) < 4:
            return prep.failed(f"end-effector pose estimation (PnP) failed at frame {t}", "eef")
        inl = inliers.ravel()
        rvec_t, tvec_t = cv2.solvePnPRefineLM(obj[seen][inl], img[inl], cam.K, None, rvec_t, tvec_t)
        rvec, tvec = rvec_t, tvec_t
        spread.append(_pnp_position_3sigma(obj[seen][inl], img[inl], cam.K, rvec, tvec))
        if spread[-1] > prep.options.max_pose_uncertainty_m:
            return prep.failed(f"untrustworthy: end-effector position at frame {t} is determined only to "
                               f"{1000 * spread[-1]:.0f} mm (3 sigma) by its {len(inl)} points, more than "
                               f"max_pose_uncertainty_m={prep.options.max_pose_uncertainty_m}", "eef")
        T_ce_t = np.eye(4)
        T_ce_t[:3, :3], T_ce_t[:3, 3] = cv2.Rodrigues(rvec)[0], tvec.ravel()
        q_prev, _ = solve_ik(robot, cam.T_world_camera @ T_ce_t, q_prev)
        qs.append(q_prev)
    stats = {"iterations": prep.T, "solve_time_s": time.perf_counter() - t0, "build_time_s": 0.0,
             "pose_3sigma_m": spread}
    return prep.finish(np.array(qs), True, "solved", "eef", stats)


def _pnp_position_3sigma(obj: np.ndarray, img: np.ndarray, K: np.ndarray, rvec, tvec) -> float:
    """3σ bound (m) of a PnP position estimate along its worst direction: σ² (JᵀJ)⁻¹ with J the reprojection
    Jacobian in (rvec, tvec) and σ the residual RMS (at least 0.3 px)."""
    proj, J = cv2.projectPoints(obj, rvec, tvec, K, None)
    sigma = max(float(np.sqrt(np.mean((proj.reshape(-1, 2) - img) ** 2))), 0.3)
    J = J[:, :6]
    try:
        cov = sigma**2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return float("inf")
    return float(3.0 * np.sqrt(max(np.linalg.eigvalsh(cov[3:, 3:]).max(), 0.0)))


# ------------------------------------------------------------------------------------------ per_step mode


def _solve_per_step(prep: _Prepared) -> Solution:
    robot, opt = prep.robot, prep.options
    t0 = time.perf_counter()
    idx_all = np.flatnonzero(prep.kept)
    q_prev = prep.q0
    qs, n_eval = [], 0
    for t in range(1, prep.T + 1):
        w = prep.weights[idx_all, t - 1]
        idx = idx_all[w > 0]
        w = w[w > 0] / w[w > 0].sum()
        target = prep.flow.uv[idx, t]
        T_prev = eef_pose(robot, q_prev)
        cache: dict[bytes, np.ndarray] = {}

        def joints(x: np.ndarray, T_prev=T_prev, q_prev=q_prev, cache=cache) -> np.ndarray:
            key = x.tobytes()
            if key not in cache:
                T_ee = T_prev.copy()
                T_ee[:3, 3] += x[:3]
                T_ee[:3, :3] = pin.exp3(x[3:]) @ T_prev[:3, :3]
                cache[key] = solve_ik(robot, T_ee, q_prev, max_iter=30, tol=1e-6)[0]
            return cache[key]

        def cost(x: np.ndarray, idx=idx, w=w, target=target) -> float:
            nonlocal n_eval
            n_eval += 1
            uv = project_link_points(robot, prep.camera, joints(x), prep.link_of[idx], prep.p_link[idx])
            s = np.sum((uv - target) ** 2, axis=1)
            return float(np.dot(w, robust_loss(s, opt.loss, opt.loss_scale_px)))

        bounds = [(-0.3, 0.3)] * 3 + [(-1.0, 1.0)] * 3
        res = minimize(cost, np.zeros(6), method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": 100, "eps": 1e-6, "ftol": 1e-12, "gtol": 1e-8})
        q_prev = joints(res.x)
        qs.append(q_prev)
    stats = {"iterations": n_eval, "solve_time_s": time.perf_counter() - t0, "build_time_s": 0.0}
    return prep.finish(np.array(qs), True, "solved", "per_step", stats)
