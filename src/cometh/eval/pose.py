"""Pose accuracy of matched people: MPJPE overall and per keypoint, PCK.

The pairs are the standard-HOTA matches that are true positives at α = 0.5 (similarity
≥ 0.5; :meth:`cometh.eval.hota.HotaMatches.at_alpha`), whatever ``--metric`` says, so
these figures do not change with the HOTA variant. For every matched pair and keypoint
``k`` with distance ``d_k = ‖g_k − p_k‖`` (metres):

- **MPJPE** = mean of ``d_k`` over every (pair, keypoint) present in both skeletons
  (pooled, so a pair counts once per comparable keypoint); per keypoint, the mean over
  the pairs in which that keypoint is present in both. NaN when there is nothing to
  average.
- **PCK@τ** = fraction of the truth keypoints of matched pairs (present in the truth)
  whose output keypoint is present and within ``d_k ≤ τ``; an output keypoint that is
  missing counts as wrong. τ = 0.05, 0.10 and 0.15 m by default.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cometh.eval.hota import HotaMatches

__all__ = ["PCK_THRESHOLDS_M", "PoseResult", "pose_accuracy"]

FloatArray = NDArray[np.float64]

PCK_THRESHOLDS_M: tuple[float, ...] = (0.05, 0.10, 0.15)
"""Default PCK distance thresholds, metres."""


@dataclass(frozen=True)
class PoseResult:
    """Keypoint accuracy over the matched pairs.

    Attributes:
        keypoint_names: the K keypoints.
        num_pairs: matched (truth, output) person-frames used.
        mpjpe_m: pooled mean keypoint error in metres (NaN without data).
        mpjpe_per_keypoint_m: (K,) mean error of each keypoint in metres (NaN without data).
        pck_thresholds_m: (J,) PCK thresholds in metres.
        pck: (J,) fraction of truth keypoints within each threshold (NaN without data).
    """

    keypoint_names: tuple[str, ...]
    num_pairs: int
    mpjpe_m: float
    mpjpe_per_keypoint_m: FloatArray
    pck_thresholds_m: FloatArray
    pck: FloatArray


def _mean(total: FloatArray, count: NDArray[np.intp]) -> FloatArray:
    out = np.full(np.shape(total), np.nan)
    np.divide(total, count, out=out, where=count > 0)
    return out


def pose_accuracy(
    gt_keypoints: Sequence[FloatArray],
    tracker_keypoints: Sequence[FloatArray],
    matches: HotaMatches,
    keypoint_names: Sequence[str],
    alpha: float = 0.5,
    thresholds_m: Sequence[float] = PCK_THRESHOLDS_M,
) -> PoseResult:
    """MPJPE and PCK over the matches that are true positives at ``alpha``.

    Args:
        gt_keypoints: per step, (G_t, K, 3) truth skeletons in metres, NaN missing.
        tracker_keypoints: per step, (T_t, K, 3) output skeletons in metres.
        matches: the standard-HOTA matches of that sequence.
        keypoint_names: the K keypoint names.
        alpha: similarity threshold selecting the pairs.
        thresholds_m: PCK thresholds in metres.
    """
    k = len(keypoint_names)
    ok = matches.at_alpha(alpha)
    step, row, col = matches.step[ok], matches.row[ok], matches.col[ok]
    gt_start = np.cumsum([0, *(a.shape[0] for a in gt_keypoints)])
    tr_start = np.cumsum([0, *(a.shape[0] for a in tracker_keypoints)])
    gt_all = np.concatenate([np.zeros((0, k, 3)), *gt_keypoints])
    tr_all = np.concatenate([np.zeros((0, k, 3)), *tracker_keypoints])
    g = gt_all[gt_start[step] + row]  # (P, K, 3)
    p = tr_all[tr_start[step] + col]
    dist = np.linalg.norm(g - p, axis=2)  # (P, K), NaN where either is missing
    both = ~np.isnan(dist)
    d0 = np.where(both, dist, 0.0)
    per_kp = _mean(d0.sum(axis=0), both.sum(axis=0))
    overall = _mean(np.array(d0.sum()), np.array(both.sum()))
    thr = np.asarray(thresholds_m, dtype=float)
    truth_present = ~np.isnan(g).any(axis=2)
    within = (both[np.newaxis] & (d0[np.newaxis] <= thr[:, np.newaxis, np.newaxis])).sum(
        axis=(1, 2)
    )
    pck = _mean(within.astype(float), np.full(thr.shape, truth_present.sum()))
    return PoseResult(
        keypoint_names=tuple(keypoint_names),
        num_pairs=int(step.size),
        mpjpe_m=float(overall),
        mpjpe_per_keypoint_m=per_kp,
        pck_thresholds_m=thr,
        pck=pck,
    )
