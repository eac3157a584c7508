"""The multi-horizon NLP of ``full`` mode as one CasADi graph (``backend="symbolic"``): the reference formulation,
the exact Hessian, and C code generation; :mod:`ecflow_opt.horizon_problem` is the faster default.

    min_{q_1..q_T}  Σ_t Σ_i w_{i,t} ρ(‖π(P · T_{j(i)}(q_t) · p_i) − uv_{i,t}‖²) / Σ w
                    + λ Σ_t ‖q_t − q_{t−1}‖²        s.t.  q_min ≤ q_t ≤ q_max  (and |q_t − q_{t−1}| ≤ Δ),

with p_i a point's link-frame coordinates at q_0, P = K [R_cw | t_cw] the camera, ρ a robust loss
(:mod:`ecflow_opt.losses`) and w_{i,t} the weights of :class:`~ecflow_opt.prepared.PreparedPoints`. IPOPT
solves it through CasADi with an exact gradient and, by default, the Gauss-Newton Hessian Σ 2 w ρ'(s) JᵀJ
(positive semi-definite; ``hessian="exact"`` gives CasADi's exact Hessian). Both are written through the joints'
3x4 projection matrices G_k = P · oM_k(q_t): a point i on joint k projects as G_k [x_i; 1], x_i its coordinates
in the joint frame, so per-point derivatives are summed per joint and then chained through ∂G_k/∂q.

The symbolic problem is cached per (robot, T, slots per joint, options): camera, points, targets, weights and
which point sits in which slot are parameters. Slot capacities carry 20 % head-room and only grow, so after a
few calls one problem serves every flow.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import pinocchio as pin

from .compiled import compiled_functions
from .errors import InvalidInputError
from .horizon_terms import MIN_DEPTH_M, WEIGHT_FLOOR
from .kinematics import frame_poses, pinocchio_configuration, symbolic_joint_poses
from .losses import robust_loss
from .points import link_points_to_world
from .prepared import PreparedPoints
from .robot import Robot
from .solve_options import SolveOptions, ipopt_options

SLOT_BLOCK = 8  # slot capacities are multiples of this
SLOT_HEADROOM = 1.2  # capacity per joint = 1.2 x the points it has, so similar flows reuse a problem

# upper-triangle index pairs of the 3x3 projection Hessian and of the 4x4 point outer product
_IU = [(i, j) for i in range(3) for j in range(i, 3)]
_JU = [(i, j) for i in range(4) for j in range(i, 4)]


def _joint_row_functions(robot: Robot) -> tuple[ca.Function, ca.Function]:
    """q, P (3x4) -> G (12 x K), G_k = row-major P · oM_k(q), and its Jacobian (12K x n)."""
    q_s, P_s = ca.SX.sym("q", robot.n_dof), ca.SX.sym("P", 3, 4)
    cols = []
    for R, p in symbolic_joint_poses(robot, q_s):
        G = P_s[:, :3] @ ca.horzcat(R, p) + ca.horzcat(ca.SX.zeros(3, 3), P_s[:, 3])
        cols.append(ca.reshape(G.T, 12, 1))  # row-major 3x4
    G_s = ca.horzcat(*cols)
    return (ca.Function("joint_rows", [q_s, P_s], [G_s]),
            ca.Function("joint_rows_jac", [q_s, P_s], [ca.jacobian(ca.vec(G_s), q_s)]))


def _point_functions(options: SolveOptions, budget: int) -> tuple[ca.Function, ca.Function, ca.Function]:
    """Per point (mapped over ``budget`` slots): cost, gradient in g and Gauss-Newton terms in g.

    One point: its joint's projection row g (12), joint-frame coordinates x (4), target uv, weight w.
    h = [g_0:4·x, g_4:8·x, g_8:12·x], r = h_xy / h_z − uv, cost w ρ(‖r‖²). With J_π = ∂r/∂h (2x3) and
    a = 2 w ρ'(‖r‖²): ∂cost/∂g = (a J_πᵀ r) ⊗ x, and the Gauss-Newton block in g is (a J_πᵀ J_π) ⊗ (x xᵀ).
    """
    g_s, x_s, uv_s, w_s = ca.SX.sym("g", 12), ca.SX.sym("x", 4), ca.SX.sym("uv", 2), ca.SX.sym("w")
    h = ca.vertcat(ca.dot(g_s[0:4], x_s), ca.dot(g_s[4:8], x_s), ca.fmax(ca.dot(g_s[8:12], x_s), MIN_DEPTH_M))
    r = h[:2] / h[2] - uv_s
    J_pi = ca.vertcat(ca.horzcat(1 / h[2], 0, -h[0] / h[2] ** 2), ca.horzcat(0, 1 / h[2], -h[1] / h[2] ** 2))
    sq = ca.SX.sym("s")
    rho = ca.Function("rho", [sq], [robust_loss(sq, options.loss, options.loss_scale_px)])
    drho = ca.Function("drho", [sq], [ca.gradient(rho(sq), sq)])
    s_sq = ca.sumsqr(r)
    a_s = 2 * w_s * drho(s_sq)
    grad_g = ca.vec(x_s @ (a_s * (J_pi.T @ r)).T)  # 12, ordered (row a of the 3x4, column b): 4a + b
    hess_h = a_s * (J_pi.T @ J_pi)
    hess_terms = ca.vertcat(*[hess_h[i, j] * x_s[k] * x_s[m] for i, j in _IU for k, m in _JU])  # 60
    args = [g_s, x_s, uv_s, w_s]
    return (ca.Function("point_cost", args, [w_s * rho(s_sq)]).map(budget),
            ca.Function("point_grad", args, [grad_g]).map(budget),
            ca.Function("point_hess", args, [hess_terms]).map(budget))


def _chain_functions(K: int, n: int) -> tuple[ca.Function, ca.Function]:
    """The chain rule through J_k = ∂g_k/∂q (12 x n) of every joint k, from per-joint sums over its points:
    gradient Σ_k J_kᵀ ∂cost/∂g_k and Gauss-Newton Hessian Σ_k J_kᵀ H_k J_k."""
    JG_s = ca.SX.sym("JG", 12 * K, n)
    GG_s, HG_s = ca.SX.sym("GG", 12, K), ca.SX.sym("HG", 60, K)
    grad_q = sum(JG_s[12 * k : 12 * (k + 1), :].T @ GG_s[:, k] for k in range(K))
    hess_q = 0
    for k in range(K):
        Hk = ca.SX.zeros(12, 12)
        for idx, ((i, j), (kk, m)) in enumerate((p, q) for p in _IU for q in _JU):
            val = HG_s[idx, k]
            for (i1, j1), (k1, m1) in {((i, j), (kk, m)), ((j, i), (kk, m)), ((i, j), (m, kk)), ((j, i), (m, kk))}:
                Hk[4 * i1 + k1, 4 * j1 + m1] = val
        Jk = JG_s[12 * k : 12 * (k + 1), :]
        hess_q += Jk.T @ Hk @ Jk
    return ca.Function("chain_grad", [GG_s, JG_s], [grad_q]), ca.Function("chain_hess", [HG_s, JG_s], [hess_q])


class SymbolicHorizonProblem:
    """The parametric multi-horizon NLP for one (robot, T, point budget, options); built once, solved often.

    The point budget is a number of slots per joint (``capacity``): slots are laid out in contiguous blocks,
    one block per joint, so that a slot's joint is structural and gathering a point's joint pose or summing
    derivatives per joint costs nothing. Which points fill the slots, their coordinates, their links within
    the joint, targets and weights are parameters; unused slots carry zero weight.
    """

    def __init__(self, robot: Robot, T: int, capacity: tuple[int, ...], options: SolveOptions):
        t0 = time.perf_counter()
        K = robot.model.njoints  # joints 0 (the fixed base) .. n
        if len(capacity) != K:
            raise InvalidInputError(f"capacity needs one entry per joint ({K}), got {len(capacity)}")
        self.robot, self.T, self.capacity = robot, T, tuple(int(c) for c in capacity)
        self.budget = sum(self.capacity)
        self._starts = np.concatenate([[0], np.cumsum(self.capacity)[:-1]]).astype(int)
        # per link: its joint, and its placement in that joint's frame (points are moved there once per solve)
        self._joint_of_link = robot.link_joints
        self._link_in_joint = robot.link_in_joint
        nlp, extra = self._nlp(options)
        opts = ipopt_options(options)
        if not options.jit:  # CasADi's SX virtual machine: far fewer, cheaper operations than the MX graph
            opts["expand"] = True
            extra = {option: fn.expand() for option, fn in extra.items()}
        else:  # compile the MX graphs to C, cached on disk (their maps stay loops; expanded SX would be unrolled)
            cost_fn = ca.Function("cost", [nlp["x"], nlp["p"]], [nlp["f"]], ["x", "p"], ["f"])
            fns = [cost_fn, cost_fn.jacobian(), *extra.values()]  # jac_cost: derivatives of the external cost
            loaded, _ = compiled_functions({fn.name(): fn for fn in fns})
            nlp["f"] = loaded["cost"](nlp["x"], nlp["p"])
            extra = {option: loaded[fn.name()] for option, fn in extra.items()}
        opts.update(extra)
        self.solver = ca.nlpsol("horizon", "ipopt", nlp, opts)
        self.max_step = options.max_step
        self.build_time_s = time.perf_counter() - t0

    def _spread(self, G_t: ca.MX) -> ca.MX:
        """Each joint's row copied over its block of slots: (12 x K) -> (12 x budget)."""
        return ca.horzcat(*[ca.repmat(G_t[:, k], 1, cap) for k, cap in enumerate(self.capacity) if cap > 0])

    def _per_joint(self, values: ca.MX) -> ca.MX:
        """Sum over each joint's block of slots: (m x budget) -> (m x K)."""
        m = values.shape[0]
        return ca.horzcat(*[ca.sum2(values[:, start : start + cap]) if cap > 0 else ca.MX.zeros(m, 1)
                            for start, cap in zip(self._starts, self.capacity, strict=True)])

    def _nlp(self, options: SolveOptions) -> tuple[dict, dict]:
        """The NLP (x, p, f[, g]) and the derivative functions handed to IPOPT (gradient, Hessian)."""
        robot, T, budget = self.robot, self.T, self.budget
        n, K = robot.n_dof, robot.model.njoints
        joint_rows, joint_rows_jac = _joint_row_functions(robot)
        point_cost, point_grad, point_hess = _point_functions(options, budget)
        chain_grad, chain_hess = _chain_functions(K, n)
        Q, P = ca.MX.sym("Q", n, T), ca.MX.sym("P", 3, 4)
        Xh, UV, W = ca.MX.sym("X", 4, budget), ca.MX.sym("UV", 2, budget * T), ca.MX.sym("W", 1, budget * T)
        q0, lam = ca.MX.sym("q0", n), ca.MX.sym("lam")
        G_all = joint_rows.map(T)(Q, ca.repmat(P, 1, T))  # 12 x KT
        JG_all = joint_rows_jac.map(T)(Q, ca.repmat(P, 1, T))  # 12K x nT
        frame = [slice(budget * t, budget * (t + 1)) for t in range(T)]
        pts = [(self._spread(G_all[:, K * t : K * (t + 1)]), Xh, UV[:, frame[t]], W[:, frame[t]]) for t in range(T)]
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
        grad = ca.vertcat(*[chain_grad(self._per_joint(point_grad(*pts[t])), JG_t[t]) for t in range(T)])
        grad += ca.gradient(smooth, x)
        extra: dict = {"grad_f": ca.Function("nlp_grad_f", [x, p_all], [cost, grad], ["x", "p"], ["f", "grad_f_x"])}
        if options.hessian == "gauss-newton":
            blocks = [chain_hess(self._per_joint(point_hess(*pts[t])), JG_t[t]) for t in range(T)]
            lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", nlp["g"].numel() if "g" in nlp else 0)
            H = lam_f * (ca.diagcat(*blocks) + ca.hessian(smooth, x)[0])
            extra["hess_lag"] = ca.Function("nlp_hess_l", [x, p_all, lam_f, lam_g], [ca.triu(H)],
                                            ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        return nlp, extra

    def fits(self, counts: np.ndarray) -> bool:
        """Whether points per joint ``counts`` fit in this problem's slots."""
        return bool(np.all(np.asarray(counts) <= self.capacity))

    def _slots(self, prep: PreparedPoints) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Which point fills each slot, its joint-frame coordinates (4 x budget), and whether it is real.

        Unused slots hold a real point re-expressed in their joint's frame (in front of the camera), weight 0."""
        robot, B = self.robot, self.budget
        idx = np.flatnonzero(prep.kept)
        joint = self._joint_of_link[prep.link_of[idx]]
        x_joint = np.einsum("nij,nj->ni", self._link_in_joint[prep.link_of[idx]],
                            np.column_stack([prep.p_link[idx], np.ones(len(idx))]))  # x_joint = M_link · x_link
        data = robot.model.createData()
        pin.forwardKinematics(robot.model, data, pinocchio_configuration(robot, prep.q0))
        X_ref = np.append(link_points_to_world(frame_poses(robot, prep.q0), prep.link_of[idx[:1]],
                                               prep.p_link[idx[:1]])[0], 1.0)
        fill, Xh, real = np.full(B, idx[0]), np.empty((4, B)), np.zeros(B, dtype=bool)
        for k, (start, cap) in enumerate(zip(self._starts, self.capacity, strict=True)):
            mine = np.flatnonzero(joint == k)
            fill[start : start + len(mine)] = idx[mine]
            Xh[:, start : start + len(mine)] = x_joint[mine].T
            real[start : start + len(mine)] = True
            Xh[:, start + len(mine) : start + cap] = (np.linalg.inv(data.oMi[k].homogeneous) @ X_ref)[:, None]
        return fill, Xh, real

    def solve(self, prep: PreparedPoints, q_init: np.ndarray) -> tuple[np.ndarray, bool, str, int, None]:
        """Solve for ``prep``'s points from ``q_init`` (T, n); returns (q, success, IPOPT status, iterations,
        None: no point errors, the plan's residuals are projected afterwards)."""
        robot, T, B = self.robot, self.T, self.budget
        fill, Xh, real = self._slots(prep)
        UV = prep.flow.uv[fill, 1:].transpose(2, 1, 0).reshape(2, T * B)  # column t*B + i
        W = prep.weights[fill] * real[:, None]
        W = (W / max(W.sum(), WEIGHT_FLOOR)).T.reshape(1, T * B)
        P = prep.camera.projection_matrix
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
        return q, bool(st["success"]), str(st["return_status"]), int(st.get("iter_count", 0)), None


_PROBLEMS: dict[tuple, SymbolicHorizonProblem] = {}


def slot_capacity(counts: np.ndarray, floor: np.ndarray | None = None) -> tuple[int, ...]:
    """Slots per joint for ``counts`` points per joint: 20 % head-room rounded up to a multiple of 8,
    and at least ``floor`` (the capacity of a problem that did not fit), so capacities only grow."""
    cap = (SLOT_BLOCK * np.ceil(SLOT_HEADROOM * np.asarray(counts) / SLOT_BLOCK)).astype(int)
    if floor is not None:
        cap = np.maximum(cap, floor)
    return tuple(int(c) for c in cap)


def symbolic_problem(robot: Robot, T: int, counts: np.ndarray,
                     options: SolveOptions) -> tuple[SymbolicHorizonProblem, bool]:
    """The cached problem for this set-up with room for ``counts`` points per joint, and whether this call
    built it. One problem is kept per set-up: a new one has room for every count the last had (its capacity is
    at least the last one's), so it replaces it. Each holds its solver (a robosuite worker kept two, 50-130 MB
    apart, and its peak passed 1.5 GB)."""
    key = (id(robot), robot.name, T, options.loss, options.loss_scale_px, options.max_step, options.max_iter,
           options.tol, options.hessian, options.jit)
    cached = _PROBLEMS.get(key)
    if cached is not None and cached.fits(counts):
        return cached, False
    floor = cached.capacity if cached is not None else None
    problem = SymbolicHorizonProblem(robot, T, slot_capacity(counts, floor), options)
    _PROBLEMS[key] = problem
    return problem, True
