"""Outlier keypoints of a detection, against a body (paper 3.3.1, made strict).

Two tests, both against the body the detection was associated with:

- **Bones**: each rigid bone of the model with both ends detected (upper arm, forearm,
  thigh, shank, shoulder and hip width) has a measured length L and the body's length
  L_b. It is implausible when ``|L − L_b| > max(rel · L_b, abs_m)``. Of the keypoints
  in implausible bones, the one with the most implausible minus plausible bones is
  removed (a wrist in a broken forearm, not the elbow whose upper arm is fine; ties: the
  one farther from the prediction), and the test repeats until every bone is plausible.
- **Prediction gate**: a keypoint farther than ``gate_m`` from the body's predicted
  position of that keypoint is removed (used once the body is confirmed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["OutlierResult", "remove_outliers", "remove_outliers_batch"]


@dataclass(frozen=True)
class OutlierResult:
    """Cleaned keypoints (K, 3) with removed ones set to NaN, and the removed indices."""

    keypoints_m: NDArray[np.float64]
    removed: tuple[int, ...]


def remove_outliers(
    keypoints_m: NDArray[np.floating],
    bones: list[tuple[int, int, float]],
    *,
    rel: float,
    abs_m: float,
    predicted_m: NDArray[np.floating] | None = None,
    gate_m: float | None = None,
) -> OutlierResult:
    """Remove implausible keypoints of one detection.

    Args:
        keypoints_m: (K, 3), NaN where missing.
        bones: (index a, index b, expected length in m) of the body's rigid bones.
        rel, abs_m: the bone tolerance (relative, and its absolute floor).
        predicted_m: (K, 3) predicted pose of the body, or ``None``.
        gate_m: prediction gate, or ``None`` to skip that test.
    """
    x = np.array(keypoints_m, dtype=float)
    removed: list[int] = []
    far = np.zeros(len(x))
    if predicted_m is not None:
        d = x - np.asarray(predicted_m, dtype=float)
        far = np.sqrt(np.einsum("kc,kc->k", d, d))
        far = np.where(np.isfinite(far), far, 0.0)
        if gate_m is not None:
            for g in np.flatnonzero(far > gate_m):
                x[g] = np.nan
                removed.append(int(g))
    if bones:
        ia = np.array([bn[0] for bn in bones])
        ib = np.array([bn[1] for bn in bones])
        length = np.array([bn[2] for bn in bones])
        tol = np.maximum(rel * length, abs_m)
        n = len(x)
        ends = np.concatenate([ia, ib])
        while True:
            d = x[ia] - x[ib]
            err = np.abs(np.sqrt(np.einsum("mc,mc->m", d, d)) - length)  # NaN if an end is gone
            bad = err > tol
            if not bad.any():
                break
            good = err <= tol
            votes = np.bincount(ends, weights=np.tile(bad.astype(float) - good, 2), minlength=n)
            involved = np.bincount(ends, weights=np.tile(bad.astype(float), 2), minlength=n) > 0
            score = np.where(involved, votes, -np.inf)
            worst = np.flatnonzero(score == score.max())
            k = int(worst[np.argmax(far[worst])])
            x[k] = np.nan
            removed.append(k)
    return OutlierResult(x, tuple(removed))


def remove_outliers_batch(
    keypoints_m: NDArray[np.floating],
    bones: list[tuple[int, int, float]],
    *,
    rel: float,
    abs_m: float,
    predicted_m: NDArray[np.floating] | None = None,
    gate_m: float | None = None,
) -> tuple[NDArray[np.float64], int]:
    """:func:`remove_outliers` for D detections (D, K, 3) of one body.

    The common case, no implausible bone, is decided for all detections at once; only
    detections with an implausible bone go through the one-by-one removal.

    Returns:
        The cleaned detections (D, K, 3) and the number of keypoints removed.
    """
    x = np.array(keypoints_m, dtype=float)
    removed = 0
    if predicted_m is not None and gate_m is not None:
        diff = x - np.asarray(predicted_m, dtype=float)
        far = np.sqrt(np.einsum("dkc,dkc->dk", diff, diff)) > gate_m  # NaN compares False
        removed += int(far.sum())
        x[far] = np.nan
    if not bones:
        return x, removed
    ia = np.array([b[0] for b in bones])
    ib = np.array([b[1] for b in bones])
    length = np.array([b[2] for b in bones])
    tol = np.maximum(rel * length, abs_m)
    diff = x[:, ia] - x[:, ib]
    measured = np.sqrt(np.einsum("dmc,dmc->dm", diff, diff))
    suspect = np.flatnonzero((np.abs(measured - length) > tol).any(axis=1))
    for d in suspect:
        res = remove_outliers(x[d], bones, rel=rel, abs_m=abs_m, predicted_m=predicted_m)
        x[d] = res.keypoints_m
        removed += len(res.removed)
    return x, removed
