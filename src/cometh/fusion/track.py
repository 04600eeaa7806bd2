"""One tracked person: body model, configuration, Kalman state and life cycle.

Life cycle: a body is born *tentative*; after ``confirm_hits`` ticks with a detection it
is *confirmed*. An unseen body coasts on its prediction; a tentative one is deleted
after ``tentative_timeout_s`` unseen, a confirmed one after ``coast_timeout_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from cometh.fusion.kalman import KalmanState
from cometh.model import BodyModel, HeightEstimator

__all__ = ["Track", "TrackStatus"]


class TrackStatus(str, Enum):
    TENTATIVE = "tentative"
    CONFIRMED = "confirmed"


@dataclass
class Track:
    """State of one person. ``q`` is the estimate at ``t_s``; the Kalman state holds the
    tangent-space error (reset to zero after each step), rates and accelerations."""

    id: int
    body: BodyModel
    q: NDArray[np.float64]
    kf: KalmanState
    heights: HeightEstimator
    t_s: float
    born_s: float
    last_seen_s: float
    status: TrackStatus = TrackStatus.TENTATIVE
    hits: int = 1
    observed_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    scale_version: tuple[float, ...] = ()
    active: NDArray[np.int8] | None = None  # QP active bounds of the last fit (warm start)
    seen_by: set[str] = field(default_factory=set)  # devices that detected it while tentative
    support: int = 0  # detections while tentative
    contradictions: int = 0  # ticks a device that should have seen it did not

    def unseen_for(self, t_s: float) -> float:
        return t_s - self.last_seen_s
