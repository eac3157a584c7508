"""The horizon terms compiled by numba (``jit=True``): forward kinematics, the points' pass and the chain
rule in loops, so that an evaluation costs no Python or numpy overhead per point. The maths is that of
:mod:`ecflow_opt.horizon_terms`, which these kernels are tested against. Importing this module imports numba;
:mod:`ecflow_opt.horizon_problem` does so in a background thread (compilation, about 10 s once per machine,
is cached on disk by numba).
"""

from __future__ import annotations

import numpy as np

from .errors import InvalidInputError
from .horizon_terms import MIN_DEPTH_M, HorizonPoints, HorizonTerms
from .kinematics import joint_kind
from .optional import require
from .robot import Robot

numba = require("numba", "jit")
kernel = numba.njit(cache=True, nogil=True)
sum_kernel = numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
LOSS_CODES = {"l2": 0, "cauchy": 1, "huber": 2}
MONOMIALS = ((0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3))  # x_b x_d, b <= d
_MONOMIAL_B, _MONOMIAL_D = (np.array(ix) for ix in zip(*MONOMIALS, strict=True))
# log_at_least_one: ln 2 = LN2_HI + LN2_LO, LN2_HI with its last 21 bits zero (e · LN2_HI exact for |e| < 2^21),
# float64's mantissa mask and the exponent bits of 1.0, and 2 atanh(z) / (2z) = Σ_k z^(2k) / (2k+1) to k = 9
LN2_HI, LN2_LO = 6.93147180369123816490e-01, 1.90821492927058770002e-10
MANTISSA_MASK, EXPONENT_OF_ONE = np.int64((1 << 52) - 1), np.int64(1023 << 52)
SQRT2, MAX_FLOAT = float(np.sqrt(2.0)), float(np.finfo(float).max)
ATANH_SERIES = 1.0 / (2.0 * np.arange(10) + 1.0)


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
    (prismatic). Small products written out: numba's ``@`` calls BLAS, whose overhead dominates at 4 x 4."""
    T, K = q.shape[0], parent.shape[0]
    R, local = np.empty((3, 3)), np.empty((4, 4))
    for t in range(T):
        for r in range(4):
            for c in range(4):
                oM[t, 0, r, c] = 1.0 if r == c else 0.0
        for k in range(1, K):
            a, qk, j, up = axis[k], q[t, idx_v[k]], idx_v[k], oM[t, parent[k]]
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
            M = oM[t, k]
            for r in range(4):
                for c in range(4):
                    M[r, c] = up[r, 0] * local[0, c] + up[r, 1] * local[1, c] + up[r, 2] * local[2, c] \
                        + up[r, 3] * local[3, c]
            w0 = M[0, 0] * a[0] + M[0, 1] * a[1] + M[0, 2] * a[2]
            w1 = M[1, 0] * a[0] + M[1, 1] * a[1] + M[1, 2] * a[2]
            w2 = M[2, 0] * a[0] + M[2, 1] * a[1] + M[2, 2] * a[2]
            if prismatic[k]:
                xi[t, j, 0], xi[t, j, 1], xi[t, j, 2] = w0, w1, w2
                xi[t, j, 3], xi[t, j, 4], xi[t, j, 5] = 0.0, 0.0, 0.0
            else:
                p0, p1, p2 = M[0, 3], M[1, 3], M[2, 3]
                xi[t, j, 0], xi[t, j, 1], xi[t, j, 2] = p1 * w2 - p2 * w1, p2 * w0 - p0 * w2, p0 * w1 - p1 * w0
                xi[t, j, 3], xi[t, j, 4], xi[t, j, 5] = w0, w1, w2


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
def _joint_rows(P, PH, M, cols, ncols, G, dG):
    """G = P · M (3x4) and ∂G/∂q_j = P · ξ̂_j · M (12 x ncols, rows 4r + c) for a joint of pose M, for the
    velocity coordinates that move it (``cols[:ncols]``; the other columns are zero)."""
    for r in range(3):
        for c in range(4):
            G[r, c] = P[r, 0] * M[0, c] + P[r, 1] * M[1, c] + P[r, 2] * M[2, c] + P[r, 3] * M[3, c]
            for jj in range(ncols):
                j = cols[jj]
                dG[4 * r + c, jj] = PH[j, r, 0] * M[0, c] + PH[j, r, 1] * M[1, c] + PH[j, r, 2] * M[2, c] \
                    + PH[j, r, 3] * M[3, c]


