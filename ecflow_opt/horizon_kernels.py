"""The horizon terms compiled by numba (``jit=True``): forward kinematics, the points' pass and the chain
rule in loops, so that an evaluation costs no Python or numpy overhead per point. The maths is that of
:mod:`ecflow_opt.horizon_terms`, which these kernels are tested against. Importing this module imports numba;
:mod:`ecflow_opt.horizon_problem` does so in a background thread (compilation, about 10 s once per machine,
is cached on disk by numba).
"""

from __future__ import annotations

import numpy as np

from .horizon_terms import MIN_DEPTH_M, HorizonPoints, HorizonTerms
from .kinematics import joint_kind
from .optional import require
from .robot import Robot

numba = require("numba", "jit")
kernel = numba.njit(cache=True, nogil=True)
LOSS_CODES = {"l2": 0, "cauchy": 1, "huber": 2}


@kernel
def _rotation(a, q, R):
    """Rodrigues: R = I + sin q [a]x + (1 − cos q) [a]x² for a unit axis a."""
    s, c1 = np.sin(q), 1.0 - np.cos(q)
    for i in range(3):
        for j in range(3):
            R[i, j] = c1 * a[i] * a[j] + (1.0 - c1 if i == j else 0.0)
    R[0, 1] -= s * a[2]
    R[0, 2] += s * a[1]
    R[1, 0] += s * a[2]
    R[1, 2] -= s * a[0]
    R[2, 0] -= s * a[1]
    R[2, 1] += s * a[0]


@kernel
def joint_poses(q, parent, placement, axis, prismatic, idx_v, oM, xi):
    """World poses oM (T, K, 4, 4) of the joints, oM_k = oM_parent · M_k · X_k(q), and the spatial twists
    xi (T, n, 6) = (v, ω) of the velocity coordinates: ω = R_k a, v = p_k × ω (revolute), (R_k a, 0)
    (prismatic)."""
    T, K = q.shape[0], parent.shape[0]
    R, local = np.empty((3, 3)), np.empty((4, 4))
    for t in range(T):
        oM[t, 0] = np.eye(4)
        for k in range(1, K):
            a, qk, j = axis[k], q[t, idx_v[k]], idx_v[k]
            local[:] = placement[k]
            if prismatic[k]:
                for r in range(3):
                    local[r, 3] += qk * (placement[k, r, 0] * a[0] + placement[k, r, 1] * a[1]
                                         + placement[k, r, 2] * a[2])
            else:
                _rotation(a, qk, R)
                for r in range(3):
                    for c in range(3):
                        local[r, c] = placement[k, r, 0] * R[0, c] + placement[k, r, 1] * R[1, c] \
                            + placement[k, r, 2] * R[2, c]
            oM[t, k] = oM[t, parent[k]] @ local
            w = np.empty(3)
            for r in range(3):
                w[r] = oM[t, k, r, 0] * a[0] + oM[t, k, r, 1] * a[1] + oM[t, k, r, 2] * a[2]
            p = oM[t, k, :3, 3]
            if prismatic[k]:
                xi[t, j, :3], xi[t, j, 3:] = w, 0.0
            else:
                xi[t, j, 0] = p[1] * w[2] - p[2] * w[1]
                xi[t, j, 1] = p[2] * w[0] - p[0] * w[2]
                xi[t, j, 2] = p[0] * w[1] - p[1] * w[0]
                xi[t, j, 3:] = w


@kernel
def _twist_rows(P, xi_t, PH):
    """P · ξ̂_j (3x4) for every velocity coordinate j at one frame, ξ̂ = [[ω]×, v; 0, 0]."""
    for j in range(xi_t.shape[0]):
        v0, v1, v2, w0, w1, w2 = xi_t[j]
        for r in range(3):
            p0, p1, p2 = P[r, 0], P[r, 1], P[r, 2]
            PH[j, r, 0] = p1 * w2 - p2 * w1
            PH[j, r, 1] = p2 * w0 - p0 * w2
            PH[j, r, 2] = p0 * w1 - p1 * w0
            PH[j, r, 3] = p0 * v0 + p1 * v1 + p2 * v2


