"""``full`` mode: the multi-horizon NLP solved by IPOPT through CasADi, its terms evaluated numerically.

    min_{q_1..q_T}  Σ_t Σ_i w_{i,t} ρ(‖π(P · T_{j(i)}(q_t) · p_i) − uv_{i,t}‖²) / Σ w
                    + λ Σ_t ‖q_t − q_{t−1}‖²        s.t.  q_min ≤ q_t ≤ q_max  (and |q_t − q_{t−1}| ≤ Δ),

(``docs/solver.md``). IPOPT receives the cost, the exact gradient and the Gauss-Newton Hessian as CasADi
callbacks into :class:`~ecflow_opt.horizon_terms.HorizonTerms`: one pass over the points per iterate serves
all three, and the Hessian is handed over in its block-tridiagonal pattern (frames couple only through the
smoothness term). Nothing depends on the number of points, so one problem per (robot, T, options) serves
every flow and building it takes milliseconds. ``backend="symbolic"`` solves the same NLP as one CasADi graph
(:mod:`ecflow_opt.symbolic_problem`), the reference this module is tested and benchmarked against.
"""

from __future__ import annotations

import importlib.util
import logging
import threading
import time

import casadi as ca
import numpy as np

from .errors import InvalidInputError, MissingDependencyError
from .free_space import free_space_limits
from .horizon_start import levenberg_marquardt_start
from .horizon_terms import WEIGHT_FLOOR, HorizonPoints, HorizonTerms
from .prepared import PreparedPoints
from .robot import Robot
from .solution import Solution
from .solve_options import SolveOptions, ipopt_options
from .symbolic_problem import symbolic_problem

log = logging.getLogger(__name__)
# the numba kernels, loaded once per process: the terms' ("module") and the preparation's ("prepare")
_JIT: dict = {"module": None, "prepare": None, "thread": None, "error": None}
_JIT_LOCK = threading.Lock()


class _Callback(ca.Callback):
    """A CasADi function evaluated by Python on its buffers: ``fn`` takes the inputs' nonzeros (numpy views)
    and returns the outputs' nonzeros, in the given sparsities; the seconds spent add up in ``clock[0]``."""

    def __init__(self, name: str, fn, inputs: list[tuple[str, ca.Sparsity]], outputs: list[tuple[str, ca.Sparsity]],
                 clock: list[float], jacobian: _Callback | None = None):
        ca.Callback.__init__(self)
        self._fn, self._in, self._out, self._clock, self._jacobian = fn, inputs, outputs, clock, jacobian
        self.construct(name, {})

    def has_jacobian(self) -> bool:
        return self._jacobian is not None

    def get_jacobian(self, name, inames, onames, opts):
        return self._jacobian

    def get_n_in(self) -> int:
        return len(self._in)

    def get_n_out(self) -> int:
        return len(self._out)

    def get_name_in(self, i: int) -> str:
        return self._in[i][0]

    def get_name_out(self, i: int) -> str:
        return self._out[i][0]

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return self._in[i][1]

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return self._out[i][1]

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, args, results) -> int:
        t0 = time.perf_counter()
        values = self._fn(*(None if a is None else np.frombuffer(a, dtype=float) for a in args))
        for out, value in zip(results, values, strict=True):
            if out is not None:  # CasADi passes None for an output it does not need
                np.frombuffer(out, dtype=float)[:] = value
        self._clock[0] += time.perf_counter() - t0
        return 0


def hessian_pattern(T: int, n: int) -> ca.Sparsity:
    """Upper triangle of the block-tridiagonal Hessian over x = (q_1, …, q_T): dense n x n diagonal blocks,
    diagonal off-diagonal blocks (the smoothness term couples joint j of frames t and t+1 only)."""
    rows, cols = [], []
    for t in range(T):
        for j in range(n):
            for i in range(j + 1):
                rows.append(t * n + i)
                cols.append(t * n + j)
            if t > 0:
                rows.append((t - 1) * n + j)
                cols.append(t * n + j)
    return ca.Sparsity.triplet(T * n, T * n, rows, cols)


