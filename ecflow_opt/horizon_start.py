"""IPOPT's starting point for ``full`` mode's structured solve: projected Levenberg-Marquardt on the same NLP.

From q (T, n), within the joint limits, each step solves the damped Gauss-Newton system of the whole cost
(data term and smoothness, :class:`~ecflow_opt.horizon_terms.HorizonTerms`)

    (H(q) + S + μ D) Δ = −∇f(q),     D = diag(H(q) + S),

and moves to clip(q + Δ, q_min, q_max) when that lowers f (μ ÷ 3), else damps more (μ × 4). It stops once a
step lowers f by under ``REL_DECREASE`` of f, or after ``steps`` tries. A step costs one pass over the
points and a 56 x 56 solve at T=8 (about a third of an IPOPT iteration through CasADi), and IPOPT, started
close to its answer, needs about half its iterations: IPOPT still decides the solution, its bounds and
its convergence. ``SolveOptions.start_steps`` = 0 starts IPOPT from ``q_init`` itself. With the ``jit``
terms the same loop runs in one numba kernel (:mod:`ecflow_opt.horizon_start_kernels`).
"""

from __future__ import annotations

import numpy as np

from .horizon_terms import HorizonTerms

REL_DECREASE = 1e-3  # stop once a step lowers the cost by less than this fraction of it
MU_INIT = 1e-3  # the first damping, relative to the system's diagonal
MU_UP, MU_DOWN = 4.0, 3.0


def smoothness_matrix(terms: HorizonTerms) -> np.ndarray:
    """The smoothness term's Hessian S (T n x T n): 2λ(2 I, −I) blocks, the last frame 2λ I."""
    diag, off = terms.smoothness_hessian()
    return np.kron(np.diag(diag) + np.diag(off, 1) + np.diag(off, -1), np.eye(terms.n))


def levenberg_marquardt_start(terms: HorizonTerms, q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                              steps: int) -> np.ndarray:
    """A starting point for IPOPT: ``q`` (T, n) improved by at most ``steps`` projected LM steps (see the
    module docstring); ``terms`` hold the solve's points."""
    T, n = q.shape
    q = np.clip(q, lower, upper)
    if steps <= 0:
        return q
    if terms.compiled:  # the jit terms run this loop in one kernel
        from .horizon_start_kernels import compiled_start

        return compiled_start(terms, q, lower, upper, steps, REL_DECREASE, MU_INIT, MU_UP, MU_DOWN)
    S = smoothness_matrix(terms)
    A, diagonal = np.empty_like(S), np.diag_indices_from(S)
    A4, frames = A.reshape(T, n, T, n), np.arange(T)
    cost, mu, solved_at = terms.cost(q), MU_INIT, None
    for _ in range(steps):
        if solved_at is not q:  # the system at a new q (a rejected step keeps it, damped more)
            A[:] = S
            A4[frames, :, frames, :] += terms.hessian(q)  # the data term's diagonal blocks
            g, d, solved_at = terms.gradient(q).ravel().copy(), np.diag(A).copy(), q
        M = A.copy()
        M[diagonal] += mu * d
        try:
            step = np.linalg.solve(M, -g).reshape(T, n)
        except np.linalg.LinAlgError:
            break
        trial = np.clip(q + step, lower, upper)
        trial_cost = terms.cost(trial)
        if trial_cost < cost:
            decrease, q, cost, mu = cost - trial_cost, trial, trial_cost, mu / MU_DOWN
            if decrease < REL_DECREASE * cost:
                break
        else:
            mu *= MU_UP
    terms.cost(q)  # the terms' cache at the start IPOPT receives
    return q