@kernel
def _joint_rows(P, PH, M, support_k, G, dG):
    """G = P · M (3x4) and ∂G/∂q_j = P · ξ̂_j · M (12 x n, rows 4r + c) for a joint of pose M."""
    for r in range(3):
        for c in range(4):
            G[r, c] = P[r, 0] * M[0, c] + P[r, 1] * M[1, c] + P[r, 2] * M[2, c] + P[r, 3] * M[3, c]
            for j in range(PH.shape[0]):
                dG[4 * r + c, j] = support_k[j] * (PH[j, r, 0] * M[0, c] + PH[j, r, 1] * M[1, c]
                                                   + PH[j, r, 2] * M[2, c] + PH[j, r, 3] * M[3, c])


@kernel
def _loss(s, loss, c2):
    """(ρ(s), ρ'(s)) of :func:`ecflow_opt.losses.robust_loss`."""
    if loss == 1:
        return c2 * np.log(1.0 + s / c2), 1.0 / (1.0 + s / c2)
    if loss == 2:
        root = np.sqrt(1.0 + s / c2)
        return 2.0 * c2 * (root - 1.0), 1.0 / root
    return s, 1.0


@kernel
def _points(G, x, uv_t, w_t, start, stop, loss, c2, sq_t, gg, C):
    """One joint's points at one frame: their cost; ∂cost/∂G summed into gg (12) and the Gauss-Newton
    factors Σ coef_e x xᵀ into C (4, 4, 4) (upper triangles), coef = α (1, −u, −v, u² + v²)."""
    cost = 0.0
    gg[:] = 0.0
    C[:] = 0.0
    for i in range(start, stop):
        x0, x1, x2, x3 = x[i, 0], x[i, 1], x[i, 2], x[i, 3]
        z = max(G[2, 0] * x0 + G[2, 1] * x1 + G[2, 2] * x2 + G[2, 3] * x3, MIN_DEPTH_M)
        u = (G[0, 0] * x0 + G[0, 1] * x1 + G[0, 2] * x2 + G[0, 3] * x3) / z
        v = (G[1, 0] * x0 + G[1, 1] * x1 + G[1, 2] * x2 + G[1, 3] * x3) / z
        ru, rv = u - uv_t[i, 0], v - uv_t[i, 1]
        s = ru * ru + rv * rv
        sq_t[i] = s
        rho, drho = _loss(s, loss, c2)
        cost += w_t[i] * rho
        a = 2.0 * w_t[i] * drho
        g0, g1 = a * ru / z, a * rv / z
        g2 = -(g0 * u + g1 * v)
        al = a / (z * z)
        coef = (al, -al * u, -al * v, al * (u * u + v * v))
        xs = (x0, x1, x2, x3)
        for b in range(4):
            gg[b] += g0 * xs[b]
            gg[4 + b] += g1 * xs[b]
            gg[8 + b] += g2 * xs[b]
            for d in range(b, 4):
                xx = xs[b] * xs[d]
                for e in range(4):
                    C[e, b, d] += coef[e] * xx
    return cost


@kernel
def _chain(C, gg, dG, H, HJ, grad_t, hess_t):
    """grad_t += ∂Gᵀ gg and hess_t += ∂Gᵀ H ∂G, H = [[C0, 0, C1], [0, C0, C2], [C1, C2, C3]] (blocks of 4)."""
    for e in range(4):
        for b in range(4):
            for d in range(b):
                C[e, b, d] = C[e, d, b]
    H[:] = 0.0
    H[0:4, 0:4] = C[0]
    H[4:8, 4:8] = C[0]
    H[0:4, 8:12] = C[1]
    H[8:12, 0:4] = C[1]
    H[4:8, 8:12] = C[2]
    H[8:12, 4:8] = C[2]
    H[8:12, 8:12] = C[3]
    n = dG.shape[1]
    for j in range(n):
        acc = 0.0
        for r in range(12):
            acc += dG[r, j] * gg[r]
        grad_t[j] += acc
        for r in range(12):
            acc = 0.0
            for c in range(12):
                acc += H[r, c] * dG[c, j]
            HJ[r, j] = acc
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for r in range(12):
                acc += dG[r, i] * HJ[r, j]
            hess_t[i, j] += acc


