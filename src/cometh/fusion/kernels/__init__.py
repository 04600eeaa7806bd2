"""Compiled (numba) per-tick kernels of the fuser, one module per stage.

Each kernel computes exactly what its numpy reference computes — the tests hold them
equal on random inputs — but without numpy's per-call overhead, which dominates on the
fuser's small arrays (12 keypoints × 3 coordinates, a few dozen detections per tick):

- :func:`kappa2_cost` — :func:`cometh.fusion.association.association_cost`, optionally
  the minimum over a whole-skeleton left/right swap;
- :func:`clean_rows` — :func:`cometh.fusion.swap.correct_swaps` (for the rows of
  confirmed bodies) followed by :func:`cometh.fusion.outliers.remove_outliers_batch`;
- :func:`qp_terms`, :func:`step_box` — :func:`cometh.fusion.qp.build_qp_batch`'s H and
  g, and :func:`cometh.fusion.qp.step_bounds_batch`; :func:`step_fit` and
  :func:`ik_progress` — the residuals and stopping rules of an IK step;
- :func:`filter_detections` — the filters and weights of pre-processing;
- :func:`merge_rows` — the per-body weighted means of :mod:`cometh.fusion.merge`;
- :func:`information` — the diagonal of an IK fit's information matrix;
- :func:`hungarian` — ``scipy.optimize.linear_sum_assignment`` for the small matrices
  of one device's detections against the bodies, and :func:`assign_by_group` —
  :func:`cometh.fusion.association.assign` for every device at once.
- :func:`ca_predict`, :func:`kalman_correct` — :func:`cometh.fusion.kalman.predict` and
  :func:`cometh.fusion.kalman.update`, in place; :func:`correct_states` — the fuser's
  measurement step (difference, correction, step, clip) on its stacked states.
- :func:`cometh.fusion.kernels.fit.ik_fit` — the whole IK fit of a tick in one call.
"""

from __future__ import annotations

from cometh.fusion.kernels.association import (
    assign_by_group,
    hungarian,
    kappa2_cost,
    mean_distances,
    quantile_cost,
)
from cometh.fusion.kernels.cleaning import clean_rows, filter_detections, merge_rows
from cometh.fusion.kernels.ik import ik_progress, information, qp_terms, step_box, step_fit
from cometh.fusion.kernels.kalman import ca_predict, correct_states, kalman_correct

__all__ = [
    "assign_by_group",
    "ca_predict",
    "clean_rows",
    "correct_states",
    "filter_detections",
    "hungarian",
    "ik_progress",
    "information",
    "kalman_correct",
    "kappa2_cost",
    "mean_distances",
    "merge_rows",
    "qp_terms",
    "quantile_cost",
    "step_box",
    "step_fit",
]