@kernel
def _project(G, xT, u_t, v_t, start, stop, sq_t, coef):
    """One joint's points at one frame, of joint rows G (3x4): squared residuals s into sq_t, and into coef
    rows 0-4 what the loss pass needs, (r_u / z, r_v / z, u, v, 1 / z). No reduction: the loop vectorises."""
    for i in range(start, stop):
        x0, x1, x2, x3 = xT[0, i], xT[1, i], xT[2, i], xT[3, i]
        iz = 1.0 / max(G[2, 0] * x0 + G[2, 1] * x1 + G[2, 2] * x2 + G[2, 3] * x3, MIN_DEPTH_M)
        u = (G[0, 0] * x0 + G[0, 1] * x1 + G[0, 2] * x2 + G[0, 3] * x3) * iz
        v = (G[1, 0] * x0 + G[1, 1] * x1 + G[1, 2] * x2 + G[1, 3] * x3) * iz
        ru, rv = u - u_t[i], v - v_t[i]
        sq_t[i] = ru * ru + rv * rv
        coef[0, i], coef[1, i], coef[2, i], coef[3, i], coef[4, i] = ru * iz, rv * iz, u, v, iz


@kernel
def log_at_least_one(y, m, out, lo, hi):
    """out = ln y on [lo, hi) for finite y ≥ 1, in loops that vectorise (libm's log, one call per element,
    keeps a loop scalar): y = 2^e m with m ∈ [1, 2) read from y's bits (``m``: scratch as long as ``y``),
    halved into [√½, √2) where over √2 (e + 1), then

        ln y = e ln 2 + 2 atanh(z) = e ln 2 + 2 Σ_k z^(2k+1) / (2k+1),   z = (m − 1) / (m + 1),  |z| ≤ 0.172,

    the series to z¹⁹ (its remainder about 2e-17 relative), ln 2 split in two (``LN2_HI`` exact in e ln 2);
    within a few ulp of ``np.log`` (tested). Anything else (inf, NaN) goes to ``np.log``."""
    y_bits, m_bits = y.view(np.int64), m.view(np.int64)
    for i in range(lo, hi):
        m_bits[i] = (y_bits[i] & MANTISSA_MASK) | EXPONENT_OF_ONE
    for i in range(lo, hi):
        big = m[i] > SQRT2
        mi = m[i] * 0.5 if big else m[i]
        e = float(((y_bits[i] >> 52) & 0x7FF) - 1023) + (1.0 if big else 0.0)
        z = (mi - 1.0) / (mi + 1.0)
        z2 = z * z
        p = ATANH_SERIES[-1]
        for k in range(len(ATANH_SERIES) - 2, -1, -1):
            p = p * z2 + ATANH_SERIES[k]
        out[i] = e * LN2_HI + (e * LN2_LO + 2.0 * z * p)
    for i in range(lo, hi):
        if not y[i] <= MAX_FLOAT:
            out[i] = np.log(y[i])


@sum_kernel
def _loss_pass(w_t, zmax_t, k_t, lo, hi, loss, c2, sq_t, coef, scratch):
    """The points [lo, hi) of one frame after :func:`_project`: their cost Σ w ρ(s) + k e² (returned), and
    coef (7, M) = ∂cost/∂h = (a r_u / z, a r_v / z, −(g_u u + g_v v) + 2 k e), then α (1, −u, −v, u² + v²)
    + (0, 0, 0, 2 k [e > 0]), with a = 2 w ρ'(s), α = a / z², e = max(0, z − zmax) the free-space hinge's
    excess; ρ of :func:`ecflow_opt.losses.robust_loss`. ``scratch`` (4, M) is scratch."""
    y, rho, drho = scratch[0], scratch[2], scratch[3]
    if loss == 1:  # Cauchy: c² ln(1 + s/c²), 1 / (1 + s/c²)
        for i in range(lo, hi):
            y[i] = 1.0 + sq_t[i] / c2
        log_at_least_one(y, scratch[1], rho, lo, hi)
        for i in range(lo, hi):
            rho[i] *= c2
            drho[i] = 1.0 / y[i]
    elif loss == 2:  # Huber (pseudo): 2c² (√(1 + s/c²) − 1), 1 / √(1 + s/c²)
        for i in range(lo, hi):
            root = np.sqrt(1.0 + sq_t[i] / c2)
            rho[i], drho[i] = 2.0 * c2 * (root - 1.0), 1.0 / root
    else:
        for i in range(lo, hi):
            rho[i], drho[i] = sq_t[i], 1.0
    cost = 0.0
    for i in range(lo, hi):
        cost += w_t[i] * rho[i]
        a = 2.0 * w_t[i] * drho[i]
        g0, g1, u, v, iz = a * coef[0, i], a * coef[1, i], coef[2, i], coef[3, i], coef[4, i]
        al = a * iz * iz
        e = max(1.0 / iz - zmax_t[i], 0.0)
        ke = k_t[i] * e
        cost += ke * e
        coef[0, i], coef[1, i], coef[2, i] = g0, g1, -(g0 * u + g1 * v) + 2.0 * ke
        coef[3, i], coef[4, i], coef[5, i] = al, -al * u, -al * v
        coef[6, i] = al * (u * u + v * v) + (2.0 * k_t[i] if e > 0.0 else 0.0)
    return cost


