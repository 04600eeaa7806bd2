"""Cleaning and merging of the tick's detections into one target set per body.

For the R detections assigned to B bodies in a tick (paper 3.3.1, done as one batch):
a confirmed body's detections are first un-swapped left/right against its prediction
(:func:`cometh.fusion.swap.correct_swaps`), then implausible keypoints are removed
(:func:`cometh.fusion.outliers.remove_outliers_batch`: bones against the body's
calibrated lengths, and, for a confirmed body, the prediction gate) — both by the compiled
:func:`cometh.fusion.kernels.clean_rows`, which computes the same. The remaining
keypoints of a body's detections are merged into one target per keypoint, the weighted
mean

    x̄_bk = Σ_r w_rk x_rk / W_bk,   W_bk = Σ_r w_rk   (r over body b's detections),

which with the total weight W_bk is all the collapsed IK QP needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cometh.fusion.config import FusionConfig
from cometh.fusion.kernels import clean_rows, merge_rows
from cometh.fusion.outliers import BoneSet
from cometh.fusion.swap import swap_matrix

__all__ = ["MergedTargets", "merge_detections", "undo_swaps"]


@dataclass(frozen=True)
class MergedTargets:
    """Per-body targets of one tick.

    Attributes:
        targets_m: (B, N, 3) weighted-mean target of each keypoint, 0 where unseen.
        weights: (B, N) total weight W_bk (1/m²), 0 where unseen.
        cleaned_m: (R, N, 3) the cleaned detections (NaN where removed or missing).
        gated_m: (R, N, 3) the detections after the swap correction and the prediction
            gate, before the bone test (for the calibration: the bone test against a
            body's current lengths would censor its own measurements).
        swaps: detections un-swapped; removed: keypoints removed as outliers.
    """

    targets_m: NDArray[np.float64]
    weights: NDArray[np.float64]
    cleaned_m: NDArray[np.float64]
    gated_m: NDArray[np.float64]
    swaps: int
    removed: int


def _row_predictions(
    predicted_m: NDArray[np.floating], owner: NDArray[np.intp], fresh: NDArray[np.bool_] | None
) -> NDArray[np.float64]:
    """(R, N, 3) each detection's body's prediction, NaN where not ``fresh``."""
    pred = np.asarray(predicted_m, dtype=float)[owner]
    if fresh is not None:
        pred = np.where(np.asarray(fresh, dtype=bool)[owner][..., None], pred, np.nan)
    return np.ascontiguousarray(pred)


def undo_swaps(
    keypoints_m: NDArray[np.floating],
    owner: NDArray[np.intp],
    predicted_m: NDArray[np.floating],
    confirmed: NDArray[np.bool_],
    names: tuple[str, ...],
    config: FusionConfig,
    fresh: NDArray[np.bool_] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The swap step of :func:`merge_detections` alone: (R, N, 3) the detections with
    their left/right swaps against their body's prediction undone (confirmed bodies), and
    (R,) the row of :func:`~cometh.fusion.swap.swap_matrix` applied to each (−1: none).
    For a step that needs each keypoint's own prediction before the cleaning
    (fusion.occlusion); then merge with ``swaps_undone=True``."""
    x = np.array(keypoints_m, dtype=float)
    n_r, n_k = x.shape[0], x.shape[1]
    swapped = np.empty(n_r, dtype=np.int64)
    none = np.zeros(0, dtype=np.int64)
    clean_rows(
        x, _row_predictions(predicted_m, owner, fresh),
        np.ascontiguousarray(np.asarray(confirmed, dtype=bool)[owner]), swap_matrix(names),
        config.swap_margin, np.inf, none, none, np.zeros((n_r, 0)), 0.0, 0.0,
        np.empty((n_r, n_k), dtype=bool), swapped, np.empty_like(x),
    )  # fmt: skip
    return x, swapped


def merge_detections(
    keypoints_m: NDArray[np.floating],
    weights: NDArray[np.floating],
    owner: NDArray[np.intp],
    predicted_m: NDArray[np.floating],
    confirmed: NDArray[np.bool_],
    bone_lengths_m: NDArray[np.floating],
    names: tuple[str, ...],
    bones: BoneSet,
    config: FusionConfig,
    fresh: NDArray[np.bool_] | None = None,
    swaps_undone: bool = False,
) -> MergedTargets:
    """Clean the detections and merge them per body.

    Args:
        keypoints_m: (R, N, 3) detections, NaN where missing; weights: (R, N).
        owner: (R,) index in 0..B-1 of each detection's body.
        predicted_m: (B, N, 3) each body's predicted pose; confirmed: (B,) its status.
        bone_lengths_m: (B, M) each body's lengths of the M ``bones`` (m).
        names: the N keypoint names (for the left/right permutations).
        fresh: (B, N) whether each body observed each keypoint recently; the swap test
            and the prediction gate use only those (a keypoint unseen for a while has no
            reliable prediction, and gating on it would lock a wrong one in). ``None``:
            all.
        swaps_undone: the swaps were undone already (:func:`undo_swaps`): none is tested.
    """
    cfg = config
    x = np.array(keypoints_m, dtype=float)
    w = np.asarray(weights, dtype=float)
    n_b, n_r = predicted_m.shape[0], x.shape[0]
    pred = _row_predictions(predicted_m, owner, fresh)
    conf = np.ascontiguousarray(np.asarray(confirmed, dtype=bool)[owner])
    perm_rows = swap_matrix(names)
    lengths = np.ascontiguousarray(np.asarray(bone_lengths_m, dtype=float)[owner])
    removed = np.zeros(x.shape[:2], dtype=bool)
    swapped = np.zeros(n_r, dtype=np.int64)
    gated = np.empty_like(x)
    if swaps_undone:  # no permutation to test
        perm_rows = np.zeros((0, x.shape[1]), dtype=np.int64)
    clean_rows(
        x, pred, conf, perm_rows, cfg.swap_margin, cfg.keypoint_gate_m, bones.a, bones.b,
        lengths, cfg.bone_tolerance, cfg.bone_tolerance_m, removed, swapped, gated,
    )  # fmt: skip
    targets = np.zeros((n_b, x.shape[1], 3))
    wsum = np.zeros((n_b, x.shape[1]))
    merge_rows(x, np.ascontiguousarray(w), np.asarray(owner, dtype=np.int64), targets, wsum)
    return MergedTargets(targets, wsum, x, gated, int((swapped >= 0).sum()), int(removed.sum()))
