"""Building the scored sequence from truth and output frames.

:func:`build_sequence` makes a :class:`~cometh.eval.scored.ScoredSequence` from truth
and output frames (:class:`cometh.io.Frame`): both are converted to one keypoint layout
by name, frames are paired by timestamp (:mod:`cometh.eval.matching`), and the skeleton
similarity is computed per pair (:mod:`cometh.eval.similarity`). It keeps the skeletons
too, for the pose metrics.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cometh.errors import EvaluationError
from cometh.eval.matching import pair_frames
from cometh.eval.scored import ScoredSequence
from cometh.eval.similarity import check_zero_distance, similarity_matrix
from cometh.io.tracks import Frame
from cometh.layouts import conversion_indices, get_layout

__all__ = ["EvalSequence", "FrameSummary", "build_sequence"]

log = logging.getLogger(__name__)

IntArray = NDArray[np.intp]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FrameSummary:
    """What was scored.

    Attributes:
        truth_frames: truth time steps (each one is scored).
        output_frames: output time steps read.
        paired_frames: truth time steps paired with an output time step.
        truth_frames_unpaired: truth time steps without output (people all missed).
        output_frames_unpaired: output time steps not paired (not scored).
        truth_bodies: truth person-frames scored.
        output_bodies: output person-frames scored (in paired frames).
        dropped_truth_bodies: truth bodies without any keypoint in the layout (ignored).
        dropped_output_bodies: output bodies without any keypoint in the layout (ignored).
    """

    truth_frames: int
    output_frames: int
    paired_frames: int
    truth_frames_unpaired: int
    output_frames_unpaired: int
    truth_bodies: int
    output_bodies: int
    dropped_truth_bodies: int
    dropped_output_bodies: int


@dataclass(frozen=True)
class EvalSequence:
    """A :class:`ScoredSequence` with the skeletons it was computed from.

    Attributes:
        scored: ids and similarities per truth time step (time order).
        timestamps: (N,) truth timestamps in seconds, increasing.
        gt_keypoints: per step, (G_t, K, 3) truth skeletons in metres, NaN missing.
        tracker_keypoints: per step, (T_t, K, 3) output skeletons in metres.
        gt_labels: (num_gt_ids,) the file's body id of each truth id.
        tracker_labels: (num_tracker_ids,) the file's body id of each output id.
        keypoint_names: the K keypoint names of ``layout``.
        layout: the evaluation layout both sides were converted to.
        zero_distance_m: zero distance the similarity was computed with, metres.
        tolerance_s: frame pairing tolerance, seconds.
        frames: counts of what was scored.
    """

    scored: ScoredSequence
    timestamps: FloatArray
    gt_keypoints: tuple[FloatArray, ...]
    tracker_keypoints: tuple[FloatArray, ...]
    gt_labels: IntArray
    tracker_labels: IntArray
    keypoint_names: tuple[str, ...]
    layout: str
    zero_distance_m: float
    tolerance_s: float
    frames: FrameSummary


@dataclass(frozen=True)
class _Side:
    """One file's frames, in time order, converted to the evaluation layout."""

    timestamps: FloatArray
    ids: tuple[IntArray, ...]
    keypoints: tuple[FloatArray, ...]
    dropped: int


def _load(frames: Iterable[Frame], layout: str, what: str) -> _Side:
    dst = get_layout(layout)
    indices: dict[str, tuple[IntArray, IntArray]] = {}
    times: list[float] = []
    ids: list[IntArray] = []
    points: list[FloatArray] = []
    dropped = 0
    for fr in frames:
        if fr.layout not in indices:
            idx = conversion_indices(fr.layout, dst)
            have = np.flatnonzero(idx >= 0)
            indices[fr.layout] = (have, idx[have])
        have, src = indices[fr.layout]
        kp = np.full((len(fr.bodies), len(dst), 3), np.nan)
        width = (len(get_layout(fr.layout)), 3)
        if len({b.id for b in fr.bodies}) != len(fr.bodies):
            raise EvaluationError(f"{what}: repeated body id at t={fr.timestamp!r} s")
        for b in fr.bodies:
            if np.shape(b.keypoints_m) != width:
                raise EvaluationError(
                    f"{what}: body {b.id} at t={fr.timestamp!r} s has keypoints of shape "
                    f"{np.shape(b.keypoints_m)}, expected {width} for layout {fr.layout}"
                )
        if fr.bodies:
            stacked = np.stack([b.keypoints_m for b in fr.bodies])
            kp[:, have, :] = stacked[:, src, :]
        seen = ~np.isnan(kp).any(axis=2)
        keep = seen.any(axis=1)
        dropped += int(keep.size - np.count_nonzero(keep))
        times.append(float(fr.timestamp))
        ids.append(np.array([b.id for b in fr.bodies], dtype=np.intp)[keep])
        points.append(kp[keep])
    t = np.array(times, dtype=float)
    order = np.argsort(t, kind="stable")
    t = t[order]
    dup = np.flatnonzero(np.diff(t) == 0.0)
    if dup.size:
        raise EvaluationError(f"{what}: two frames share the timestamp {t[dup[0]]!r} s")
    if dropped:
        log.info("%s: ignored %d bodies without keypoints in layout %s", what, dropped, dst.name)
    return _Side(t, tuple(ids[i] for i in order), tuple(points[i] for i in order), dropped)


