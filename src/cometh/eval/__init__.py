"""Evaluation of tracker output against ground truth (docs/evaluation.md).

Standard HOTA (Luiten et al. 2021, as TrackEval computes it) with a skeleton similarity,
the COMETH paper's HOTA variant, CLEAR MOT, identity metrics, identity switches by kind
(wrong transfers, new ids, returns) and keypoint accuracy.
:func:`evaluate` runs them all; the modules hold one metric each and take a
:class:`ScoredSequence` (ids and similarity per time step), so any similarity can be
scored.
"""

from cometh.eval.api import METRICS, EvaluationResult, evaluate, score_sequence
from cometh.eval.clear import ClearResult, clear
from cometh.eval.hota import (
    STANDARD_ALPHAS,
    HotaMatches,
    HotaResult,
    hota,
    hota_from_matches,
    hota_matches,
)
from cometh.eval.identity import IdentityResult, identity
from cometh.eval.matching import FramePairing, pair_frames
from cometh.eval.paper_hota import PAPER_ALPHAS, paper_hota
from cometh.eval.pose import PCK_THRESHOLDS_M, PoseResult, pose_accuracy
from cometh.eval.scored import ScoredSequence
from cometh.eval.sequence import EvalSequence, FrameSummary, build_sequence
from cometh.eval.similarity import keypoint_distances, mpjpe_matrix, similarity_matrix
from cometh.eval.transfers import (
    IdentityEvents,
    IdTransfer,
    StepMatches,
    clear_matches,
    identity_events,
)

__all__ = [
    "METRICS",
    "PAPER_ALPHAS",
    "PCK_THRESHOLDS_M",
    "STANDARD_ALPHAS",
    "ClearResult",
    "EvalSequence",
    "EvaluationResult",
    "FramePairing",
    "FrameSummary",
    "HotaMatches",
    "HotaResult",
    "IdTransfer",
    "IdentityEvents",
    "IdentityResult",
    "PoseResult",
    "ScoredSequence",
    "StepMatches",
    "build_sequence",
    "clear",
    "clear_matches",
    "evaluate",
    "hota",
    "hota_from_matches",
    "hota_matches",
    "identity",
    "identity_events",
    "keypoint_distances",
    "mpjpe_matrix",
    "pair_frames",
    "paper_hota",
    "pose_accuracy",
    "score_sequence",
    "similarity_matrix",
]
