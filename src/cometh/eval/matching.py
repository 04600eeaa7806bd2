"""Pairing of output frames with truth frames by timestamp.

Every truth frame is paired with at most one output frame and vice versa. Candidate pairs
are those with ``|t_truth − t_output| ≤ tolerance`` (plus a 1 ns slack so that a
timestamp written with rounding error still pairs); they are accepted greedily from the
smallest time difference up (ties: earlier truth frame, then earlier output frame), each
frame at most once. So each truth frame gets its nearest output frame unless a closer
truth frame took it first.

A truth frame left without an output frame is still scored: all its people are missed.
An output frame left without a truth frame is not scored (the truth may simply be
sampled at a lower rate); the count is reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cometh.errors import EvaluationError

__all__ = ["TIME_SLACK_S", "FramePairing", "pair_frames"]

TIME_SLACK_S = 1e-9
"""Added to the tolerance so that rounding in written timestamps does not unpair frames."""


@dataclass(frozen=True)
class FramePairing:
    """Which output frame each truth frame is scored against.

    Attributes:
        output_index: (N_truth,) index into the output frames, or -1 for none.
        num_output_frames: number of output frames offered.
    """

    output_index: NDArray[np.intp]
    num_output_frames: int

    @property
    def num_paired(self) -> int:
        """Truth frames that have an output frame."""
        return int(np.count_nonzero(self.output_index >= 0))

    @property
    def num_truth_unpaired(self) -> int:
        """Truth frames without an output frame (all their people count as missed)."""
        return int(self.output_index.size - self.num_paired)

    @property
    def num_output_unpaired(self) -> int:
        """Output frames no truth frame was paired with (not scored)."""
        return self.num_output_frames - self.num_paired


def _times(values: NDArray[np.floating], what: str) -> NDArray[np.float64]:
    t = np.asarray(values, dtype=float)
    if t.ndim != 1:
        raise EvaluationError(f"{what} timestamps must be a 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise EvaluationError(f"{what} timestamps must be finite")
    return t


def pair_frames(
    truth_times: NDArray[np.floating], output_times: NDArray[np.floating], tolerance_s: float
) -> FramePairing:
    """Pair truth and output frames one-to-one by nearest timestamp within a tolerance.

    Args:
        truth_times: (N,) truth timestamps in seconds, any order.
        output_times: (M,) output timestamps in seconds, any order.
        tolerance_s: largest accepted ``|t_truth − t_output|`` in seconds (≥ 0).

    Returns:
        The pairing; indices refer to the arrays as given.
    """
    tol = float(tolerance_s)
    if not math.isfinite(tol) or tol < 0.0:
        raise EvaluationError(f"tolerance must be a non-negative number of seconds, got {tol!r}")
    tt = _times(truth_times, "truth")
    ot = _times(output_times, "output")
    result = np.full(tt.size, -1, dtype=np.intp)
    if tt.size == 0 or ot.size == 0:
        return FramePairing(result, int(ot.size))
    order = np.argsort(ot, kind="stable")
    sorted_ot = ot[order]
    lo = np.searchsorted(sorted_ot, tt - tol - TIME_SLACK_S, side="left")
    hi = np.searchsorted(sorted_ot, tt + tol + TIME_SLACK_S, side="right")
    counts = hi - lo
    if counts.sum() == 0:
        return FramePairing(result, int(ot.size))
    # Every candidate pair (truth i, sorted output j) with lo[i] <= j < hi[i].
    cand_truth = np.repeat(np.arange(tt.size), counts)
    starts = np.cumsum(counts) - counts
    cand_sorted = lo[cand_truth] + (np.arange(cand_truth.size) - starts[cand_truth])
    cand_output = order[cand_sorted]
    gap = np.abs(tt[cand_truth] - ot[cand_output])
    keep = gap <= tol + TIME_SLACK_S
    cand_truth, cand_output, gap = cand_truth[keep], cand_output[keep], gap[keep]
    ranking = np.lexsort((cand_output, cand_truth, gap))
    output_used = np.zeros(ot.size, dtype=bool)
    for k in ranking:
        i, j = cand_truth[k], cand_output[k]
        if result[i] < 0 and not output_used[j]:
            result[i] = j
            output_used[j] = True
    return FramePairing(result, int(ot.size))
