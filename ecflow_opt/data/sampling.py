"""Query points: N pixels inside the embodiment mask at frame 0.

``"uniform"`` draws mask pixels uniformly, so big links (the pedestal, the upper arm) get most points.
``"links"`` spreads them over links: each labelled region r (a link or body) gets a share
n_r ∝ √A_r of its pixel area A_r, so the hand and fingers (a few hundred pixels) get tens of points instead
of a handful. Within a region pixels are drawn without replacement while there are pixels left.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidInputError

SPREADS = ("uniform", "links")


def sample_indices(labels: np.ndarray, n: int, rng: np.random.Generator, spread: str = "links") -> np.ndarray:
    """Indices of ``n`` of the candidates with region ``labels`` (k,) (any integer labels)."""
    if spread not in SPREADS:
        raise InvalidInputError(f"spread must be one of {SPREADS}, got {spread!r}")
    if len(labels) == 0:
        raise InvalidInputError("there are no candidate pixels to sample points from (empty mask)")
    if spread == "uniform":
        return rng.choice(len(labels), n, replace=len(labels) < n)
    regions, counts = np.unique(labels, return_counts=True)
    share = np.sqrt(counts) / np.sqrt(counts).sum()
    quota = np.minimum(np.floor(share * n).astype(int), counts)
    order = np.argsort(-share)
    i = 0
    while quota.sum() < n and np.any(quota < counts):  # hand out the remainder to regions with room
        r = order[i % len(order)]
        if quota[r] < counts[r]:
            quota[r] += 1
        i += 1
    picks = [rng.choice(np.flatnonzero(labels == r), q, replace=False) for r, q in zip(regions, quota, strict=True)]
    out = np.concatenate(picks)
    if len(out) < n:  # fewer pixels than points: repeat some
        out = np.concatenate([out, rng.choice(out, n - len(out))])
    return rng.permutation(out)


def sample_points(mask: np.ndarray, n: int, rng: np.random.Generator, labels: np.ndarray | None = None,
                  spread: str = "uniform") -> np.ndarray:
    """``n`` query pixels inside ``mask``.

    Args:
        mask: (H, W) bool embodiment mask at frame 0.
        n: number of points.
        labels: (H, W) integer link (or body) label per pixel; needed for ``spread="links"``.
        spread: ``"uniform"`` or ``"links"`` (see the module docstring).

    Returns:
        (n, 2) pixel coordinates (u, v) of pixel centres, float.
    """
    mask = np.asarray(mask)
    if mask.ndim != 2 or mask.dtype != bool:
        raise InvalidInputError(f"mask must be a 2-D bool image, got {mask.dtype} {list(mask.shape)}")
    if int(n) != n or n < 1:
        raise InvalidInputError(f"n must be a positive integer, got {n!r}")
    if spread == "links" and labels is None:
        raise InvalidInputError("spread='links' needs a link label image (labels)")
    if labels is not None and np.shape(labels) != mask.shape:
        raise InvalidInputError(f"labels must have the mask's shape {list(mask.shape)}, got {list(np.shape(labels))}")
    v, u = np.nonzero(mask)
    lab = np.asarray(labels)[v, u] if labels is not None else np.zeros(len(u), dtype=int)
    pick = sample_indices(lab, int(n), rng, spread)
    return np.column_stack([u[pick], v[pick]]).astype(float)