class HorizonProblem:
    """The NLP for one (robot, T, options): IPOPT through CasADi, with callbacks into ``terms``."""

    def __init__(self, robot: Robot, T: int, options: SolveOptions, terms: HorizonTerms):
        t0 = time.perf_counter()
        self.robot, self.T, self.terms = robot, T, terms
        # the LM start ignores max_step's constraints: with them IPOPT starts at q_init
        self.start_steps = options.start_steps if options.max_step is None else 0
        self.evaluation_time_s = 0.0  # of the last solve: in the callbacks, seconds
        self.start_time_s = 0.0  # of the last solve: finding IPOPT's start, seconds
        self._clock = [0.0]  # the callbacks' running total
        n = robot.n_dof
        self._lock = threading.Lock()  # the terms hold one solve's points at a time
        pattern = hessian_pattern(T, n)
        rows, cols = (np.asarray(i) for i in pattern.get_triplet())  # the nonzeros in CasADi's order
        band = rows // n == cols // n
        self._block_nz = np.flatnonzero(band)  # entries of the diagonal blocks, as (t, i, j) flat indices
        self._block_at = (rows // n * n * n + rows % n * n + cols % n)[band]
        self._off_nz, self._off_frame = np.flatnonzero(~band), rows[~band] // n  # (t−1, t) entries
        self._diag_nz = np.flatnonzero(band & (rows == cols))
        self._diag_frame = rows[self._diag_nz] // n
        dense = [("x", ca.Sparsity.dense(T * n, 1)), ("p", ca.Sparsity.dense(n, 1))]
        scalar = ca.Sparsity.dense(1, 1)
        clock = self._clock
        jac_f = _Callback("horizon_jac_f", self._jac_f, [*dense, ("out_f", scalar)],
                          [("jac_f_x", ca.Sparsity.dense(1, T * n)), ("jac_f_p", ca.Sparsity(1, n))], clock)
        self._callbacks = [
            _Callback("horizon_f", self._f, dense, [("f", scalar)], clock, jacobian=jac_f), jac_f,
            _Callback("horizon_grad_f", self._grad, dense, [("f", scalar), ("grad_f_x", ca.Sparsity.dense(T * n, 1))],
                      clock),
            _Callback("horizon_hess_l", self._hess, [*dense, ("lam_f", scalar), ("lam_g", ca.Sparsity.dense(
                T * n if options.max_step is not None else 0, 1))], [("hess_gamma_x_x", pattern)], clock),
        ]
        x, q0 = ca.MX.sym("x", T * n), ca.MX.sym("q0", n)
        nlp = {"x": x, "p": q0, "f": self._callbacks[0](x, q0)}  # f's Jacobian only serves CasADi's set-up
        if options.max_step is not None:
            Q = ca.reshape(x, n, T)
            nlp["g"] = ca.vec(Q - ca.horzcat(q0, Q[:, :-1]))
        opts = {**ipopt_options(options), "grad_f": self._callbacks[2], "hess_lag": self._callbacks[3]}
        self.solver = ca.nlpsol("horizon", "ipopt", nlp, opts)
        self._bounds = {"lbx": np.tile(robot.lower, T), "ubx": np.tile(robot.upper, T)}
        if options.max_step is not None:
            self._bounds["lbg"], self._bounds["ubg"] = -options.max_step, options.max_step
        self.build_time_s = time.perf_counter() - t0

    def _q(self, x: np.ndarray) -> np.ndarray:
        return x.reshape(self.T, self.robot.n_dof).copy()  # x is a read-only view of CasADi's buffer

    def _f(self, x, p):
        return [self.terms.cost(self._q(x))]

    def _jac_f(self, x, p, f):
        return [self.terms.gradient(self._q(x)).ravel(), []]

    def _grad(self, x, p):
        q = self._q(x)
        return [self.terms.cost(q), self.terms.gradient(q).ravel()]

    def _hess(self, x, p, lam_f, lam_g):
        values = self._smooth_values.copy()  # the smoothness term's entries, set per solve
        values[self._block_nz] += self.terms.hessian(self._q(x)).ravel()[self._block_at]
        return [float(lam_f[0]) * values]

    def _load(self, pts: HorizonPoints, prep: PreparedPoints) -> None:
        """Give the terms a solve's points, and lay out the smoothness term's (constant) Hessian entries."""
        self.terms.load(pts, prep.q0, prep.options.smoothness)
        diag, off = self.terms.smoothness_hessian()
        self._smooth_values = np.zeros(len(self._block_nz) + len(self._off_nz))
        self._smooth_values[self._diag_nz] = diag[self._diag_frame]
        self._smooth_values[self._off_nz] = off[self._off_frame]

    def solve(self, prep: PreparedPoints, q_init: np.ndarray) -> tuple[np.ndarray, bool, str, int, np.ndarray]:
        """Solve for ``prep``'s points from ``q_init`` (T, n); returns (q, success, IPOPT status, iterations,
        the kept points' pixel errors at q (T, n_kept))."""
        robot, T = self.robot, self.T
        args = {"p": prep.q0, **self._bounds}
        with self._lock:
            pts = horizon_points(prep)
            self._load(pts, prep)
            t0 = time.perf_counter()
            args["x0"] = levenberg_marquardt_start(self.terms, q_init, robot.lower, robot.upper,
                                                   self.start_steps).ravel()
            self.start_time_s = time.perf_counter() - t0
            self._clock[0] = 0.0
            res = self.solver(**args)
            st = self.solver.stats()
            self.evaluation_time_s = self._clock[0]
            q = np.asarray(res["x"]).reshape(T, robot.n_dof)
            errors = np.empty((T, len(pts.order)))
            errors[:, pts.order] = self.terms.point_errors_px(q)
        return q, bool(st["success"]), str(st["return_status"]), int(st.get("iter_count", 0)), errors


def horizon_points(prep: PreparedPoints) -> HorizonPoints:
    """The kept points sorted by joint, in their joint's frame, with targets, normalised weights, P and the
    free-space hinge's bounds where ``prep`` has a surface; the first four in one kernel with ``jit`` once the
    kernels are loaded (:func:`ecflow_opt.prepare_kernels.horizon_points`)."""
    pts = _JIT["prepare"].horizon_points(prep) if prep.options.jit and _JIT["prepare"] is not None \
        else _sorted_points(prep)
    if prep.free_space is not None:
        pts.zmax, pts.k = free_space_limits(prep.free_space, prep.camera, pts.uv, pts.w,
                                            prep.options.free_space_margin_m, prep.options.free_space_weight)
    return pts


def _sorted_points(prep: PreparedPoints) -> HorizonPoints:
    """:func:`horizon_points` in numpy, without the free-space bounds."""
    robot = prep.robot
    idx = np.flatnonzero(prep.kept)
    joint = robot.link_joints[prep.link_of[idx]]
    order = np.argsort(joint, kind="stable")
    idx, joint = idx[order], joint[order]
    link_in_joint = robot.link_in_joint[prep.link_of[idx]]
    x = np.einsum("nij,nj->ni", link_in_joint, np.column_stack([prep.p_link[idx], np.ones(len(idx))]))
    w = prep.weights[idx].T
    bounds = np.searchsorted(joint, np.arange(robot.model.njoints + 1))
    segments = [(k, int(a), int(b)) for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)) if b > a]
    P = prep.camera.projection_matrix
    return HorizonPoints(x=x, uv=np.ascontiguousarray(prep.flow.uv[idx, 1:].transpose(1, 0, 2)),
                         w=np.ascontiguousarray(w / max(w.sum(), WEIGHT_FLOOR)), segments=segments, P=P,
                         order=order)


