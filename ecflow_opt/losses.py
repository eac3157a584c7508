"""Robust losses ρ on squared pixel residuals, for numpy arrays and CasADi expressions alike.

Cauchy:        ρ(s) = c² log(1 + s/c²)
pseudo-Huber:  ρ(s) = 2c² (√(1 + s/c²) − 1)
l2:            ρ(s) = s

with s = ‖r‖² in px² and c the loss scale in px: near zero every loss is s; far out, Cauchy grows as
log s and pseudo-Huber as √s, so a point tracked onto the background cannot drag the solution.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

LOSSES = ("cauchy", "huber", "l2")


def robust_loss(s, loss: str, c: float):
    """ρ(s) of a squared residual ``s`` (px²) for ``loss`` in :data:`LOSSES` and scale ``c`` (px)."""
    symbolic = isinstance(s, (ca.MX, ca.SX, ca.DM))
    log, sqrt = (ca.log, ca.sqrt) if symbolic else (np.log, np.sqrt)
    c2 = c * c
    if loss == "cauchy":
        return c2 * log(1 + s / c2)
    if loss == "huber":
        return 2 * c2 * (sqrt(1 + s / c2) - 1)
    return s


def robust_loss_slope(s: np.ndarray, loss: str, c: float) -> np.ndarray:
    """ρ'(s) of :func:`robust_loss` for numpy arrays: 1 / (1 + s/c²) (Cauchy), 1 / √(1 + s/c²) (pseudo-Huber),
    1 (l2)."""
    c2 = c * c
    if loss == "cauchy":
        return 1.0 / (1.0 + s / c2)
    if loss == "huber":
        return 1.0 / np.sqrt(1.0 + s / c2)
    return np.ones_like(s)
