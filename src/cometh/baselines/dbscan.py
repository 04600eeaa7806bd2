"""DBSCAN (Ester et al. 1996) on a precomputed distance matrix, for small N.

A point is a *core* point when at least ``min_samples`` points (itself included) lie
within ``eps`` of it. Clusters are the connected components of core points under the
"within eps" relation, each with the non-core points within ``eps`` of one of its core
points (a border point reachable from two clusters joins the first one found, in index
order). Points reachable from no core point are noise (label −1). Deterministic: the
labels depend only on the matrix and on the index order.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.distance import cdist

__all__ = ["Clustering", "dbscan", "euclidean_distances"]


@dataclass(frozen=True)
class Clustering:
    """Result of :func:`dbscan`.

    Attributes:
        labels: (N,) cluster index of each point, 0..n_clusters−1, or −1 for noise.
        core: (N,) whether each point is a core point.
        n_clusters: number of clusters.
    """

    labels: NDArray[np.intp]
    core: NDArray[np.bool_]
    n_clusters: int

    def members(self) -> list[NDArray[np.intp]]:
        """Indices of the points of each cluster, in cluster order."""
        return [np.flatnonzero(self.labels == c) for c in range(self.n_clusters)]


def euclidean_distances(points: NDArray[np.floating]) -> NDArray[np.float64]:
    """(N, N) Euclidean distances between the rows of ``points`` (N, D)."""
    p = np.asarray(points, dtype=float)
    return np.asarray(cdist(p, p), dtype=float)


def dbscan(distances: NDArray[np.floating], eps: float, min_samples: int = 1) -> Clustering:
    """Cluster N points given their (N, N) distances (NaN/inf: never neighbours).

    Args:
        distances: symmetric (N, N) matrix, any unit.
        eps: neighbourhood radius, same unit (a pair at distance ≤ eps are neighbours).
        min_samples: neighbours (self included) that make a core point; 1 makes every
            point a core point (no noise, single-link clusters at eps).
    """
    d = np.asarray(distances, dtype=float)
    if d.ndim != 2 or d.shape[0] != d.shape[1]:
        raise ValueError(f"distances must be square, got shape {d.shape}")
    n = d.shape[0]
    near = np.isfinite(d) & (d <= eps)
    np.fill_diagonal(near, True)
    core = near.sum(axis=1) >= max(int(min_samples), 1)
    labels = np.full(n, -1, dtype=np.intp)
    cluster = 0
    for seed in range(n):
        if labels[seed] >= 0 or not core[seed]:
            continue
        labels[seed] = cluster
        todo = deque([seed])
        while todo:
            i = todo.popleft()
            if not core[i]:
                continue  # border points do not extend the cluster
            for j in np.flatnonzero(near[i]):
                if labels[j] < 0:
                    labels[j] = cluster
                    todo.append(int(j))
        cluster += 1
    return Clustering(labels, core, cluster)