@dataclass(frozen=True)
class _Relabelled:
    """File body ids renumbered ``0..n-1``: per step ``ids``, and ``labels[i]`` = file id."""

    ids: tuple[IntArray, ...]
    labels: IntArray


def _relabel(ids: Sequence[IntArray]) -> _Relabelled:
    flat = np.concatenate([np.zeros(0, dtype=np.intp), *ids])
    labels, inverse = np.unique(flat, return_inverse=True)
    splits = np.cumsum([a.size for a in ids])[:-1]
    return _Relabelled(tuple(np.split(inverse.astype(np.intp), splits)), labels.astype(np.intp))


def build_sequence(
    tracks: Iterable[Frame],
    groundtruth: Iterable[Frame],
    *,
    layout: str = "body12",
    zero_distance: float = 1.0,
    tolerance_s: float = 0.01,
) -> EvalSequence:
    """Pair output with truth frames and compute per-step skeleton similarities.

    Args:
        tracks: output frames (any registered layouts, any order).
        groundtruth: truth frames (any registered layouts, any order).
        layout: layout both are converted to by keypoint name before scoring.
        zero_distance: metres of mean keypoint error at which similarity reaches 0.
        tolerance_s: largest timestamp difference at which frames pair, seconds.

    Returns:
        One time step per truth frame, in time order. Bodies without any keypoint in
        ``layout`` are ignored on both sides (counted in :class:`FrameSummary`).

    Raises:
        LayoutError: unknown layout. EvaluationError: duplicate timestamps, bad numbers.
    """
    z = check_zero_distance(zero_distance)
    dst = get_layout(layout)
    out = _load(tracks, dst.name, "tracks")
    gt = _load(groundtruth, dst.name, "ground truth")
    pairing = pair_frames(gt.timestamps, out.timestamps, tolerance_s)
    k = len(dst)
    empty_ids = np.zeros(0, dtype=np.intp)
    empty_kp = np.zeros((0, k, 3))
    trk_ids = tuple(out.ids[j] if j >= 0 else empty_ids for j in pairing.output_index)
    trk_kp = tuple(out.keypoints[j] if j >= 0 else empty_kp for j in pairing.output_index)
    sims = tuple(similarity_matrix(g, p, z) for g, p in zip(gt.keypoints, trk_kp, strict=True))
    gt_rel, trk_rel = _relabel(gt.ids), _relabel(trk_ids)
    scored = ScoredSequence(
        gt_rel.ids, trk_rel.ids, sims, int(gt_rel.labels.size), int(trk_rel.labels.size)
    )
    summary = FrameSummary(
        truth_frames=int(gt.timestamps.size),
        output_frames=int(out.timestamps.size),
        paired_frames=pairing.num_paired,
        truth_frames_unpaired=pairing.num_truth_unpaired,
        output_frames_unpaired=pairing.num_output_unpaired,
        truth_bodies=scored.num_gt_dets,
        output_bodies=scored.num_tracker_dets,
        dropped_truth_bodies=gt.dropped,
        dropped_output_bodies=out.dropped,
    )
    if summary.output_frames_unpaired:
        log.info(
            "%d output frames have no truth frame and are not scored",
            summary.output_frames_unpaired,
        )
    return EvalSequence(
        scored=scored,
        timestamps=gt.timestamps,
        gt_keypoints=gt.keypoints,
        tracker_keypoints=trk_kp,
        gt_labels=gt_rel.labels,
        tracker_labels=trk_rel.labels,
        keypoint_names=dst.keypoints,
        layout=dst.name,
        zero_distance_m=z,
        tolerance_s=float(tolerance_s),
        frames=summary,
    )