@kernel
def _smoothness(q, q0, lam, grad):
    """λ Σ_t ‖q_t − q_{t−1}‖², its gradient added into grad."""
    cost = 0.0
    for t in range(q.shape[0]):
        for j in range(q.shape[1]):
            d = q[t, j] - (q0[j] if t == 0 else q[t - 1, j])
            cost += lam * d * d
            grad[t, j] += 2.0 * lam * d
            if t > 0:
                grad[t - 1, j] -= 2.0 * lam * d
    return cost


@kernel
def evaluate(q, q0, lam, P, oM, xi, support, x, uv, w, segments, loss, c2, grad, hess, sq):
    """Cost; gradient (T, n), Gauss-Newton blocks (T, n, n) and squared residuals (T, M) into ``grad``,
    ``hess`` and ``sq``."""
    T, n = q.shape
    grad[:] = 0.0
    hess[:] = 0.0
    G, dG, H, HJ = np.empty((3, 4)), np.empty((12, n)), np.empty((12, 12)), np.empty((12, n))
    gg, C, PH = np.empty(12), np.empty((4, 4, 4)), np.empty((n, 3, 4))
    cost = 0.0
    for t in range(T):
        _twist_rows(P, xi[t], PH)
        for si in range(segments.shape[0]):
            k, start, stop = segments[si, 0], segments[si, 1], segments[si, 2]
            _joint_rows(P, PH, oM[t, k], support[k], G, dG)
            cost += _points(G, x, uv[t], w[t], start, stop, loss, c2, sq[t], gg, C)
            _chain(C, gg, dG, H, HJ, grad[t], hess[t])
    return cost + _smoothness(q, q0, lam, grad)


class CompiledHorizonTerms(HorizonTerms):
    """:class:`HorizonTerms` whose pass runs in the kernels: one pass gives cost, gradient and Hessian."""

    def __init__(self, robot: Robot, T: int, loss: str, loss_scale_px: float):
        super().__init__(robot, T, loss, loss_scale_px)
        model = robot.model
        kinds = [("fixed", np.zeros(3))] + [joint_kind(model.joints[k]) for k in range(1, self.K)]
        self._fk_args = (np.array([max(model.parents[k], 0) for k in range(self.K)], dtype=np.int64),
                         np.stack([model.jointPlacements[k].homogeneous for k in range(self.K)]),
                         np.stack([axis for _, axis in kinds]).astype(float),
                         np.array([kind == "prismatic" for kind, _ in kinds]),
                         np.array([max(model.joints[k].idx_v, 0) for k in range(self.K)], dtype=np.int64))
        self._grad_buf, self._hess_buf = np.empty((T, self.n)), np.empty((T, self.n, self.n))

    def load(self, pts: HorizonPoints, q0: np.ndarray, smoothness: float) -> None:
        super().load(pts, q0, smoothness)
        self._segments = np.array(pts.segments, dtype=np.int64).reshape(-1, 3)
        self._s_buf = np.empty((self.T, len(pts.x)))

    def _at(self, q: np.ndarray) -> None:
        key = q.tobytes()
        if key == self._key:
            return
        self._key, pts = key, self._pts
        oM, xi = np.empty((self.T, self.K, 4, 4)), np.empty((self.T, self.n, 6))
        joint_poses(q, *self._fk_args, oM, xi)
        self._cost = evaluate(q, self.q0, self.lam, pts.P, oM, xi, self._support, pts.x, pts.uv, pts.w,
                              self._segments, LOSS_CODES[self.loss], self.c * self.c,
                              self._grad_buf, self._hess_buf, self._s_buf)
        self._grad, self._hess, self._s = self._grad_buf, self._hess_buf, self._s_buf


def warm() -> None:
    """Run the kernels once on a one-point problem: compiles them, or loads them from numba's cache."""
    from .robot_loading import load_robot

    robot = load_robot("franka")
    terms = CompiledHorizonTerms(robot, 1, "cauchy", 2.0)
    x = np.array([[0.0, 0.0, 0.1, 1.0]])
    terms.load(HorizonPoints(x=x, uv=np.zeros((1, 1, 2)), w=np.ones((1, 1)), segments=[(robot.model.njoints - 1, 0, 1)],
                             P=np.eye(3, 4), order=np.zeros(1, dtype=int)), np.zeros(robot.n_dof), 1e-3)
    terms.hessian(np.zeros((1, robot.n_dof)))