def _load_kernels() -> None:
    try:
        from . import horizon_kernels, horizon_start_kernels, prepare_kernels

        horizon_start_kernels.warm()  # both modules' kernels
        prepare_kernels.warm()
        _JIT["prepare"] = prepare_kernels
        _JIT["module"] = horizon_kernels
    except Exception as exc:  # noqa: BLE001 - kept, raised by compile_kernels(block=True)
        _JIT["error"] = exc
        log.warning("jit kernels unavailable, full mode solves with numpy: %s", exc)


def compile_kernels(block: bool = True) -> bool:
    """Load the numba kernels of ``jit=True`` (compiling them once per machine, about 10 s; later processes
    load them from the disk cache). ``block=False`` starts the load in a background thread and returns at
    once. Returns whether they are loaded."""
    if importlib.util.find_spec("numba") is None:
        raise MissingDependencyError("numba", "jit")
    with _JIT_LOCK:
        if _JIT["thread"] is None:
            _JIT["thread"] = threading.Thread(target=_load_kernels, name="ecflow-jit", daemon=True)
            _JIT["thread"].start()
    if block:
        _JIT["thread"].join()
        if _JIT["error"] is not None:
            raise _JIT["error"]
    return _JIT["module"] is not None


def jit_preparation():
    """:mod:`ecflow_opt.prepare_kernels` once the ``jit`` kernels are loaded (the load starts in the background),
    else None."""
    return _JIT["prepare"] if compile_kernels(block=False) else None


