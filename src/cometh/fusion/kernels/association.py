"""Association: κ₂ costs and the Hungarian assignment of each device's detections.

- :func:`kappa2_cost` — :func:`cometh.fusion.association.association_cost`, optionally
  the minimum over a whole-skeleton left/right swap;
- :func:`hungarian` — ``scipy.optimize.linear_sum_assignment`` for small matrices;
- :func:`assign_by_group` — :func:`cometh.fusion.association.assign` for every device
  at once;
- :func:`mean_distances` — the duplicate test of the life cycle.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["assign_by_group", "hungarian", "kappa2_cost", "mean_distances", "quantile_cost"]


@numba.njit(cache=True, inline="always")
def _kappa2(det: NDArray[np.float64], j: int, pred: NDArray[np.float64], b: int,
            perm: NDArray[np.int64]) -> float:  # fmt: skip  # pragma: no cover - compiled
    first = np.inf  # the two smallest squared distances (sqrt only at the end)
    second = np.inf
    for k in range(det.shape[1]):
        kk = perm[k] if perm.shape[0] > 0 else k
        dx = pred[b, k, 0] - det[j, kk, 0]
        dy = pred[b, k, 1] - det[j, kk, 1]
        dz = pred[b, k, 2] - det[j, kk, 2]
        d = dx * dx + dy * dy + dz * dz
        if not d < np.inf:  # NaN (a missing keypoint) or inf
            continue
        if d < first:
            second = first
            first = d
        elif d < second:
            second = d
    return np.sqrt(second) if second < np.inf else np.sqrt(first)


@numba.njit(cache=True)
def kappa2_cost(
    det: NDArray[np.float64], pred: NDArray[np.float64], perm: NDArray[np.int64]
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """Cost (B, D): κ₂ between predictions (B, K, 3) and detections (D, K, 3); with a
    permutation ``perm`` (K,) (or an empty array) the minimum with the permuted detection."""
    n_b, n_d = pred.shape[0], det.shape[0]
    out = np.empty((n_b, n_d))
    empty = np.empty(0, dtype=np.int64)
    for b in range(n_b):
        for j in range(n_d):
            c = _kappa2(det, j, pred, b, empty)
            if perm.shape[0] > 0:
                c = min(c, _kappa2(det, j, pred, b, perm))
            out[b, j] = c
    return out


@numba.njit(cache=True, inline="always")
def _quantile(det: NDArray[np.float64], j: int, pred: NDArray[np.float64], b: int,
              perm: NDArray[np.int64], q: float,
              buf: NDArray[np.float64]) -> float:  # fmt: skip  # pragma: no cover - compiled
    n = 0
    for k in range(det.shape[1]):
        kk = perm[k] if perm.shape[0] > 0 else k
        dx = pred[b, k, 0] - det[j, kk, 0]
        dy = pred[b, k, 1] - det[j, kk, 1]
        dz = pred[b, k, 2] - det[j, kk, 2]
        d = dx * dx + dy * dy + dz * dz
        if d < np.inf:  # not NaN (a missing keypoint) nor inf
            buf[n] = np.sqrt(d)
            n += 1
    if n == 0:
        return np.inf
    for a in range(1, n):  # insertion sort in place: a few dozen values, no allocation
        x = buf[a]
        c = a - 1
        while c >= 0 and buf[c] > x:
            buf[c + 1] = buf[c]
            c -= 1
        buf[c + 1] = x
    pos = q * (n - 1)  # linear interpolation between order statistics (numpy's default)
    lo = int(np.floor(pos))
    hi = min(lo + 1, n - 1)
    return buf[lo] + (pos - lo) * (buf[hi] - buf[lo])


@numba.njit(cache=True)
def quantile_cost(
    det: NDArray[np.float64], pred: NDArray[np.float64], perm: NDArray[np.int64], q: float
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """Cost (B, D): the ``q``-quantile of the keypoint distances between predictions
    (B, K, 3) and detections (D, K, 3) over the keypoints a detection has (inf: none),
    with ``perm`` as in :func:`kappa2_cost`."""
    n_b, n_d = pred.shape[0], det.shape[0]
    out = np.empty((n_b, n_d))
    empty = np.empty(0, dtype=np.int64)
    buf = np.empty(det.shape[1])
    for b in range(n_b):
        for j in range(n_d):
            c = _quantile(det, j, pred, b, empty, q, buf)
            if perm.shape[0] > 0:
                c = min(c, _quantile(det, j, pred, b, perm, q, buf))
            out[b, j] = c
    return out


@numba.njit(cache=True)
def hungarian(cost: NDArray[np.float64]) -> NDArray[np.int64]:  # pragma: no cover - compiled
    """Minimum-cost assignment of a finite (n, m) cost matrix with n ≤ m: the column of
    each row. The shortest-augmenting-path Hungarian algorithm with potentials (Kuhn 1955;
    Munkres 1957; the O(n²m) form of Jonker & Volgenant 1987)."""
    n, m = cost.shape
    u = np.zeros(n + 1)
    v = np.zeros(m + 1)
    p = np.zeros(m + 1, dtype=np.int64)  # p[j]: row (1-based) assigned to column j
    way = np.zeros(m + 1, dtype=np.int64)
    minv = np.empty(m + 1)
    used = np.empty(m + 1, dtype=np.bool_)
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv[:] = np.inf
        used[:] = False
        while True:
            used[j0] = True
            i0 = p[j0]
            delta = np.inf
            j1 = 0
            for j in range(1, m + 1):
                if not used[j]:
                    cur = cost[i0 - 1, j - 1] - u[i0] - v[j]
                    if cur < minv[j]:
                        minv[j] = cur
                        way[j] = j0
                    if minv[j] < delta:
                        delta = minv[j]
                        j1 = j
            for j in range(m + 1):
                if used[j]:
                    u[p[j]] += delta
                    v[j] -= delta
                else:
                    minv[j] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while True:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
            if j0 == 0:
                break
    out = np.full(n, -1, dtype=np.int64)
    for j in range(1, m + 1):
        if p[j] != 0:
            out[p[j] - 1] = j - 1
    return out


@numba.njit(cache=True)
def assign_by_group(
    cost: NDArray[np.float64],  # (B, M) association cost of every body and detection
    group: NDArray[np.int64],  # (M,) device index of each detection, 0..G-1
    n_groups: int,
    gate: float,
) -> NDArray[np.int64]:  # pragma: no cover - compiled
    """:func:`cometh.fusion.association.assign` for every device's detections at once:
    the body assigned to each detection (-1 for none); pairs above ``gate`` or not finite
    are forbidden (cost 1e9 in the Hungarian, then dropped)."""
    n_b, n_m = cost.shape
    out = np.full(n_m, -1, dtype=np.int64)
    if n_b == 0:
        return out
    cols = np.empty(n_m, dtype=np.int64)
    for gi in range(n_groups):
        n = 0
        for j in range(n_m):
            if group[j] == gi:
                cols[n] = j
                n += 1
        if n == 0:
            continue
        sub = np.empty((n_b, n))
        for b in range(n_b):
            for a in range(n):
                c = cost[b, cols[a]]
                sub[b, a] = c if (c <= gate and np.isfinite(c)) else 1e9
        if n_b <= n:
            col_of_row = hungarian(sub)
            for b in range(n_b):
                a = col_of_row[b]
                if sub[b, a] < 1e9:
                    out[cols[a]] = b
        else:
            row_of_col = hungarian(np.ascontiguousarray(sub.T))
            for a in range(n):
                b = row_of_col[a]
                if sub[b, a] < 1e9:
                    out[cols[a]] = b
    return out


@numba.njit(cache=True)
def mean_distances(poses: NDArray[np.float64]) -> NDArray[np.float64]:
    """(B, B) mean keypoint distance between every two poses (B, K, 3)."""  # pragma: no cover
    n_b, n_k = poses.shape[0], poses.shape[1]
    out = np.zeros((n_b, n_b))
    for a in range(n_b):
        for b in range(a + 1, n_b):
            tot = 0.0
            for k in range(n_k):
                dx = poses[a, k, 0] - poses[b, k, 0]
                dy = poses[a, k, 1] - poses[b, k, 1]
                dz = poses[a, k, 2] - poses[b, k, 2]
                tot += np.sqrt(dx * dx + dy * dy + dz * dz)
            out[a, b] = out[b, a] = tot / n_k
    return out
