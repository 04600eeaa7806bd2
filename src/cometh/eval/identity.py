"""Identity metrics IDF1, IDP, IDR (Ristani et al. 2016), with TrackEval's conventions.

A truth person and an output person *co-occur* in a step when their similarity is at
least the threshold (0.5); no per-step assignment is made. With ``m(g, p)`` the number
of steps in which truth id ``g`` and output id ``p`` co-occur, the truth and output ids
are paired one-to-one, once for the whole sequence, so as to maximise
``IDTP = Σ_paired m(g, p)`` (a rectangular Hungarian assignment). Then
``IDFN = (truth person-frames) − IDTP``, ``IDFP = (output person-frames) − IDTP``,

    IDR  = IDTP / max(1, IDTP + IDFN)
    IDP  = IDTP / max(1, IDTP + IDFP)
    IDF1 = IDTP / max(1, IDTP + IDFN/2 + IDFP/2)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from cometh.eval.scored import ScoredSequence

__all__ = ["IdentityResult", "identity"]


@dataclass(frozen=True)
class IdentityResult:
    """Identity figures of one sequence.

    Attributes:
        threshold: similarity threshold of a co-occurrence.
        idtp, idfn, idfp: identity true positive, false negative, false positive
            person-frames.
        idf1, idp, idr: identity F1, precision and recall in [0, 1].
    """

    threshold: float
    idtp: int
    idfn: int
    idfp: int
    idf1: float
    idp: float
    idr: float


def identity(seq: ScoredSequence, threshold: float = 0.5) -> IdentityResult:
    """IDF1, IDP, IDR of a sequence (see the module docstring for the definition).

    Args:
        seq: ids and similarities per step.
        threshold: similarity needed for a co-occurrence (TrackEval's default 0.5).
    """
    nt = max(seq.num_tracker_ids, 1)
    keys: list[NDArray[np.intp]] = [np.zeros(0, dtype=np.intp)]
    for g, p, s in zip(seq.gt_ids, seq.tracker_ids, seq.similarity, strict=True):
        r, c = np.nonzero(s >= threshold)
        keys.append(g[r] * nt + p[c])
    key = np.concatenate(keys)
    idtp = 0
    if key.size:
        pair_keys, together = np.unique(key, return_counts=True)
        g_labels, g_idx = np.unique(pair_keys // nt, return_inverse=True)
        p_labels, p_idx = np.unique(pair_keys % nt, return_inverse=True)
        co = np.zeros((g_labels.size, p_labels.size))
        co[g_idx, p_idx] = together
        r, c = linear_sum_assignment(co, maximize=True)
        idtp = int(co[r, c].sum())
    idfn = seq.num_gt_dets - idtp
    idfp = seq.num_tracker_dets - idtp
    return IdentityResult(
        threshold=float(threshold),
        idtp=idtp,
        idfn=idfn,
        idfp=idfp,
        idf1=idtp / max(1.0, idtp + 0.5 * idfn + 0.5 * idfp),
        idp=idtp / max(1, idtp + idfp),
        idr=idtp / max(1, idtp + idfn),
    )
