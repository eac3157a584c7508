"""IPOPT's start (:mod:`ecflow_opt.horizon_start`) compiled by numba for the ``jit`` terms: the projected
Levenberg-Marquardt loop in one kernel, each damped system solved frame by frame. The system
H + S + μ D is block tridiagonal over the frames with off-diagonal blocks that are multiples of I (the
smoothness term couples joint j of frames t and t+1 only), so block elimination,
M̃_t = M_t − s_{t−1}² M̃_{t−1}⁻¹, costs one n x n Cholesky per frame instead of a dense (T n)² solve.
"""

from __future__ import annotations

import numpy as np

from .horizon_kernels import CompiledHorizonTerms, evaluate_at, kernel
from .horizon_kernels import warm as warm_terms


@kernel
def _spd_inverse(A, L, y, out):
    """out = A⁻¹ for a symmetric positive definite A (n x n), through its Cholesky factor L; False when A
    is not positive definite (or not finite)."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    for c in range(n):  # L Lᵀ out[:, c] = e_c
        for i in range(n):
            s = 1.0 if i == c else 0.0
            for k in range(i):
                s -= L[i, k] * y[k]
            y[i] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = y[i]
            for k in range(i + 1, n):
                s -= L[k, i] * out[k, c]
            out[i, c] = s / L[i, i]
    return True


@kernel
def damped_step(hess, sdiag, soff, mu, grad, step):
    """Solves (H + S + μ D) Δ = −g, D = diag(H + S), for Gauss-Newton blocks H (T, n, n) and the smoothness
    Hessian S = tridiag(soff_{t−1} I, sdiag_t I, soff_t I): block elimination over the frames (the
    off-diagonal blocks are multiples of I), M̃_t = M_t − soff_{t−1}² M̃_{t−1}⁻¹. Writes Δ (T, n) into
    ``step``; False when a block is not positive definite."""
    T, n = grad.shape
    inv, y = np.empty((T, n, n)), np.empty((T, n))
    M, L, scratch = np.empty((n, n)), np.empty((n, n)), np.empty(n)
    for t in range(T):
        for i in range(n):
            for j in range(n):
                M[i, j] = hess[t, i, j]
            M[i, i] = (M[i, i] + sdiag[t]) * (1.0 + mu)
            y[t, i] = -grad[t, i]
        if t > 0:
            b = soff[t - 1]
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    M[i, j] -= b * b * inv[t - 1, i, j]
                    acc += inv[t - 1, i, j] * y[t - 1, j]
                scratch[i] = acc
            for i in range(n):
                y[t, i] -= b * scratch[i]
        if not _spd_inverse(M, L, scratch, inv[t]):
            return False
    for t in range(T - 1, -1, -1):
        for i in range(n):
            scratch[i] = y[t, i] - (soff[t] * step[t + 1, i] if t < T - 1 else 0.0)
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += inv[t, i, j] * scratch[j]
            step[t, i] = acc
    return True


@kernel
def levenberg_marquardt(q, lower, upper, steps, rel_decrease, mu, mu_up, mu_down, sdiag, soff, fk, consts,
                        buffers):
    """:func:`ecflow_opt.horizon_start.levenberg_marquardt_start`'s loop in one call: q (T, n), within the
    limits, moves in place; ``fk``, ``consts`` and ``buffers`` are :func:`evaluate_at`'s. Returns the cost at
    the final q, where the buffers' grad, hess and sq then hold its terms."""
    grad, hess, sq = buffers[2], buffers[3], buffers[4]
    T, n = q.shape
    cost = evaluate_at(q, fk, consts, buffers)
    g, H, s, step, trial = grad.copy(), hess.copy(), sq.copy(), np.empty((T, n)), np.empty((T, n))
    for _ in range(steps):
        if not damped_step(H, sdiag, soff, mu, g, step):
            break
        for t in range(T):
            for j in range(n):
                trial[t, j] = min(max(q[t, j] + step[t, j], lower[j]), upper[j])
        trial_cost = evaluate_at(trial, fk, consts, buffers)
        if trial_cost < cost:
            decrease, cost, mu = cost - trial_cost, trial_cost, mu / mu_down
            q[:] = trial
            g[:] = grad
            H[:] = hess
            s[:] = sq
            if decrease < rel_decrease * cost:
                break
        else:
            mu *= mu_up
    grad[:] = g
    hess[:] = H
    sq[:] = s
    return cost


def compiled_start(terms: CompiledHorizonTerms, q: np.ndarray, lower: np.ndarray, upper: np.ndarray, steps: int,
                   rel_decrease: float, mu: float, mu_up: float, mu_down: float) -> np.ndarray:
    """:func:`ecflow_opt.horizon_start.levenberg_marquardt_start` run by the :func:`levenberg_marquardt`
    kernel from q (T, n) within the limits; the terms' cache then holds the returned q."""
    q = np.array(q, dtype=float)
    diag, off = terms.smoothness_hessian()
    cost = levenberg_marquardt(q, lower, upper, steps, rel_decrease, mu, mu_up, mu_down, diag, off, terms.fk_args,
                               terms.consts, terms.buffers)
    terms.hold(q, cost)
    return q


def warm() -> None:
    """Compile (or load from numba's cache) the terms' kernels and these, on a one-point problem."""
    terms = warm_terms()
    robot = terms.robot
    q = np.clip(np.zeros((1, robot.n_dof)), robot.lower, robot.upper)
    compiled_start(terms, q, robot.lower, robot.upper, 1, 1e-3, 1e-3, 4.0, 3.0)
