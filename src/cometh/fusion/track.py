"""Tracked people: per-person bookkeeping and the batch of their numeric states.

Life cycle: a body is born *tentative*; after ``confirm_hits`` ticks with a detection it
is *confirmed*. An unseen body coasts on its prediction; a tentative one is deleted
after ``tentative_timeout_s`` unseen, a confirmed one after ``coast_timeout_s``.

The numbers the per-tick kernels work on — configurations, Kalman states, QP active
sets, keypoint observation times and model placements — live in one
:class:`BodyStates` of stacked arrays, row i for the aggregator's i-th track, so a tick
needs no gathering or scattering of per-person arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from cometh.fusion.identity import Trail
from cometh.fusion.surface import SurfaceDepth
from cometh.model import BodyModel
from cometh.model.calibration import BodyCalibrator

__all__ = ["BodyStates", "Track", "TrackStatus"]


class TrackStatus(str, Enum):
    TENTATIVE = "tentative"
    CONFIRMED = "confirmed"


@dataclass
class Track:
    """Bookkeeping of one person (its numeric state is its row of :class:`BodyStates`)."""

    id: int
    body: BodyModel
    calibration: BodyCalibrator
    t_s: float  # time of its state (the last tick)
    born_s: float
    last_seen_s: float
    status: TrackStatus = TrackStatus.TENTATIVE
    hits: int = 1
    scale_version: tuple[float, ...] = ()
    rescaled_at: int = -1  # hits at the last calibration update
    bone_lengths_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    """The body's lengths of the aggregator's rigid bones (outlier test), m."""
    seen_by: set[str] = field(default_factory=set)  # devices that detected it while tentative
    support: int = 0  # detections while tentative
    contradictions: int = 0  # ticks a device that should have seen it did not
    trail: Trail = field(default_factory=Trail)  # identity evidence (fusion.identity)
    tick_lengths_m: NDArray[np.float64] | None = None  # bone lengths fused this tick
    last_devices: frozenset[str] = frozenset()  # devices that detected it last
    reid_until_s: float = -np.inf  # re-identification retried until (an ambiguous match)
    hold_until_s: float = -np.inf  # confirmed but not output until (re-identification pending)
    missed_in_view_s: float = np.inf  # unseen since, by a device that should have seen it
    surface: SurfaceDepth | None = None  # its depth below the skin (fusion.surface)

    def unseen_for(self, t_s: float) -> float:
        return t_s - self.last_seen_s


@dataclass
class BodyStates:
    """Stacked numeric states of B bodies.

    Attributes:
        q: (B, nq) configuration at the last tick.
        kf_x: (B, nv, 3) Kalman states (tangent-space error, kept at 0 between ticks;
            rate; acceleration) and kf_P (B, nv, 3, 3) their covariances.
        active: (B, nv) int8 QP active set of the last fit (warm start).
        observed_s: (B, N) last time each internal keypoint was observed (-inf: never).
        placed_m: (B, ., 3) each body model's :attr:`BodyModel.placements_m`.
        rejected: (B, N) ticks in a row each keypoint was detected and every detection
            of it gated (``FusionConfig.keypoint_gate_patience``).
    """

    q: NDArray[np.float64]
    kf_x: NDArray[np.float64]
    kf_P: NDArray[np.float64]
    active: NDArray[np.int8]
    observed_s: NDArray[np.float64]
    placed_m: NDArray[np.float64]
    rejected: NDArray[np.int64]

    @classmethod
    def empty(cls, body: BodyModel, n_keypoints: int) -> BodyStates:
        nq, nv = body.nq, body.nv
        return cls(
            np.zeros((0, nq)), np.zeros((0, nv, 3)), np.zeros((0, nv, 3, 3)),
            np.zeros((0, nv), dtype=np.int8), np.zeros((0, n_keypoints)),
            np.zeros((0, *body.placements_m.shape)), np.zeros((0, n_keypoints), np.int64),
        )  # fmt: skip

    def append(
        self,
        q: NDArray[np.float64],
        kf_x: NDArray[np.float64],
        kf_P: NDArray[np.float64],
        observed_s: NDArray[np.float64],
        placed_m: NDArray[np.float64],
    ) -> None:
        """Add one body's row (its active set starts empty)."""
        self.q = np.concatenate([self.q, q[None]])
        self.kf_x = np.concatenate([self.kf_x, kf_x[None]])
        self.kf_P = np.concatenate([self.kf_P, kf_P[None]])
        self.active = np.concatenate([self.active, np.zeros((1, self.active.shape[1]), np.int8)])
        self.observed_s = np.concatenate([self.observed_s, observed_s[None]])
        self.placed_m = np.concatenate([self.placed_m, placed_m[None]])
        self.rejected = np.concatenate(
            [self.rejected, np.zeros((1, self.rejected.shape[1]), np.int64)]
        )

    def take(self, rows: list[int]) -> None:
        """Keep the rows ``rows``, in that order."""
        idx = np.asarray(rows, dtype=np.intp)
        self.q, self.kf_x, self.kf_P = self.q[idx], self.kf_x[idx], self.kf_P[idx]
        self.active, self.observed_s = self.active[idx], self.observed_s[idx]
        self.placed_m, self.rejected = self.placed_m[idx], self.rejected[idx]

    def add_keypoints(self, n: int) -> None:
        """Extend the observation times by ``n`` never-seen keypoints."""
        self.observed_s = np.concatenate(
            [self.observed_s, np.full((self.observed_s.shape[0], n), -np.inf)], axis=1
        )
        self.rejected = np.concatenate(
            [self.rejected, np.zeros((self.rejected.shape[0], n), np.int64)], axis=1
        )
