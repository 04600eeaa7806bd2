"""The COMETH fuser: synchronisation, association, scaling and outlier removal,
multi-source QP inverse kinematics and a Kalman state observer."""

from cometh.fusion.aggregator import Aggregator, AggregatorStats
from cometh.fusion.association import Association, assign, association_cost, group_detections
from cometh.fusion.config import FusionConfig
from cometh.fusion.ik import IKResult, QPProblem, build_qp, solve_box_qp, solve_ik, step_bounds
from cometh.fusion.kalman import KalmanState, ca_transition, initial_state, predict, update

__all__ = [
    "Aggregator",
    "AggregatorStats",
    "Association",
    "FusionConfig",
    "IKResult",
    "KalmanState",
    "QPProblem",
    "assign",
    "association_cost",
    "build_qp",
    "ca_transition",
    "group_detections",
    "initial_state",
    "predict",
    "solve_box_qp",
    "solve_ik",
    "step_bounds",
    "update",
]
