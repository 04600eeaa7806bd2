"""``evaluate``: score a tracker output against ground truth with every metric at once.

The steps (each its own module):

1. :func:`~cometh.eval.sequence.build_sequence`: convert both to one layout by keypoint
   name, pair frames by timestamp, compute the skeleton similarity per step.
2. HOTA, standard (:mod:`~cometh.eval.hota`) or the paper's (:mod:`~cometh.eval.paper_hota`).
3. CLEAR (:mod:`~cometh.eval.clear`) and Identity (:mod:`~cometh.eval.identity`) at 0.5,
   and CLEAR's id switches by kind (:mod:`~cometh.eval.transfers`).
4. MPJPE and PCK (:mod:`~cometh.eval.pose`) over the standard-HOTA matches at α = 0.5.

Only the HOTA block depends on ``metric``.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from cometh.errors import EvaluationError, choices
from cometh.eval.clear import ClearResult, clear
from cometh.eval.hota import HotaResult, hota_from_matches, hota_matches
from cometh.eval.identity import IdentityResult, identity
from cometh.eval.paper_hota import paper_hota
from cometh.eval.pose import PCK_THRESHOLDS_M, PoseResult, pose_accuracy
from cometh.eval.sequence import EvalSequence, FrameSummary, build_sequence
from cometh.eval.transfers import IdentityEvents, identity_events
from cometh.io.tracks import Frame, read_tracks

__all__ = ["METRICS", "EvaluationResult", "FrameSource", "evaluate", "score_sequence"]

log = logging.getLogger(__name__)

Metric = Literal["standard", "paper"]
METRICS: tuple[str, ...] = ("standard", "paper")
"""Names of the HOTA definitions ``evaluate`` can use."""

FrameSource = Iterable[Frame] | str | os.PathLike[str]
"""Frames, or the path of a ``tracks.jsonl`` / ``groundtruth.jsonl`` file."""


def _num(x: float) -> float | None:
    """A float for JSON: NaN becomes ``None``."""
    v = float(x)
    return None if math.isnan(v) else v


def _nums(xs: Iterable[float]) -> list[float | None]:
    return [_num(x) for x in xs]


@dataclass(frozen=True)
class EvaluationResult:
    """Every figure of one evaluation.

    Attributes:
        metric: the HOTA definition used, ``"standard"`` or ``"paper"``.
        layout: keypoint layout both inputs were converted to.
        zero_distance_m: mean keypoint error at which similarity reaches 0, metres.
        tolerance_s: timestamp pairing tolerance, seconds.
        hota: HOTA, DetA, AssA, LocA, … per α and averaged, for ``metric``.
        clear: MOTA, MOTP, IDSW, Frag, FP and missed person-frames (threshold 0.5).
        identity: IDF1, IDP, IDR (threshold 0.5).
        id_events: CLEAR's id switches as wrong transfers, new ids and returns, with
            per-person-minute rates (threshold 0.5).
        pose: MPJPE and PCK over the standard-HOTA matches at α = 0.5.
        frames: what was paired and scored.
    """

    metric: Metric
    layout: str
    zero_distance_m: float
    tolerance_s: float
    hota: HotaResult
    clear: ClearResult
    identity: IdentityResult
    pose: PoseResult
    id_events: IdentityEvents
    frames: FrameSummary

    def to_dict(self, per_joint: bool = True) -> dict[str, Any]:
        """A JSON-ready dict: headline figures at top level, per-α arrays under ``per_alpha``.

        Fractions are in [0, 1] (not percent); distances in metres; NaN becomes ``None``.
        ``per_joint`` adds ``mpjpe_per_keypoint_m`` (keypoint name -> metres).
        """
        h, c, i, p = self.hota, self.clear, self.identity, self.pose
        out: dict[str, Any] = {
            "metric": self.metric,
            "layout": self.layout,
            "zero_distance_m": self.zero_distance_m,
            "tolerance_s": self.tolerance_s,
            "hota": h.hota,
            "deta": h.deta,
            "assa": h.assa,
            "loca": h.loca,
            "detre": h.detre,
            "detpr": h.detpr,
            "assre": h.assre,
            "asspr": h.asspr,
            "hota_0": h.hota_0,
            "loca_0": h.loca_0,
            "hotaloca_0": h.hotaloca_0,
            "alphas": [float(a) for a in h.alphas],
            "per_alpha": {
                "hota": _nums(h.hota_alpha),
                "deta": _nums(h.deta_alpha),
                "assa": _nums(h.assa_alpha),
                "loca": _nums(h.loca_alpha),
                "detre": _nums(h.detre_alpha),
                "detpr": _nums(h.detpr_alpha),
                "assre": _nums(h.assre_alpha),
                "asspr": _nums(h.asspr_alpha),
                "tp": [int(v) for v in h.tp_alpha],
                "fn": [int(v) for v in h.fn_alpha],
                "fp": [int(v) for v in h.fp_alpha],
            },
            "mota": c.mota,
            "moda": c.moda,
            "motp": c.motp,
            "idsw": c.idsw,
            "frag": c.frag,
            "tp": c.tp,
            "fp": c.fp,
            "fn": c.fn,
            "mt": c.mt,
            "pt": c.pt,
            "ml": c.ml,
            "idf1": i.idf1,
            "idp": i.idp,
            "idr": i.idr,
            "idtp": i.idtp,
            "idfp": i.idfp,
            "idfn": i.idfn,
            **_id_events_dict(self.id_events),
            "mpjpe_m": _num(p.mpjpe_m),
            "pck": {f"{t:g}": _num(v) for t, v in zip(p.pck_thresholds_m, p.pck, strict=True)},
            "pose_pairs": p.num_pairs,
            "frames": asdict(self.frames),
        }
        if per_joint:
            out["mpjpe_per_keypoint_m"] = {
                n: _num(v) for n, v in zip(p.keypoint_names, p.mpjpe_per_keypoint_m, strict=True)
            }
        return out


def _id_events_dict(e: IdentityEvents) -> dict[str, Any]:
    """The id-event keys of ``to_dict``: headline counts and rates, details under
    ``id_events`` (ids are the files' body ids)."""
    gl, tl = e.gt_labels.tolist(), e.tracker_labels.tolist()
    return {
        "id_changes": e.id_changes,
        "wrong_transfers": e.wrong_transfers,
        "new_ids": e.new_ids,
        "id_returns": e.returns,
        "inherited_ids": e.inherited,
        "shared_output_ids": e.shared_output_ids,
        "person_minutes": _num(e.person_minutes),
        "id_changes_per_min": _num(e.per_minute(e.id_changes)),
        "wrong_transfers_per_min": _num(e.per_minute(e.wrong_transfers)),
        "new_ids_per_min": _num(e.per_minute(e.new_ids)),
        "id_returns_per_min": _num(e.per_minute(e.returns)),
        "id_events": {
            "transfers": [
                {
                    "step": x.step,
                    "output_id": tl[x.output_id],
                    "from": gl[x.from_gt],
                    "to": gl[x.to_gt],
                }
                for x in e.transfers
            ],
            "per_person": {
                str(gl[g]): {
                    "wrong_transfers": int(e.transfers_per_person[g]),
                    "new_ids": int(e.new_ids_per_person[g]),
                    "returns": int(e.returns_per_person[g]),
                }
                for g in range(len(gl))
            },
            "persons_per_output_id": {
                str(tl[p]): int(n) for p, n in enumerate(e.persons_per_output_id.tolist())
            },
        },
    }


def _frame_dt_s(timestamps: Any) -> float | None:
    """Median step of the truth timestamps (None with fewer than two frames)."""
    t = np.asarray(timestamps, dtype=float)
    return float(np.median(np.diff(t))) if t.size >= 2 else None


def _check_metric(metric: str) -> Metric:
    if metric == "standard":
        return "standard"
    if metric == "paper":
        return "paper"
    raise EvaluationError(f"unknown metric {metric!r}; valid metrics: {choices(METRICS)}")


def score_sequence(
    seq: EvalSequence,
    metric: str = "standard",
    *,
    pck_thresholds_m: Sequence[float] = PCK_THRESHOLDS_M,
) -> EvaluationResult:
    """Score a sequence made by :func:`~cometh.eval.sequence.build_sequence`."""
    m = _check_metric(metric)
    s = seq.scored
    matches = hota_matches(s)
    if m == "standard":
        tracking = hota_from_matches(matches, s.num_gt_dets, s.num_tracker_dets)
    else:
        tracking = paper_hota(s)
    pose = pose_accuracy(
        seq.gt_keypoints,
        seq.tracker_keypoints,
        matches,
        seq.keypoint_names,
        thresholds_m=pck_thresholds_m,
    )
    return EvaluationResult(
        metric=m,
        layout=seq.layout,
        zero_distance_m=seq.zero_distance_m,
        tolerance_s=seq.tolerance_s,
        hota=tracking,
        clear=clear(s),
        identity=identity(s),
        pose=pose,
        id_events=identity_events(
            s,
            _frame_dt_s(seq.timestamps),
            gt_labels=seq.gt_labels,
            tracker_labels=seq.tracker_labels,
        ),
        frames=seq.frames,
    )


def _frames(source: FrameSource, what: str) -> Iterable[Frame]:
    if isinstance(source, (str, os.PathLike)):
        try:
            return list(read_tracks(os.fspath(source)))
        except OSError as exc:
            raise EvaluationError(
                f"cannot read {what} {os.fspath(source)!r}: {exc.strerror or exc}"
            ) from None
    return source


def evaluate(
    tracks: FrameSource,
    groundtruth: FrameSource,
    metric: str = "standard",
    zero_distance: float = 1.0,
    layout: str = "body12",
    tolerance: float = 0.01,
    *,
    pck_thresholds_m: Sequence[float] = PCK_THRESHOLDS_M,
) -> EvaluationResult:
    """Score tracker output against ground truth.

    Args:
        tracks: output frames, or the path of a ``tracks.jsonl``.
        groundtruth: truth frames, or the path of a ``groundtruth.jsonl``.
        metric: ``"standard"`` (Luiten et al. 2021, as TrackEval) or ``"paper"`` (the
            COMETH paper's variant; not comparable with standard HOTA).
        zero_distance: mean keypoint error (metres) at which similarity reaches 0.
        layout: keypoint layout both are converted to by name (default ``body12``).
        tolerance: largest timestamp difference (seconds) at which frames pair.
        pck_thresholds_m: PCK thresholds in metres.

    Raises:
        EvaluationError: unknown metric, bad numbers, duplicate timestamps, unreadable file.
        LayoutError: unknown layout. FormatError: malformed file.
    """
    m = _check_metric(metric)
    seq = build_sequence(
        _frames(tracks, "tracks"),
        _frames(groundtruth, "ground truth"),
        layout=layout,
        zero_distance=zero_distance,
        tolerance_s=tolerance,
    )
    result = score_sequence(seq, m, pck_thresholds_m=pck_thresholds_m)
    log.info(
        "%s HOTA %.4f DetA %.4f AssA %.4f over %d truth frames",
        m,
        result.hota.hota,
        result.hota.deta,
        result.hota.assa,
        seq.frames.truth_frames,
    )
    return result