@sum_kernel
def _sums(coef, xT, xxT, start, stop, gg, C):
    """∂cost/∂G = Σ_i (∂cost/∂h)_i x_iᵀ into gg (12, rows 4r + c) and the Gauss-Newton factors
    C_e = Σ_i coef_e x_i x_iᵀ as their ten distinct entries (4, 10, in ``MONOMIALS`` order): dot products
    over the joint's contiguous points (reassociated, so that they vectorise)."""
    m = stop - start
    for r in range(3):
        g = coef[r, start:stop]
        for b in range(4):
            xb = xT[b, start:stop]
            acc = 0.0
            for i in range(m):
                acc += g[i] * xb[i]
            gg[4 * r + b] = acc
    for e in range(4):
        a = coef[3 + e, start:stop]
        for k in range(10):
            xx = xxT[k, start:stop]
            acc = 0.0
            for i in range(m):
                acc += a[i] * xx[i]
            C[e, k] = acc


@kernel
def _chain(C, gg, dG, cols, ncols, grad_t, hess_t, Cf, Y):
    """grad_t += ∂Gᵀ gg and hess_t += ∂Gᵀ H ∂G on the columns that move the joint, with
    H = [[C0, 0, C1], [0, C0, C2], [C1, C2, C3]] (4 x 4 blocks): Y = H ∂G by blocks, then ∂Gᵀ Y (symmetric)."""
    for e in range(4):
        for m in range(10):
            b, d = MONOMIALS[m]
            Cf[e, b, d] = C[e, m]
            Cf[e, d, b] = C[e, m]
    for jj in range(ncols):
        acc = 0.0
        for r in range(12):
            acc += dG[r, jj] * gg[r]
        grad_t[cols[jj]] += acc
        for b in range(4):
            a0, a1, a2 = 0.0, 0.0, 0.0
            for d in range(4):
                d0, d1, d2 = dG[d, jj], dG[4 + d, jj], dG[8 + d, jj]
                a0 += Cf[0, b, d] * d0 + Cf[1, b, d] * d2
                a1 += Cf[0, b, d] * d1 + Cf[2, b, d] * d2
                a2 += Cf[1, b, d] * d0 + Cf[2, b, d] * d1 + Cf[3, b, d] * d2
            Y[b, jj], Y[4 + b, jj], Y[8 + b, jj] = a0, a1, a2
    for ii in range(ncols):
        for jj in range(ii, ncols):
            acc = 0.0
            for r in range(12):
                acc += dG[r, ii] * Y[r, jj]
            hess_t[cols[ii], cols[jj]] += acc
            if jj != ii:
                hess_t[cols[jj], cols[ii]] += acc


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
def evaluate(q, q0, lam, P, oM, xi, cols, ncols, xT, xxT, uvT, w, zmax, kz, segments, loss, c2, grad, hess,
             sq, coef, scratch, dGs):
    """Cost; gradient (T, n), Gauss-Newton blocks (T, n, n) and squared residuals (T, M) into ``grad``,
    ``hess`` and ``sq``; ``coef`` (7, M), ``scratch`` (4, M, :func:`_loss_pass`) and ``dGs`` (S, 12, n)
    are scratch. The segments (joint, start, stop) tile one range of points in order (``_layout`` checks it):
    each frame's loss pass runs over that range."""
    T, n = q.shape
    grad[:] = 0.0
    hess[:] = 0.0
    G, Y = np.empty((3, 4)), np.empty((12, n))
    gg, C, Cf, PH = np.empty(12), np.empty((4, 10)), np.empty((4, 4, 4)), np.empty((n, 3, 4))
    S = segments.shape[0]
    if S == 0:
        return _smoothness(q, q0, lam, grad)
    cost = 0.0
    lo, hi = segments[0, 1], segments[S - 1, 2]
    for t in range(T):
        _twist_rows(P, xi[t], PH)
        for si in range(S):
            k, start, stop = segments[si, 0], segments[si, 1], segments[si, 2]
            _joint_rows(P, PH, oM[t, k], cols[k], ncols[k], G, dGs[si])
            _project(G, xT, uvT[0, t], uvT[1, t], start, stop, sq[t], coef)
        cost += _loss_pass(w[t], zmax[t], kz[t], lo, hi, loss, c2, sq[t], coef, scratch)
        for si in range(S):
            k, start, stop = segments[si, 0], segments[si, 1], segments[si, 2]
            _sums(coef, xT, xxT, start, stop, gg, C)
            _chain(C, gg, dGs[si], cols[k], ncols[k], grad[t], hess[t], Cf, Y)
    return cost + _smoothness(q, q0, lam, grad)


