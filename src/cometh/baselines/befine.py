"""A BeFine-style fuser, written from its published description (Boldo et al. 2024,
"BeFine: real-time multi-camera edge fusion of 3D human skeletons").

Per tick, over one time window (67 ms; the latest message of each device in it):

1. **spatial clustering**: every device's skeletons are clustered with DBSCAN on the
   skeleton distance ``d(a, b) = mean_k ‖a_k − b_k‖`` over the keypoints both have;
2. **fusion**: one skeleton per cluster, the per-keypoint mean of its members (model
   free: the detections are kept as they are, outliers included);
3. **temporal association**: clusters are matched to tracks by Hungarian assignment on
   the distance between the cluster centroid and the track's last centroid, with a
   *non-assignment cost* ``c``: a track or a cluster may stay unmatched at cost ``c``, so
   a pair is matched only when that is cheaper (its distance below 2c and the best
   overall); an unmatched cluster starts a track; a track unmatched for ``max_age_s``
   is deleted. There is no motion model: the output is the fused skeleton of the
   matched clusters of this window.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from cometh.baselines.base import QueuedFuser, RigLike, centroid, config_from_any
from cometh.baselines.dbscan import dbscan
from cometh.fusion.association import Association
from cometh.io import Body, Frame

__all__ = [
    "BeFineConfig",
    "BeFineFuser",
    "assign_with_nonassignment",
    "fuse_clusters",
    "skeleton_distances",
]

FloatArray = NDArray[np.float64]
_BIG = 1e9


@dataclass(frozen=True)
class BeFineConfig:
    """Constants of :class:`BeFineFuser`.

    Attributes:
        layout: output (and working) keypoint layout.
        window_s: the fusion time window (s; 67 ms in BeFine).
        min_keypoints: detections with fewer keypoints are dropped.
        cluster_eps_m: DBSCAN radius on the skeleton distance, m.
        cluster_min_samples: DBSCAN core-point count (1: a single view is a person).
        non_assignment_cost_m: cost of leaving a track or a cluster unmatched, m.
        max_age_s: a track unmatched this long is deleted.
    """

    layout: str = "body12"
    window_s: float = 0.067
    min_keypoints: int = 4
    cluster_eps_m: float = 0.3
    cluster_min_samples: int = 1
    non_assignment_cost_m: float = 0.3
    max_age_s: float = 0.2

    @classmethod
    def from_any(cls, config: BeFineConfig | Mapping[str, Any] | None) -> BeFineConfig:
        """The config itself, one built from a dict of fields, or the defaults."""
        return config_from_any(cls, config)


def skeleton_distances(skeletons_m: FloatArray) -> FloatArray:
    """(N, N) mean keypoint distance between skeletons (N, K, 3) over their common
    keypoints (inf when they share none; 0 on the diagonal)."""
    sk = np.asarray(skeletons_m, dtype=float)
    d = np.linalg.norm(sk[:, None] - sk[None, :], axis=-1)  # (N, N, K), NaN if either lacks
    ok = np.isfinite(d)
    n = ok.sum(axis=-1)
    mean = np.where(ok, d, 0.0).sum(axis=-1) / np.maximum(n, 1)
    out = np.where(n > 0, mean, np.inf)
    np.fill_diagonal(out, 0.0)
    return np.asarray(out, dtype=float)


def fuse_clusters(skeletons_m: FloatArray, labels: NDArray[np.intp], n: int) -> FloatArray:
    """Per-keypoint mean (n, K, 3) of the skeletons (N, K, 3) of each cluster label 0..n−1
    (NaN where no member has the keypoint)."""
    sk = np.asarray(skeletons_m, dtype=float)
    out = np.full((n, *sk.shape[1:]), np.nan)
    for c in range(n):
        m = sk[labels == c]
        ok = np.isfinite(m).all(axis=-1)
        cnt = ok.sum(axis=0)
        s = np.where(ok[..., None], m, 0.0).sum(axis=0)
        out[c] = np.where(cnt[:, None] > 0, s / np.maximum(cnt, 1)[:, None], np.nan)
    return out


def assign_with_nonassignment(cost: FloatArray, non_assignment: float) -> Association:
    """Hungarian assignment of tracks (rows) to clusters (columns) of ``cost`` (B, D)
    where leaving any row or column unmatched costs ``non_assignment``.

    Solved on the (B + D) square matrix ``[[C, c·I_B'], [c·I_D', 0]]`` whose off-diagonal
    dummy entries are forbidden, so each row is matched to a column or to its own dummy.
    """
    c = np.asarray(cost, dtype=float)
    nb, nd = c.shape
    if nb == 0 or nd == 0:
        return Association([], list(range(nb)), list(range(nd)))
    m = np.full((nb + nd, nd + nb), _BIG)
    m[:nb, :nd] = np.where(np.isfinite(c), c, _BIG)
    m[:nb, nd:][np.diag_indices(nb)] = non_assignment
    m[nb:, :nd][np.diag_indices(nd)] = non_assignment
    m[nb:, nd:] = 0.0
    rows, cols = linear_sum_assignment(m)
    pairs = [
        (int(r), int(k))
        for r, k in zip(rows, cols, strict=True)
        if r < nb and k < nd and m[r, k] < _BIG
    ]
    used_b, used_d = {p[0] for p in pairs}, {p[1] for p in pairs}
    return Association(
        pairs, [b for b in range(nb) if b not in used_b], [d for d in range(nd) if d not in used_d]
    )


@dataclass
class _Track:
    id: int
    centroid_m: FloatArray  # (3,)
    last_seen_s: float


class BeFineFuser(QueuedFuser):
    """Window clustering and centroid tracking (see the module docstring).

    Args:
        rig: the devices, or ``None``.
        config: a :class:`BeFineConfig`, a dict of its fields, or ``None``.
    """

    def __init__(
        self, rig: RigLike = None, config: BeFineConfig | Mapping[str, Any] | None = None
    ) -> None:
        self.config = BeFineConfig.from_any(config)
        c = self.config
        super().__init__(rig, c.window_s, c.layout, c.min_keypoints)
        self._tracks: list[_Track] = []
        self._next_id = 1

    def step(self, t: float) -> Frame:
        """Cluster, fuse and associate the window ending at ``t``; the matched clusters."""
        ready = self._begin_tick(t)
        if ready is None:
            return self._last_frame
        c = self.config
        dets = [d for m in ready for d in self.detections(m)]
        bodies: list[Body] = []
        if dets:
            sk = np.stack(dets)
            cl = dbscan(skeleton_distances(sk), c.cluster_eps_m, c.cluster_min_samples)
            fused = fuse_clusters(sk, cl.labels, cl.n_clusters)
            cents = centroid(fused)  # (n, 3)
            prev = np.stack([tr.centroid_m for tr in self._tracks]) if self._tracks else None
            if prev is not None:
                cost = np.linalg.norm(prev[:, None] - cents[None], axis=-1)
                res = assign_with_nonassignment(cost, c.non_assignment_cost_m)
                pairs, left = res.pairs, res.unassigned_detections
            else:
                pairs, left = [], list(range(cl.n_clusters))
            for b, j in pairs:
                tr = self._tracks[b]
                tr.centroid_m, tr.last_seen_s = cents[j], t
                bodies.append(Body(tr.id, fused[j]))
            for j in left:
                tr = _Track(self._next_id, cents[j], t)
                self._next_id += 1
                self._tracks.append(tr)
                self.stats.tracks_created += 1
                bodies.append(Body(tr.id, fused[j]))
        keep = [tr for tr in self._tracks if t - tr.last_seen_s <= c.max_age_s]
        self.stats.tracks_deleted += len(self._tracks) - len(keep)
        self._tracks = keep
        bodies.sort(key=lambda b: b.id)
        self._last_frame = Frame(t, self.layout.name, bodies)
        return self._last_frame
