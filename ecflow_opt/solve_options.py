"""Options of :func:`~ecflow_opt.solve_horizon`, validated on construction, and which modes use which."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

from .errors import InvalidInputError
from .losses import LOSSES
from .points import ASSIGNMENT_RULES, PointFilter

MODES = ("full", "eef", "per_step")
HESSIANS = ("gauss-newton", "exact")
BACKENDS = ("structured", "symbolic")
# IPOPT: a monotone barrier from a small μ (the start, q0 repeated, lies well inside the limits)
IPOPT_MU_INIT = 1e-4
ACCEPTABLE_TOL_FACTOR = 10.0  # stop at the first iterate within 10 x tol: later ones only polish (< 0.001 mm)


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
        min_points: fewest kept points (and visible points per frame) for a trustworthy solve (``full``,
            ``per_step``; ``eef`` needs the 4 points of a PnP).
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
            semi-definite and cheap) or ``"exact"`` (CasADi's exact Hessian of the Lagrangian; symbolic
            backend only).
        backend: how ``full`` mode evaluates its NLP for IPOPT (both through CasADi's ``nlpsol``):
            ``"structured"`` (default, :mod:`ecflow_opt.horizon_problem`: the points' terms in numpy, one
            pass per iterate, no problem to build) or ``"symbolic"`` (:mod:`ecflow_opt.symbolic_problem`: one
            CasADi graph over slots of points; the reference, and the exact Hessian).
        jit: compile the per-point terms: with the structured backend by numba (cached on disk, about 10 s
            once per machine, then built ahead in a background thread, the numpy pass serving meanwhile),
            with the symbolic one to C by the system compiler (:mod:`ecflow_opt.compiled`, about 20 s the
            first time a problem is met).
        start_steps: the structured backend's start: at most this many projected Levenberg-Marquardt steps
            from ``q_init`` on the same cost before IPOPT (:mod:`ecflow_opt.horizon_start`), without
            ``max_step``; 0 starts IPOPT at ``q_init``. The symbolic backend starts at ``q_init``.
        free_space_margin_m: with ``free_space``, how far behind the surface the depth sensor saw a visible
            point may stand, m (:mod:`ecflow_opt.free_space`).
        free_space_weight: W, the free-space hinge's weight against the reprojection term's.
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
    backend: str = "structured"
    jit: bool = False
    start_steps: int = 8
    free_space_margin_m: float = 0.02
    free_space_weight: float = 1.0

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
        if self.hessian not in HESSIANS:
            raise InvalidInputError(f"hessian must be one of {HESSIANS}, got {self.hessian!r}")
        if self.backend not in BACKENDS:
            raise InvalidInputError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.hessian == "exact" and self.backend != "symbolic":
            raise InvalidInputError("hessian='exact' needs the CasADi graph: use backend='symbolic'")
        if self.jit and self.hessian == "exact":
            raise InvalidInputError("jit=True compiles the Gauss-Newton Hessian: use hessian='gauss-newton'")
        if int(self.start_steps) != self.start_steps or self.start_steps < 0:
            raise InvalidInputError(f"start_steps must be a non-negative integer, got {self.start_steps!r}")
        if not (self.free_space_margin_m >= 0 and self.free_space_weight >= 0):
            raise InvalidInputError("free_space_margin_m and free_space_weight must be >= 0")
        if self.assignment not in ASSIGNMENT_RULES:
            raise InvalidInputError(f"assignment must be one of {ASSIGNMENT_RULES}, got {self.assignment!r}")


_DEFAULTS = SolveOptions()

# what each mode does not read: setting one of these away from its default for that mode is refused
_FULL_ONLY = ("smoothness", "max_step", "max_iter", "tol", "hessian", "backend", "jit", "start_steps",
              "free_space_margin_m", "free_space_weight")
MODE_IGNORES: dict[str, tuple[str, ...]] = {
    "full": ("max_pose_uncertainty_m",),
    "eef": ("loss", "min_points", "link_balance", *_FULL_ONLY),
    "per_step": ("max_pose_uncertainty_m", *_FULL_ONLY),
}


def check_options_for_mode(options: SolveOptions, mode: str) -> None:
    """Refuse options that ``mode`` would ignore (given away from their defaults), naming the modes using them."""
    if mode not in MODES:
        raise InvalidInputError(f"mode must be one of {MODES}, got {mode!r}")
    ignored = [f.name for f in fields(SolveOptions)
               if f.name in MODE_IGNORES[mode] and getattr(options, f.name) != getattr(_DEFAULTS, f.name)]
    if ignored:
        users = {name: [m for m in MODES if name not in MODE_IGNORES[m]] for name in ignored}
        said = "; ".join(f"{name} is read by mode {' and '.join(map(repr, ms))}" for name, ms in users.items())
        raise InvalidInputError(f"mode {mode!r} ignores {', '.join(ignored)}: {said}")


def ipopt_options(options: SolveOptions) -> dict:
    """IPOPT's options for ``full`` mode: quiet, hard bounds, a monotone barrier, an early "acceptable" stop."""
    return {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "record_time": False,  # CasADi's per-function timers (full mode times its callbacks itself)
        # nothing reads the multipliers, nor f and g at the solution: CasADi need not compute them
        "calc_lam_p": False,
        "calc_lam_x": False,
        "calc_f": False,
        "calc_g": False,
        "ipopt.max_iter": options.max_iter,
        "ipopt.tol": options.tol,
        "ipopt.acceptable_tol": ACCEPTABLE_TOL_FACTOR * options.tol,
        "ipopt.acceptable_iter": 1,
        "ipopt.bound_relax_factor": 0.0,  # joint limits are hard
        "ipopt.mu_strategy": "monotone",
        "ipopt.mu_init": IPOPT_MU_INIT,
    }
