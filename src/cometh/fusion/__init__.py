"""The COMETH fuser: synchronisation, association, scaling and outlier removal,
multi-source QP inverse kinematics and a Kalman state observer."""

from cometh.fusion.aggregator import Aggregator, AggregatorStats
from cometh.fusion.association import Association, assign, association_cost, group_detections
from cometh.fusion.config import FusionConfig
from cometh.fusion.encounters import Decision, Encounter, Evidence, decide, identity_costs
from cometh.fusion.gallery import Gallery, LostTrack, ReidMatch, Signature, shape_distance
from cometh.fusion.ik import IKResult, QPProblem, build_qp, solve_box_qp, solve_ik, step_bounds
from cometh.fusion.kalman import KalmanState, ca_transition, initial_state, predict, update

__all__ = [
    "Aggregator",
    "AggregatorStats",
    "Association",
    "Decision",
    "Encounter",
    "Evidence",
    "FusionConfig",
    "Gallery",
    "IKResult",
    "KalmanState",
    "LostTrack",
    "QPProblem",
    "ReidMatch",
    "Signature",
    "assign",
    "association_cost",
    "build_qp",
    "ca_transition",
    "decide",
    "group_detections",
    "identity_costs",
    "initial_state",
    "predict",
    "shape_distance",
    "solve_box_qp",
    "solve_ik",
    "step_bounds",
    "update",
]
