"""CLEAR MOT metrics (Bernardin & Stiefelhagen 2008) with TrackEval's conventions.

A truth and an output person can match in a step when their similarity is at least the
threshold (α = 0.5, minus the float64 epsilon). Per step, one Hungarian assignment
maximises ``1000 · [p continues g's match of the previous step] + S``: keeping last
step's match always wins over a better similarity. Then:

- **IDSW** (identity switch): a matched truth id whose output id differs from the output
  id it was last matched to (at any earlier step).
- **Frag** (fragmentation): per truth id, the number of times its tracked stretch starts
  again after an interruption (= stretches − 1, summed over ids). "Tracked in the previous
  step" is reset at every step that has both truth and output people; a step with no truth
  or no output people leaves it unchanged (as TrackEval does).
- ``MOTA = (TP − FP − IDSW) / max(1, TP + FN)``, ``MODA = (TP − FP) / max(1, TP + FN)``,
  ``MOTP = Σ_TP S / max(1, TP)`` (mean similarity of the matches).
  With no truth person-frame at all both are 0 (TrackEval's convention), not −FP.
- **MT / PT / ML**: truth ids matched in > 80 %, in 20–80 %, in < 20 % of their steps.

FP and FN here are the false-positive and missed person-frames at α = 0.5.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from cometh.eval.scored import ScoredSequence

__all__ = ["ClearResult", "clear"]

_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class ClearResult:
    """CLEAR MOT figures of one sequence.

    Attributes:
        threshold: similarity threshold of a match.
        tp, fn, fp: matched, missed and false-positive person-frames.
        idsw: identity switches. frag: fragmentations.
        mota, moda: multiple object tracking / detection accuracy (≤ 1).
        motp: mean similarity of the matches, in [0, 1].
        mt, pt, ml: mostly tracked, partly tracked, mostly lost truth ids.
        num_steps: time steps scored.
    """

    threshold: float
    tp: int
    fn: int
    fp: int
    idsw: int
    frag: int
    mota: float
    moda: float
    motp: float
    mt: int
    pt: int
    ml: int
    num_steps: int


def step_assignment(
    p: NDArray[np.intp], s: NDArray[np.float64], previous: NDArray[np.intp], threshold: float
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """CLEAR's matching in one step: rows (truth) and columns (output) of the Hungarian
    assignment maximising ``1000 · [p is the truth's match of the previous step] + S``
    among the pairs with ``S ≥ threshold`` (``previous``: per truth row the output id
    matched in the previous step, -1 for none)."""
    eligible = s >= threshold - _EPS
    score = np.where(eligible, 1000.0 * (p[np.newaxis, :] == previous[:, np.newaxis]) + s, 0.0)
    r, c = linear_sum_assignment(-score)
    keep = score[r, c] > 0 + _EPS
    return r[keep], c[keep]


def clear(seq: ScoredSequence, threshold: float = 0.5) -> ClearResult:
    """CLEAR MOT metrics of a sequence (see the module docstring for the definition).

    Args:
        seq: ids and similarities per step, in time order.
        threshold: similarity needed for a match (TrackEval's default 0.5).
    """
    ng = seq.num_gt_ids
    gt_steps = np.zeros(ng, dtype=np.intp)  # steps each truth id appears in
    gt_matched = np.zeros(ng, dtype=np.intp)  # steps each truth id is matched in
    gt_stretches = np.zeros(ng, dtype=np.intp)  # tracked stretches per truth id
    last_match = np.full(ng, -1, dtype=np.intp)  # output id of the latest match, ever
    prev_step = np.full(ng, -1, dtype=np.intp)  # output id matched in the previous step
    tp = fn = fp = idsw = 0
    sim_sum = 0.0
    for g, p, s in zip(seq.gt_ids, seq.tracker_ids, seq.similarity, strict=True):
        if g.size == 0:
            fp += p.size
            continue
        gt_steps[g] += 1
        if p.size == 0:
            fn += g.size
            continue
        r, c = step_assignment(p, s, prev_step[g], threshold)
        mg, mp = g[r], p[c]
        before = last_match[mg]
        idsw += int(np.count_nonzero((before >= 0) & (before != mp)))
        gt_matched[mg] += 1
        was_tracked = prev_step >= 0
        last_match[mg] = mp
        prev_step[:] = -1
        prev_step[mg] = mp
        gt_stretches += (~was_tracked) & (prev_step >= 0)
        tp += mg.size
        fn += g.size - mg.size
        fp += p.size - mg.size
        sim_sum += float(s[r, c].sum())
    seen = gt_steps > 0
    ratio = gt_matched[seen] / gt_steps[seen]
    mt = int(np.count_nonzero(ratio > 0.8))
    pt = int(np.count_nonzero(ratio >= 0.2)) - mt
    frag = int(np.maximum(gt_stretches - 1, 0).sum())
    denom = max(1, tp + fn)
    if seq.num_gt_dets == 0:  # no truth at all: TrackEval reports MOTA = MODA = 0
        denom, tp_minus_fp, idsw_term = 1, 0, 0
    else:
        tp_minus_fp, idsw_term = tp - fp, idsw
    return ClearResult(
        threshold=float(threshold),
        tp=tp,
        fn=fn,
        fp=fp,
        idsw=idsw,
        frag=frag,
        mota=(tp_minus_fp - idsw_term) / denom,
        moda=tp_minus_fp / denom,
        motp=sim_sum / max(1, tp),
        mt=mt,
        pt=pt,
        ml=ng - mt - pt,
        num_steps=seq.num_timesteps,
    )
