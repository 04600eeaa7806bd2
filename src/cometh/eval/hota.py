"""Standard HOTA (Luiten et al., IJCV 2021), with the conventions of TrackEval.

Input: a :class:`~cometh.eval.scored.ScoredSequence` (per step ids and similarity
``S`` in [0, 1]). With ``ε`` the float64 machine epsilon:

1. **Global alignment.** For every truth id ``g`` and output id ``p``, with per step
   ``IoU_t(g, p) = S / (Σ_row S + Σ_col S − S)`` (0 where the denominator is ≤ ε),
   ``A(g, p) = Σ_t IoU_t / (n_g + n_p − Σ_t IoU_t)``, where ``n_g``, ``n_p`` count the
   steps in which each id appears.
2. **Matching.** Per step, one Hungarian assignment maximising ``A(g, p) · S(g, p)``.
   It does not depend on α.
3. **Per α** in 0.05, 0.10, …, 0.95 (19 values): a matched pair is a true positive when
   ``S ≥ α − ε``. TP, FN = (truth person-frames) − TP, FP = (output person-frames) − TP.
   ``DetRe = TP/max(1, TP+FN)``, ``DetPr = TP/max(1, TP+FP)``,
   ``DetA = TP/max(1, TP+FN+FP)``. With ``c(g, p)`` the number of true positives pairing
   ``g`` and ``p``: ``AssA = Σ c · c/max(1, n_g + n_p − c) / max(1, TP)`` (the TP-weighted
   mean of the association Jaccard), ``AssRe`` and ``AssPr`` likewise with ``c/max(1, n_g)``
   and ``c/max(1, n_p)``. ``LocA = max(1e-10, Σ_TP S) / max(1e-10, TP)`` (so 1 when there is
   no TP, as in TrackEval). ``HOTA = √(DetA · AssA)``.
4. The reported figures are means over α; ``HOTA(0)``, ``LocA(0)`` are the values at
   α = 0.05 and ``HOTALocA(0)`` their product.

Everything after the per-step Hungarian is vectorised over α and over matched pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from cometh.eval.scored import ScoredSequence

__all__ = [
    "STANDARD_ALPHAS",
    "HotaMatches",
    "HotaResult",
    "hota",
    "hota_from_matches",
    "hota_matches",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_EPS = float(np.finfo(float).eps)

STANDARD_ALPHAS: tuple[float, ...] = tuple(np.arange(0.05, 0.99, 0.05).tolist())
"""The 19 thresholds 0.05…0.95 (the exact float values TrackEval uses)."""


@dataclass(frozen=True)
class HotaResult:
    """Every HOTA quantity per α; the properties are the means over α.

    Attributes:
        variant: ``"standard"`` or ``"paper"``.
        alphas: (A,) similarity thresholds.
        hota_alpha, deta_alpha, assa_alpha, detre_alpha, detpr_alpha, assre_alpha,
        asspr_alpha, loca_alpha: (A,) values in [0, 1].
        tp_alpha, fn_alpha, fp_alpha: (A,) person-frame counts.
    """

    variant: str
    alphas: FloatArray
    hota_alpha: FloatArray
    deta_alpha: FloatArray
    assa_alpha: FloatArray
    detre_alpha: FloatArray
    detpr_alpha: FloatArray
    assre_alpha: FloatArray
    asspr_alpha: FloatArray
    loca_alpha: FloatArray
    tp_alpha: IntArray
    fn_alpha: IntArray
    fp_alpha: IntArray

    @property
    def hota(self) -> float:
        return float(np.mean(self.hota_alpha))

    @property
    def deta(self) -> float:
        return float(np.mean(self.deta_alpha))

    @property
    def assa(self) -> float:
        return float(np.mean(self.assa_alpha))

    @property
    def detre(self) -> float:
        return float(np.mean(self.detre_alpha))

    @property
    def detpr(self) -> float:
        return float(np.mean(self.detpr_alpha))

    @property
    def assre(self) -> float:
        return float(np.mean(self.assre_alpha))

    @property
    def asspr(self) -> float:
        return float(np.mean(self.asspr_alpha))

    @property
    def loca(self) -> float:
        return float(np.mean(self.loca_alpha))

    @property
    def hota_0(self) -> float:
        """HOTA at the lowest threshold."""
        return float(self.hota_alpha[0])

    @property
    def loca_0(self) -> float:
        """LocA at the lowest threshold."""
        return float(self.loca_alpha[0])

    @property
    def hotaloca_0(self) -> float:
        """HOTA(0) · LocA(0)."""
        return self.hota_0 * self.loca_0


@dataclass(frozen=True)
class HotaMatches:
    """The per-step Hungarian matches of standard HOTA (before any α threshold).

    Attributes:
        step: (P,) time step of each matched pair.
        row: (P,) index of the truth person within its step.
        col: (P,) index of the output person within its step.
        gt_id: (P,) truth id; tracker_id: (P,) output id.
        similarity: (P,) similarity of the pair.
        gt_count: (num_gt_ids,) steps in which each truth id appears.
        tracker_count: (num_tracker_ids,) steps in which each output id appears.
    """

    step: IntArray
    row: IntArray
    col: IntArray
    gt_id: IntArray
    tracker_id: IntArray
    similarity: FloatArray
    gt_count: FloatArray
    tracker_count: FloatArray

    def at_alpha(self, alpha: float) -> NDArray[np.bool_]:
        """(P,) which matches are true positives at threshold ``alpha`` (S ≥ α − ε)."""
        return self.similarity >= alpha - _EPS


@dataclass(frozen=True)
class _StepPairs:
    """Every (truth, output) pair of every step, row-major within a step, in step order.

    Attributes:
        key: (Q,) gt_id · max(1, num_tracker_ids) + tracker_id.
        iou: (Q,) the per-step IoU-normalised similarity of the pair.
        offsets: (N + 1,) start of each step's pairs in ``key`` / ``iou``.
    """

    key: IntArray
    iou: FloatArray
    offsets: IntArray


def _step_pairs(seq: ScoredSequence) -> _StepPairs:
    nt = max(seq.num_tracker_ids, 1)
    keys: list[IntArray] = [np.zeros(0, dtype=np.intp)]
    ious: list[FloatArray] = [np.zeros(0)]
    sizes = np.zeros(seq.num_timesteps + 1, dtype=np.intp)
    for t, (g, p, s) in enumerate(zip(seq.gt_ids, seq.tracker_ids, seq.similarity, strict=True)):
        if s.size == 0:
            continue
        denom = s.sum(0)[np.newaxis, :] + s.sum(1)[:, np.newaxis] - s
        iou = np.zeros_like(s)
        ok = denom > 0 + _EPS
        iou[ok] = s[ok] / denom[ok]
        keys.append((g[:, np.newaxis] * nt + p[np.newaxis, :]).ravel())
        ious.append(iou.ravel())
        sizes[t + 1] = s.size
    return _StepPairs(np.concatenate(keys), np.concatenate(ious), np.cumsum(sizes))


def hota_matches(seq: ScoredSequence) -> HotaMatches:
    """Steps 1 and 2 of standard HOTA: global alignment, then per-step Hungarian."""
    empty = np.zeros(0, dtype=np.intp)
    gt_count = np.bincount(np.concatenate([empty, *seq.gt_ids]), minlength=seq.num_gt_ids)
    tr_count = np.bincount(np.concatenate([empty, *seq.tracker_ids]), minlength=seq.num_tracker_ids)
    pairs = _step_pairs(seq)
    uniq, inverse = np.unique(pairs.key, return_inverse=True)
    # bincount sums in array order, i.e. step by step, like an accumulation over time.
    potential = np.bincount(inverse, weights=pairs.iou, minlength=uniq.size)
    nt = max(seq.num_tracker_ids, 1)
    align = potential / (gt_count[uniq // nt] + tr_count[uniq % nt] - potential)
    align_flat = align[inverse]
    steps, rows, cols, gids, tids = [empty], [empty], [empty], [empty], [empty]
    sims: list[FloatArray] = [np.zeros(0)]
    for t, s in enumerate(seq.similarity):
        if s.size == 0:
            continue
        score = align_flat[pairs.offsets[t] : pairs.offsets[t + 1]].reshape(s.shape) * s
        r, c = linear_sum_assignment(-score)
        steps.append(np.full(r.size, t, dtype=np.intp))
        rows.append(r.astype(np.intp))
        cols.append(c.astype(np.intp))
        gids.append(seq.gt_ids[t][r])
        tids.append(seq.tracker_ids[t][c])
        sims.append(s[r, c])
    return HotaMatches(
        step=np.concatenate(steps),
        row=np.concatenate(rows),
        col=np.concatenate(cols),
        gt_id=np.concatenate(gids),
        tracker_id=np.concatenate(tids),
        similarity=np.concatenate(sims),
        gt_count=gt_count.astype(float),
        tracker_count=tr_count.astype(float),
    )


def hota_from_matches(
    matches: HotaMatches,
    num_gt_dets: int,
    num_tracker_dets: int,
    alphas: tuple[float, ...] = STANDARD_ALPHAS,
) -> HotaResult:
    """Step 3 of standard HOTA: threshold the matches at every α and score them."""
    a = np.asarray(alphas, dtype=float)
    tp_mask = matches.similarity[np.newaxis, :] >= a[:, np.newaxis] - _EPS  # (A, P)
    tp = tp_mask.sum(axis=1)
    fn = num_gt_dets - tp
    fp = num_tracker_dets - tp
    loc_sum = (tp_mask * matches.similarity[np.newaxis, :]).sum(axis=1)
    nt = max(matches.tracker_count.size, 1)
    uniq, inverse = np.unique(matches.gt_id * nt + matches.tracker_id, return_inverse=True)
    n_pairs = uniq.size
    flat = (np.arange(a.size)[:, np.newaxis] * n_pairs + inverse[np.newaxis, :])[tp_mask]
    counts = np.bincount(flat, minlength=a.size * n_pairs).reshape(a.size, n_pairs).astype(float)
    n_g = matches.gt_count[uniq // nt][np.newaxis, :]
    n_p = matches.tracker_count[uniq % nt][np.newaxis, :]
    denom_tp = np.maximum(1, tp)
    assa = (counts * (counts / np.maximum(1, n_g + n_p - counts))).sum(axis=1) / denom_tp
    assre = (counts * (counts / np.maximum(1, n_g))).sum(axis=1) / denom_tp
    asspr = (counts * (counts / np.maximum(1, n_p))).sum(axis=1) / denom_tp
    deta = tp / np.maximum(1, tp + fn + fp)
    return HotaResult(
        variant="standard",
        alphas=a,
        hota_alpha=np.sqrt(deta * assa),
        deta_alpha=deta,
        assa_alpha=assa,
        detre_alpha=tp / np.maximum(1, tp + fn),
        detpr_alpha=tp / np.maximum(1, tp + fp),
        assre_alpha=assre,
        asspr_alpha=asspr,
        loca_alpha=np.maximum(1e-10, loc_sum) / np.maximum(1e-10, tp),
        tp_alpha=tp.astype(np.intp),
        fn_alpha=fn.astype(np.intp),
        fp_alpha=fp.astype(np.intp),
    )


def hota(seq: ScoredSequence, alphas: tuple[float, ...] = STANDARD_ALPHAS) -> HotaResult:
    """Standard HOTA of a sequence (see the module docstring for the definition).

    Args:
        seq: ids and similarities per step.
        alphas: similarity thresholds; the default is the standard 19.

    Returns:
        Per-α values and their means.
    """
    return hota_from_matches(hota_matches(seq), seq.num_gt_dets, seq.num_tracker_dets, alphas)
