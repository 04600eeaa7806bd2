"""Skeleton-to-skeleton distances and the similarity score that HOTA is computed on.

For a truth skeleton ``g`` and an output skeleton ``p`` (both (K, 3), metres, NaN rows
missing) let ``C`` be the set of keypoints present in both. Then

    MPJPE(g, p) = (1 / |C|) · Σ_{k ∈ C} ‖g_k − p_k‖₂           (metres)
    S(g, p)     = max(0, 1 − MPJPE(g, p) / z)                    (in [0, 1])

with ``z`` the *zero distance* (default 1 m): the mean keypoint error at which the
similarity reaches 0. This is equation (12) of the paper for ``z = 1 m``. When ``C`` is
empty the skeletons cannot be compared and ``S = 0`` (MPJPE is NaN).

All functions are pure and vectorised over every (truth, output) pair of one time step.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from cometh.errors import EvaluationError

__all__ = ["check_zero_distance", "keypoint_distances", "mpjpe_matrix", "similarity_matrix"]


def check_zero_distance(zero_distance: float) -> float:
    """Return ``zero_distance`` as a float, or raise :class:`EvaluationError` if not > 0."""
    z = float(zero_distance)
    if not math.isfinite(z) or z <= 0.0:
        raise EvaluationError(f"zero distance must be a positive number of metres, got {z!r}")
    return z


def _as_skeletons(points: NDArray[np.floating], what: str) -> NDArray[np.float64]:
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise EvaluationError(f"{what} must have shape (N, K, 3), got {arr.shape}")
    return arr


def keypoint_distances(
    truth: NDArray[np.floating], output: NDArray[np.floating]
) -> NDArray[np.float64]:
    """Euclidean distance of every keypoint for every (truth, output) pair.

    Args:
        truth: (G, K, 3) truth skeletons in metres, NaN rows missing.
        output: (T, K, 3) output skeletons in metres, NaN rows missing.

    Returns:
        (G, T, K) distances in metres; NaN where the keypoint is missing on either side.
    """
    g = _as_skeletons(truth, "truth skeletons")
    p = _as_skeletons(output, "output skeletons")
    if g.shape[1] != p.shape[1]:
        raise EvaluationError(
            f"truth and output skeletons have {g.shape[1]} and {p.shape[1]} keypoints; "
            "convert both to one layout first"
        )
    diff = g[:, None, :, :] - p[None, :, :, :]
    # A NaN coordinate on either side propagates to a NaN distance, as documented.
    return np.sqrt(np.einsum("gtkd,gtkd->gtk", diff, diff))


def mpjpe_matrix(distances: NDArray[np.floating]) -> NDArray[np.float64]:
    """Mean per-joint position error over the keypoints present in both skeletons.

    Args:
        distances: (..., K) keypoint distances in metres, NaN where not comparable
            (as returned by :func:`keypoint_distances`).

    Returns:
        (...) mean distance in metres; NaN where no keypoint is comparable.
    """
    d = np.asarray(distances, dtype=float)
    valid = ~np.isnan(d)
    n = valid.sum(axis=-1)
    total = np.where(valid, d, 0.0).sum(axis=-1)
    out = np.full(n.shape, np.nan)
    np.divide(total, n, out=out, where=n > 0)
    return out


def similarity_matrix(
    truth: NDArray[np.floating], output: NDArray[np.floating], zero_distance: float = 1.0
) -> NDArray[np.float64]:
    """Skeleton similarity ``S = max(0, 1 − MPJPE / zero_distance)`` of every pair.

    Args:
        truth: (G, K, 3) truth skeletons in metres, NaN rows missing.
        output: (T, K, 3) output skeletons in metres, NaN rows missing.
        zero_distance: mean keypoint error (metres) at which the similarity reaches 0.

    Returns:
        (G, T) similarity in [0, 1]; 0 for pairs without a common keypoint.
    """
    z = check_zero_distance(zero_distance)
    mpjpe = mpjpe_matrix(keypoint_distances(truth, output))
    sim = np.maximum(0.0, 1.0 - mpjpe / z)
    return np.where(np.isnan(sim), 0.0, sim)