@kernel
def evaluate_at(q, fk, consts, buffers):
    """:func:`joint_poses` then :func:`evaluate` at q (T, n): ``fk`` the former's model arguments, ``consts``
    the latter's per-solve ones (q0 to c2), ``buffers`` (oM, xi, grad, hess, sq, coef, scratch, dGs);
    returns the cost."""
    parent, placement, axis, prismatic, idx_v = fk
    q0, lam, P, cols, ncols, xT, xxT, uvT, w, zmax, kz, segments, loss, c2 = consts
    oM, xi, grad, hess, sq, coef, scratch, dGs = buffers
    joint_poses(q, parent, placement, axis, prismatic, idx_v, oM, xi)
    return evaluate(q, q0, lam, P, oM, xi, cols, ncols, xT, xxT, uvT, w, zmax, kz, segments, loss, c2, grad, hess,
                    sq, coef, scratch, dGs)


class CompiledHorizonTerms(HorizonTerms):
    """:class:`HorizonTerms` whose pass runs in the kernels: one pass gives cost, gradient and Hessian."""

    compiled = True

    def __init__(self, robot: Robot, T: int, loss: str, loss_scale_px: float):
        super().__init__(robot, T, loss, loss_scale_px)
        model = robot.model
        kinds = [("fixed", np.zeros(3))] + [joint_kind(model.joints[k]) for k in range(1, self.K)]
        self.fk_args = (np.array([max(model.parents[k], 0) for k in range(self.K)], dtype=np.int64),
                         np.stack([model.jointPlacements[k].homogeneous for k in range(self.K)]),
                         np.stack([axis for _, axis in kinds]).astype(float),
                         np.array([kind == "prismatic" for kind, _ in kinds]),
                         np.array([max(model.joints[k].idx_v, 0) for k in range(self.K)], dtype=np.int64))
        self._grad_buf, self._hess_buf = np.empty((T, self.n)), np.empty((T, self.n, self.n))
        self._oM, self._xi = np.empty((T, self.K, 4, 4)), np.empty((T, self.n, 6))
        # the velocity coordinates that move each joint, first ncols[k] of cols[k]
        self._ncols = self._support.sum(axis=1).astype(np.int64)
        self._cols = np.zeros((self.K, self.n), dtype=np.int64)
        for k in range(self.K):
            self._cols[k, : self._ncols[k]] = np.flatnonzero(self._support[k])

    def _layout(self, pts: HorizonPoints) -> None:
        self._segments = np.array(pts.segments, dtype=np.int64).reshape(-1, 3)
        if np.any(self._segments[1:, 1] != self._segments[:-1, 2]):
            raise InvalidInputError("the horizon's segments must tile its points in order")
        self._xxT = self._xT[_MONOMIAL_B] * self._xT[_MONOMIAL_D]  # (10, M): the distinct entries of x xᵀ
        M = len(pts.x)
        self._s_buf, self._coef, self._scratch = np.empty((self.T, M)), np.empty((7, M)), np.empty((4, M))
        self._dGs = np.empty((len(self._segments), 12, self.n))
        # :func:`evaluate_at`'s arguments for this solve
        self.consts = (self.q0, self.lam, pts.P, self._cols, self._ncols, self._xT, self._xxT, self._uvT, pts.w,
                       pts.zmax, pts.k, self._segments, LOSS_CODES[self.loss], self.c * self.c)
        self.buffers = (self._oM, self._xi, self._grad_buf, self._hess_buf, self._s_buf, self._coef, self._scratch,
                        self._dGs)

    def _at(self, q: np.ndarray) -> None:
        key = q.tobytes()
        if key == self._key:
            return
        self.hold(q, evaluate_at(q, self.fk_args, self.consts, self.buffers))

    def hold(self, q: np.ndarray, cost: float) -> None:
        """The buffers hold the terms at q (T, n), of cost ``cost`` (from ``_at`` or the LM start's kernel):
        cache them."""
        self._key, self._cost = q.tobytes(), cost
        self._grad, self._hess, self._s = self._grad_buf, self._hess_buf, self._s_buf


def warm() -> CompiledHorizonTerms:
    """Run the kernels once on a one-point problem (returned): compiles them, or loads them from numba's
    cache."""
    from .robot_loading import load_robot

    robot = load_robot("franka")
    terms = CompiledHorizonTerms(robot, 1, "cauchy", 2.0)
    x = np.array([[0.0, 0.0, 0.1, 1.0]])
    terms.load(HorizonPoints(x=x, uv=np.zeros((1, 1, 2)), w=np.ones((1, 1)), segments=[(robot.model.njoints - 1, 0, 1)],
                             P=np.eye(3, 4), order=np.zeros(1, dtype=int)), np.zeros(robot.n_dof), 1e-3)
    terms.hessian(np.zeros((1, robot.n_dof)))
    return terms