def _terms(robot: Robot, T: int, options: SolveOptions) -> HorizonTerms:
    """The numba terms with ``jit`` once loaded (the load starts in the background), else the numpy ones."""
    if options.jit and compile_kernels(block=False):
        return _JIT["module"].CompiledHorizonTerms(robot, T, options.loss, options.loss_scale_px)
    return HorizonTerms(robot, T, options.loss, options.loss_scale_px)


_PROBLEMS: dict[tuple, HorizonProblem] = {}


def horizon_problem(robot: Robot, T: int, options: SolveOptions) -> tuple[HorizonProblem, bool]:
    """The cached problem for this set-up, and whether this call built it. A ``jit`` problem met before
    the kernels loaded solves with the numpy terms and switches to the kernels once they are in."""
    key = (id(robot), robot.name, T, options.loss, options.loss_scale_px, options.max_step, options.max_iter,
           options.tol, options.jit, options.start_steps)
    cached = _PROBLEMS.get(key)
    if cached is not None:
        if options.jit and type(cached.terms) is HorizonTerms and _JIT["module"] is not None:
            cached.terms = _terms(robot, T, options)
        return cached, False
    problem = _PROBLEMS[key] = HorizonProblem(robot, T, options, _terms(robot, T, options))
    return problem, True


def solve_full(prep: PreparedPoints, q_init: np.ndarray | None) -> Solution:
    """``full`` mode: one NLP over the whole horizon, warm-started at ``q_init`` (T, n) or q0 repeated."""
    T, n = prep.T, prep.robot.n_dof
    if q_init is None:
        q_init = np.tile(prep.q0, (T, 1))
    else:
        q_init = np.asarray(q_init, dtype=float)
        if q_init.shape != (T, n) or not np.all(np.isfinite(q_init)):
            raise InvalidInputError(f"q_init must be a finite [{T}, {n}] array, got {list(q_init.shape)}")
    if prep.options.backend == "symbolic":
        if prep.free_space is not None:
            raise InvalidInputError("free_space is a term of the structured backend: use backend='structured'")
        counts = np.bincount(prep.robot.link_joints[prep.link_of[prep.kept]], minlength=prep.robot.model.njoints)
        problem, built = symbolic_problem(prep.robot, T, counts, prep.options)
    else:
        problem, built = horizon_problem(prep.robot, T, prep.options)
    t0 = time.perf_counter()
    q, success, status, iters, errors = problem.solve(prep, q_init)
    stats = {"iterations": iters, "solve_time_s": time.perf_counter() - t0,
             "build_time_s": problem.build_time_s if built else 0.0,
             "evaluation_time_s": getattr(problem, "evaluation_time_s", None),
             "start_time_s": getattr(problem, "start_time_s", None)}
    if errors is not None and not np.array_equal(np.clip(q, prep.robot.lower, prep.robot.upper), q):
        errors = None  # finish keeps the clipped q: its residuals are recomputed there
    return prep.finish(q, success, "solved" if success else f"solver failed: {status}", "full", stats, errors)
