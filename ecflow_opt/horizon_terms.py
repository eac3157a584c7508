"""The multi-horizon NLP's data term, its gradient and Gauss-Newton Hessian, evaluated numerically per point.

A kept point i on joint k projects at frame t as h = G_{t,k} x_i, with G_{t,k} = P · oM_k(q_t) (3x4) and
x_i its homogeneous joint-frame coordinates; r = h_xy / h_z − uv_{i,t}, s = ‖r‖², cost w ρ(s). With
z = h_z, (u, v) = h_xy / z, a = 2 w ρ'(s) and J_π = ∂r/∂h:

    ∂cost/∂h = a J_πᵀ r = (a r_u / z, a r_v / z, −a (r_u u + r_v v) / z)
    Gauss-Newton in h:  a J_πᵀ J_π = α [[1, 0, −u], [0, 1, −v], [−u, −v, u² + v²]],  α = a / z²

The free-space hinge k max(0, z − zmax)² (:mod:`ecflow_opt.free_space`) adds 2 k e to ∂cost/∂h_z and 2 k to
its h_z h_z entry where its excess e = z − zmax > 0.

Both are summed per (frame, joint) in the space of G (∂/∂G = ∂/∂h ⊗ xᵀ, the Hessian (a J_πᵀJ_π) ⊗ x xᵀ),
one small matrix product per joint, then chained once through ∂G_{t,k}/∂q_t (12 x n): per evaluation the work
on points is a few dozen flops each, the chain rule scales with joints. The points of each joint are
contiguous (sorted once per solve), so no padding, no slots. One pass serves the cost, the gradient and the
Hessian at one q (IPOPT asks for them at the same iterate): results are cached per q.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import joint_kind
from .losses import robust_loss, robust_loss_slope
from .robot import Robot

MIN_DEPTH_M = 1e-6  # the projection's depth is clamped here (a point behind the camera has weight 0 anyway)
WEIGHT_FLOOR = 1e-12  # weights are normalised by max(Σw, this)


def _gauss_newton_layout() -> np.ndarray:
    """Indices (12, 12) that lay the Gauss-Newton factors C_e = Σ coef_e x xᵀ (4 x 4 each, e = 0..3, flat
    at 16 e + 4 b + d, 64 for zero) out as the Hessian in G's space, rows and columns 4 r + c:
    [[C0, 0, C1], [0, C0, C2], [C1, C2, C3]] (see the module docstring)."""
    blocks = [[0, None, 1], [None, 0, 2], [1, 2, 3]]
    out = np.full((12, 12), 64)
    for r in range(3):
        for c in range(3):
            if blocks[r][c] is not None:
                out[4 * r : 4 * r + 4, 4 * c : 4 * c + 4] = 16 * blocks[r][c] + np.arange(16).reshape(4, 4)
    return out


_GN_LAYOUT = _gauss_newton_layout()


def _joint_factors(robot: Robot) -> tuple[np.ndarray, ...]:
    """Each joint's local transform M_k X_k(q) written A_k + sin q B_k + (1 − cos q) C_k + q D_k (K, 4, 4 each):
    A = M (joint at zero), B = M [a]×, C = M [a]×² (revolute and continuous, Rodrigues), D = M a in the
    translation (prismatic)."""
    model = robot.model
    K = model.njoints
    A = np.stack([model.jointPlacements[k].homogeneous for k in range(K)])
    B, C, D = np.zeros((K, 4, 4)), np.zeros((K, 4, 4)), np.zeros((K, 4, 4))
    axes = np.zeros((K, 3))
    for k in range(1, K):
        kind, a = joint_kind(model.joints[k])
        axes[k] = a
        if kind == "prismatic":
            D[k, :3, 3] = A[k, :3, :3] @ a
        else:
            ax = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            B[k, :3, :3], C[k, :3, :3] = A[k, :3, :3] @ ax, A[k, :3, :3] @ ax @ ax
    return A, B, C, D, axes


def _support_mask(robot: Robot) -> np.ndarray:
    """(K, n): whether velocity coordinate j moves joint k (j lies on k's path from the base)."""
    model = robot.model
    mask = np.zeros((model.njoints, model.nv))
    for k in range(model.njoints):
        for j in model.supports[k]:
            if j > 0:
                joint = model.joints[j]
                mask[k, joint.idx_v : joint.idx_v + joint.nv] = 1.0
    return mask


def _hat(xi: np.ndarray) -> np.ndarray:
    """Spatial twists (..., 6) = (v, ω) as 4x4 matrices [[ω]×, v; 0, 0] (..., 4, 4)."""
    v, w = xi[..., :3], xi[..., 3:]
    out = np.zeros((*xi.shape[:-1], 4, 4))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    out[..., :3, 3] = v
    return out


@dataclass
class HorizonPoints:
    """One solve's points, sorted by joint: x (M, 4) joint-frame coordinates, uv (T, M, 2) targets,
    w (T, M) normalised weights, segments (joint, start, stop) of the joints that have points, the camera
    P (3x4), order: the sorted points' positions among the kept points, and the free-space hinge's bounds
    zmax (T, M), m, and weights k (T, M) (:mod:`ecflow_opt.free_space`; none by default: +inf and 0)."""

    x: np.ndarray
    uv: np.ndarray
    w: np.ndarray
    segments: list[tuple[int, int, int]]
    P: np.ndarray
    order: np.ndarray
    zmax: np.ndarray | None = None
    k: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.zmax is None:
            self.zmax, self.k = np.full(self.w.shape, np.inf), np.zeros(self.w.shape)


class HorizonTerms:
    """Cost, gradient and Gauss-Newton Hessian of the data term for one robot and horizon, plus the
    smoothness λ Σ_t ‖q_t − q_{t−1}‖²; ``load`` sets a solve's points, q0 and λ."""

    compiled = False  # the numba terms (:mod:`ecflow_opt.horizon_kernels`) say True

    def __init__(self, robot: Robot, T: int, loss: str, loss_scale_px: float):
        self.robot, self.T, self.n, self.K = robot, T, robot.n_dof, robot.model.njoints
        self.loss, self.c = loss, loss_scale_px
        self._support = _support_mask(robot)
        self._factors = _joint_factors(robot)
        model = robot.model
        self._parent = [max(model.parents[k], 0) for k in range(self.K)]
        self._coord = np.array([max(model.joints[k].idx_v, 0) for k in range(self.K)])  # joint k's coordinate
        self._prismatic = np.any(self._factors[3] != 0.0, axis=(1, 2))
        self._pts: HorizonPoints | None = None
        self._key: bytes | None = None

    def load(self, pts: HorizonPoints, q0: np.ndarray, smoothness: float) -> None:
        self._pts, self.q0, self.lam = pts, np.asarray(q0, dtype=float), float(smoothness)
        self._xT = np.ascontiguousarray(pts.x.T)  # (4, M)
        self._uvT = np.ascontiguousarray(pts.uv.transpose(2, 0, 1))  # (2, T, M)
        self._layout(pts)
        self._key = None

    def _layout(self, pts: HorizonPoints) -> None:
        """The points laid out for this class's pass (the compiled terms lay them out for their kernels)."""
        self._xx = (pts.x[:, :, None] * pts.x[:, None, :]).reshape(len(pts.x), 16)  # x xᵀ per point
        self._segment_joints = np.array([k for k, _, _ in pts.segments], dtype=int)
        self._segment_support = self._support[self._segment_joints]  # (S, n), read every pass
        self._x_by_segment = np.zeros((len(pts.x), 4 * len(pts.segments)))  # x_i in its segment's 4 columns
        for s, (_, a, b) in enumerate(pts.segments):
            self._x_by_segment[a:b, 4 * s : 4 * s + 4] = pts.x[a:b]

    # -- one pass ------------------------------------------------------------------------------------------
    def _at(self, q: np.ndarray) -> None:
        """Projections, residuals and loss at q (T, n); the derivatives are computed on request."""
        key = q.tobytes()
        if key == self._key:
            return
        self._key, self._grad, self._hess = key, None, None
        T, pts = self.T, self._pts
        G, self._J = self._joint_rows(q, self._segment_joints)  # the joints with points only
        h = np.empty((3, T, len(pts.x)))
        for s, (_, a, b) in enumerate(pts.segments):
            h[:, :, a:b] = (G[:, s] @ self._xT[:, a:b]).transpose(1, 0, 2)
        z = np.maximum(h[2], MIN_DEPTH_M)
        self._u, self._v, self._z = h[0] / z, h[1] / z, z
        self._ru, self._rv = self._u - self._uvT[0], self._v - self._uvT[1]
        s = self._ru * self._ru + self._rv * self._rv
        self._s = s
        self._excess = np.maximum(z - pts.zmax, 0.0)  # the free-space hinge's
        dQ = q.copy()
        dQ[0] -= self.q0
        dQ[1:] -= q[:-1]
        self._dQ = dQ
        data = np.dot(pts.w.ravel(), robust_loss(s, self.loss, self.c).ravel()) + np.sum(pts.k * self._excess ** 2)
        self._cost = float(data + self.lam * np.sum(dQ * dQ))

    def _joint_rows(self, q: np.ndarray, joints: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """G_{t,k} = P · oM_k(q_t) (T, J, 3, 4) and ∂G_{t,k}/∂q_t (T, J, 12, n) for the J ``joints`` (default
        all K): the joints' poses over the whole horizon at once, oM_k = oM_parent · (A_k + sin q B_k +
        (1 − cos q) C_k + q D_k), and their world twists ξ_j = (p_k × ω, ω) with ω = R_k a (revolute; (ω, 0)
        prismatic): a velocity coordinate j moves oM_k by ξ̂_j · oM_k."""
        T, K, n = self.T, self.K, self.n
        A, B, C, D, axes = self._factors
        qk = q[:, self._coord[1:], None, None]  # (T, K−1, 1, 1)
        local = A[1:] + np.sin(qk) * B[1:] + (1.0 - np.cos(qk)) * C[1:] + qk * D[1:]
        oM = np.empty((T, K, 4, 4))
        oM[:, 0] = np.eye(4)
        for k in range(1, K):
            np.matmul(oM[:, self._parent[k]], local[:, k - 1], out=oM[:, k])
        w = (oM[:, 1:, :3, :3] @ axes[1:, :, None])[..., 0]  # (T, K−1, 3): the joints' world axes
        p = oM[:, 1:, :3, 3]
        xi = np.empty((T, n, 6))  # p × w written out (np.cross costs more than the rest of the kinematics)
        xi[:, self._coord[1:], 0] = p[..., 1] * w[..., 2] - p[..., 2] * w[..., 1]
        xi[:, self._coord[1:], 1] = p[..., 2] * w[..., 0] - p[..., 0] * w[..., 2]
        xi[:, self._coord[1:], 2] = p[..., 0] * w[..., 1] - p[..., 1] * w[..., 0]
        xi[:, self._coord[1:], 3:] = w
        if np.any(self._prismatic):
            prismatic = self._coord[1:][self._prismatic[1:]]
            xi[:, prismatic, :3], xi[:, prismatic, 3:] = xi[:, prismatic, 3:], 0.0
        joints = np.arange(K) if joints is None else joints
        support = self._segment_support if joints is self._segment_joints else self._support[joints]
        oM, J = oM[:, joints], len(joints)
        P = self._pts.P
        PH = P @ _hat(xi)  # (T, n, 3, 4): P · ξ̂_j
        dG = (PH.reshape(T, 3 * n, 4) @ oM.transpose(0, 2, 1, 3).reshape(T, 4, 4 * J)).reshape(T, n, 3, J, 4)
        dG = dG.transpose(0, 3, 2, 4, 1) * support[None, :, None, None, :]  # (T, J, 3, 4, n)
        return P @ oM, dG.reshape(T, J, 12, n)

    def cost(self, q: np.ndarray) -> float:
        self._at(q)
        return self._cost

    def gradient(self, q: np.ndarray) -> np.ndarray:
        """∂cost/∂q (T, n)."""
        self._at(q)
        if self._grad is None:
            pts = self._pts
            self._a = 2.0 * pts.w * robust_loss_slope(self._s, self.loss, self.c)
            az = self._a / self._z
            gh = np.empty((self.T, 3, len(pts.x)))  # ∂cost/∂h
            gh[:, 0], gh[:, 1] = az * self._ru, az * self._rv
            gh[:, 2] = -(gh[:, 0] * self._u + gh[:, 1] * self._v) + 2.0 * pts.k * self._excess
            T, S = self.T, len(pts.segments)
            GG = (gh.reshape(3 * T, -1) @ self._x_by_segment).reshape(T, 3, S, 4).transpose(0, 2, 1, 3)  # Σ gh xᵀ
            grad = (GG.reshape(T, 1, S * 12) @ self._J.reshape(T, S * 12, self.n))[:, 0]
            step = 2.0 * self.lam * self._dQ
            grad += step
            grad[:-1] -= step[1:]
            self._grad = grad
        return self._grad

    def hessian(self, q: np.ndarray) -> np.ndarray:
        """Gauss-Newton blocks of the data term (T, n, n); the smoothness part is :meth:`smoothness_hessian`."""
        self.gradient(q)
        if self._hess is None:
            pts, T = self._pts, self.T
            alpha = self._a / self._z**2
            u, v = self._u, self._v
            A = np.empty((T, 4, len(pts.x)))
            A[:, 0], A[:, 1], A[:, 2] = alpha, -alpha * u, -alpha * v
            A[:, 3] = alpha * (u * u + v * v) + 2.0 * pts.k * (self._excess > 0.0)
            C = np.zeros((T, len(pts.segments), 65))  # per joint with points: Σ coef_e x xᵀ (4 x 16), then a 0
            for s, (_, a, b) in enumerate(pts.segments):
                C[:, s, :64] = (A[:, :, a:b] @ self._xx[a:b]).reshape(T, 64)
            H = C[..., _GN_LAYOUT]  # (T, S, 12, 12)
            J = self._J  # (T, S, 12, n)
            S = len(pts.segments)
            self._hess = J.reshape(T, S * 12, self.n).transpose(0, 2, 1) @ (H @ J).reshape(T, S * 12, self.n)
        return self._hess

    def smoothness_hessian(self) -> tuple[np.ndarray, np.ndarray]:
        """The smoothness term's Hessian as diagonal (T,) and first off-diagonal (T−1,) multiples of I_n."""
        diag = np.full(self.T, 4.0 * self.lam)
        diag[-1] = 2.0 * self.lam
        return diag, np.full(self.T - 1, -2.0 * self.lam)

    def point_errors_px(self, q: np.ndarray) -> np.ndarray:
        """Pixel errors ‖r‖ (T, M) at q, in the points' sorted order."""
        self._at(q)
        return np.sqrt(self._s)
