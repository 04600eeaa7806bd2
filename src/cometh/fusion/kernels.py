"""Compiled (numba) per-tick kernels of the fuser: association cost and detection cleaning.

Each kernel computes exactly what its numpy reference computes — the tests hold them
equal on random inputs — but without numpy's per-call overhead, which dominates on the
fuser's small arrays (12 keypoints × 3 coordinates, a few dozen detections per tick):

- :func:`kappa2_cost` — :func:`cometh.fusion.association.association_cost`, optionally
  the minimum over a whole-skeleton left/right swap;
- :func:`clean_rows` — :func:`cometh.fusion.swap.correct_swaps` (for the rows of
  confirmed bodies) followed by :func:`cometh.fusion.outliers.remove_outliers_batch`;
- :func:`qp_terms`, :func:`step_box` — :func:`cometh.fusion.qp.build_qp_batch`'s H and
  g, and :func:`cometh.fusion.qp.step_bounds_batch`; :func:`step_fit` and
  :func:`ik_progress` — the residuals and stopping rules of an IK step;
- :func:`filter_detections` — the filters and weights of pre-processing;
- :func:`merge_rows` — the per-body weighted means of :mod:`cometh.fusion.merge`;
- :func:`information` — the diagonal of an IK fit's information matrix;
- :func:`hungarian` — ``scipy.optimize.linear_sum_assignment`` for the small matrices
  of one device's detections against the bodies, and :func:`assign_by_group` —
  :func:`cometh.fusion.association.assign` for every device at once.
- :func:`ca_predict`, :func:`kalman_correct` — :func:`cometh.fusion.kalman.predict` and
  :func:`cometh.fusion.kalman.update`, in place.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "assign_by_group",
    "ca_predict",
    "clean_rows",
    "filter_detections",
    "hungarian",
    "ik_progress",
    "information",
    "kalman_correct",
    "kappa2_cost",
    "mean_distances",
    "merge_rows",
    "qp_terms",
    "step_box",
    "step_fit",
]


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


@numba.njit(cache=True)
def clean_rows(
    x: NDArray[np.float64],  # (R, K, 3) detections, cleaned in place
    pred: NDArray[np.float64],  # (R, K, 3) prediction of each row's body
    confirmed: NDArray[np.bool_],  # (R,) swaps and gate apply
    perms: NDArray[np.int64],  # (S, K) left/right permutations
    margin: float,
    gate_m: float,
    bone_a: NDArray[np.int64],  # (M,)
    bone_b: NDArray[np.int64],
    length_m: NDArray[np.float64],  # (R, M) expected length of each bone per row
    rel: float,
    abs_m: float,
    removed: NDArray[np.bool_],  # out (R, K)
    swapped: NDArray[np.int64],  # out (R,) index of the applied permutation, or -1
) -> None:  # pragma: no cover - compiled
    n_r, n_k = x.shape[0], x.shape[1]
    n_m = bone_a.shape[0]
    n_s = perms.shape[0]
    tmp = np.empty((n_k, 3))
    far = np.empty(n_k)
    err = np.empty(n_m)
    score = np.empty(n_k)
    touched = np.empty(n_k)
    for r in range(n_r):
        swapped[r] = -1
        removed[r, :] = False
        if confirmed[r] and n_s > 0:  # undo the cheapest swap if clearly better
            costs = np.empty(n_s + 1)
            for s in range(n_s + 1):
                tot, cnt = 0.0, 0
                for k in range(n_k):
                    kk = k if s == 0 else perms[s - 1, k]
                    dx = x[r, kk, 0] - pred[r, k, 0]
                    dy = x[r, kk, 1] - pred[r, k, 1]
                    dz = x[r, kk, 2] - pred[r, k, 2]
                    d = np.sqrt(dx * dx + dy * dy + dz * dz)
                    if np.isfinite(d):
                        tot += d
                        cnt += 1
                costs[s] = tot / cnt if cnt > 0 else np.inf
            best = 1
            for s in range(2, n_s + 1):
                if costs[s] < costs[best]:
                    best = s
            if costs[best] < margin * costs[0]:
                swapped[r] = best - 1
                for k in range(n_k):
                    for c in range(3):
                        tmp[k, c] = x[r, perms[best - 1, k], c]
                x[r] = tmp
        for k in range(n_k):
            dx = x[r, k, 0] - pred[r, k, 0]
            dy = x[r, k, 1] - pred[r, k, 1]
            dz = x[r, k, 2] - pred[r, k, 2]
            d = np.sqrt(dx * dx + dy * dy + dz * dz)
            if confirmed[r] and d > gate_m:
                removed[r, k] = True
                x[r, k, :] = np.nan
            far[k] = min(max(d, 0.0), 100.0) if np.isfinite(d) else 0.0
        for _ in range(n_k):
            any_bad = False
            for m in range(n_m):
                dx = x[r, bone_a[m], 0] - x[r, bone_b[m], 0]
                dy = x[r, bone_a[m], 1] - x[r, bone_b[m], 1]
                dz = x[r, bone_a[m], 2] - x[r, bone_b[m], 2]
                err[m] = abs(np.sqrt(dx * dx + dy * dy + dz * dz) - length_m[r, m])
                tol = max(rel * length_m[r, m], abs_m)
                if err[m] > tol:
                    any_bad = True
            if not any_bad:
                break
            score[:] = 0.0
            touched[:] = 0.0
            for m in range(n_m):
                tol = max(rel * length_m[r, m], abs_m)
                v = 1.0 if err[m] > tol else (-1.0 if err[m] <= tol else 0.0)
                score[bone_a[m]] += v
                score[bone_b[m]] += v
                if err[m] > tol:
                    touched[bone_a[m]] += 1.0
                    touched[bone_b[m]] += 1.0
            worst, best_score = -1, -np.inf
            for k in range(n_k):
                if touched[k] > 0:
                    sk = score[k] + 1e-3 * far[k]
                    if sk > best_score or worst < 0:
                        worst, best_score = k, sk
            x[r, worst, :] = np.nan
            removed[r, worst] = True


@numba.njit(cache=True)
def qp_terms(
    J: NDArray[np.float64],  # (B, n, 3, nv) point Jacobians
    r: NDArray[np.float64],  # (B, n, 3) residuals r̄_k
    w: NDArray[np.float64],  # (B, n) weights W_k
    cols_ptr: NDArray[np.int64],  # (n + 1,) CSR pointers of the columns moving landmark k
    cols: NDArray[np.int64],
    diag: float,  # damping + prior
    prior: float,
    dq_taken: NDArray[np.float64],  # (B, nv)
    H: NDArray[np.float64],  # out (B, nv, nv)
    g: NDArray[np.float64],  # out (B, nv)
) -> None:  # pragma: no cover - compiled
    """``H = 2(Σ_k W_k J_kᵀJ_k + diag·I)``, ``g = −2 Σ_k W_k J_kᵀ r̄_k + 2 prior dq₀``
    (:func:`cometh.fusion.qp.build_qp_batch`), visiting only the columns that move each
    landmark (the others of ``J_k`` are zero)."""
    n_b, n, nv = J.shape[0], J.shape[1], J.shape[3]
    for b in range(n_b):
        H[b] = 0.0
        g[b] = 0.0
        for k in range(n):
            wk = w[b, k]
            if wk <= 0.0:
                continue
            for ii in range(cols_ptr[k], cols_ptr[k + 1]):
                i = cols[ii]
                a0, a1, a2 = J[b, k, 0, i] * wk, J[b, k, 1, i] * wk, J[b, k, 2, i] * wk
                g[b, i] -= 2.0 * (a0 * r[b, k, 0] + a1 * r[b, k, 1] + a2 * r[b, k, 2])
                for jj in range(ii, cols_ptr[k + 1]):
                    j = cols[jj]
                    H[b, i, j] += 2.0 * (
                        a0 * J[b, k, 0, j] + a1 * J[b, k, 1, j] + a2 * J[b, k, 2, j]
                    )
        for i in range(nv):
            H[b, i, i] += 2.0 * diag
            g[b, i] += 2.0 * prior * dq_taken[b, i]
            for j in range(i + 1, nv):  # the upper triangle was accumulated (cols sorted)
                H[b, j, i] = H[b, i, j]


@numba.njit(cache=True)
def ca_predict(
    x: NDArray[np.float64],  # (B, n, 3) in/out
    P: NDArray[np.float64],  # (B, n, 3, 3) in/out
    dt_s: NDArray[np.float64],  # (B,)
    process_noise: NDArray[np.float64],  # (B,)
) -> None:  # pragma: no cover - compiled
    """:func:`cometh.fusion.kalman.predict` in place, one step and noise per batch entry."""
    F = np.zeros((3, 3))
    FP = np.empty((3, 3))
    for b in range(x.shape[0]):
        a = dt_s[b]
        F[0, 0] = F[1, 1] = F[2, 2] = 1.0
        F[0, 1] = F[1, 2] = a
        F[0, 2] = 0.5 * a * a
        for i in range(x.shape[1]):
            x0, x1, x2 = x[b, i, 0], x[b, i, 1], x[b, i, 2]
            x[b, i, 0] = x0 + F[0, 1] * x1 + F[0, 2] * x2
            x[b, i, 1] = x1 + F[1, 2] * x2
            for r in range(3):
                for c in range(3):
                    FP[r, c] = (
                        F[r, 0] * P[b, i, 0, c] + F[r, 1] * P[b, i, 1, c] + F[r, 2] * P[b, i, 2, c]
                    )
            for r in range(3):
                for c in range(3):
                    P[b, i, r, c] = FP[r, 0] * F[c, 0] + FP[r, 1] * F[c, 1] + FP[r, 2] * F[c, 2]
                P[b, i, r, r] += process_noise[b]


@numba.njit(cache=True)
def kalman_correct(
    x: NDArray[np.float64],  # (B, n, 3) in/out
    P: NDArray[np.float64],  # (B, n, 3, 3) in/out
    z: NDArray[np.float64],  # (B, n) measured values
    r: NDArray[np.float64],  # (B, n) measurement noise
) -> None:  # pragma: no cover - compiled
    """:func:`cometh.fusion.kalman.update` in place (every DOF measured)."""
    K = np.empty(3)
    for b in range(x.shape[0]):
        for i in range(x.shape[1]):
            s = P[b, i, 0, 0] + r[b, i]
            for k in range(3):
                K[k] = P[b, i, k, 0] / s
            innov = z[b, i] - x[b, i, 0]
            p0 = P[b, i, 0].copy()
            for k in range(3):
                x[b, i, k] += K[k] * innov
                for c in range(3):
                    P[b, i, k, c] -= K[k] * p0[c]


@numba.njit(cache=True)
def filter_detections(
    kp: NDArray[np.float64],  # (D, K, 3) keypoints of the message layouts
    conf: NDArray[np.float64],  # (D, K)
    centre: NDArray[np.float64],  # (D, 3) camera centre of each detection
    located: NDArray[np.bool_],  # (D,) whether the camera centre is known
    limit_m: NDArray[np.float64],  # (D,) range limit (already scaled)
    index: NDArray[np.int64],  # (D, K) internal landmark of each keypoint
    min_confidence: float,
    identity: bool,
    sigma0_m: float,
    k_per_m: float,
    min_keypoints: int,
    x: NDArray[np.float64],  # out (D, N, 3), NaN-filled by the caller
    w: NDArray[np.float64],  # out (D, N), zero-filled by the caller
    enough: NDArray[np.bool_],  # out (D,)
) -> None:  # pragma: no cover - compiled
    """The keypoint filters and weights of :func:`cometh.fusion.preprocess.preprocess_messages`."""
    for d in range(kp.shape[0]):
        count = 0
        for k in range(kp.shape[1]):
            px, py, pz = kp[d, k, 0], kp[d, k, 1], kp[d, k, 2]
            c = conf[d, k]
            if not (np.isfinite(px) and np.isfinite(py) and np.isfinite(pz)):
                continue
            if not (c >= min_confidence and c > 0.0):
                continue
            dist = 0.0
            if located[d]:
                dx, dy, dz = px - centre[d, 0], py - centre[d, 1], pz - centre[d, 2]
                dist = np.sqrt(dx * dx + dy * dy + dz * dz)
                if not dist <= limit_m[d]:
                    continue
            j = index[d, k]
            x[d, j, 0], x[d, j, 1], x[d, j, 2] = px, py, pz
            if identity:
                w[d, j] = 1.0
            else:
                sigma = sigma0_m + k_per_m * dist * dist
                w[d, j] = c / (sigma * sigma)
            count += 1
        enough[d] = count >= max(min_keypoints, 1)


@numba.njit(cache=True)
def step_box(
    q: NDArray[np.float64],  # (B, nq)
    dq_taken: NDArray[np.float64],  # (B, nv)
    dt_s: NDArray[np.float64],  # (B,), or empty for no velocity limits
    lower_rad: NDArray[np.float64],  # (nv,) position limits (root entries unused)
    upper_rad: NDArray[np.float64],
    velocity_lower: NDArray[np.float64],  # (nv,)
    velocity_upper: NDArray[np.float64],
    gamma: float,
    velocity_scale: float,
    w: NDArray[np.float64],  # (B, n) keypoint weights
    cols_ptr: NDArray[np.int64],  # (n + 1,) columns moving each landmark (CSR)
    cols: NDArray[np.int64],
    pin_still: bool,
    lo: NDArray[np.float64],  # out (B, nv)
    hi: NDArray[np.float64],  # out (B, nv)
) -> None:  # pragma: no cover - compiled
    """:func:`cometh.fusion.qp.step_bounds_batch`; with ``pin_still`` the DOFs that move no
    keypoint of positive weight get the box [0, 0] (their QP solution is 0 anyway)."""
    n_b, nv = dq_taken.shape
    moving = np.zeros(nv, dtype=np.bool_)
    for b in range(n_b):
        for i in range(nv):
            if i < 6:
                lo[b, i], hi[b, i] = -np.inf, np.inf
            else:
                lo[b, i] = gamma * (lower_rad[i] - q[b, i + 1])
                hi[b, i] = gamma * (upper_rad[i] - q[b, i + 1])
            if dt_s.shape[0] > 0:
                s = velocity_scale * dt_s[b]
                lo[b, i] = max(lo[b, i], velocity_lower[i] * s - dq_taken[b, i])
                hi[b, i] = min(hi[b, i], velocity_upper[i] * s - dq_taken[b, i])
            lo[b, i] = min(lo[b, i], 0.0)  # a joint outside its range may move back or stay
            hi[b, i] = max(hi[b, i], 0.0)
        if pin_still:
            moving[:] = False
            for k in range(w.shape[1]):
                if w[b, k] > 0.0:
                    for c in range(cols_ptr[k], cols_ptr[k + 1]):
                        moving[cols[c]] = True
            for i in range(nv):
                if not moving[i]:
                    lo[b, i] = 0.0
                    hi[b, i] = 0.0


@numba.njit(cache=True)
def step_fit(
    T: NDArray[np.float64],  # (B, n, 3) targets
    pos_new: NDArray[np.float64],  # (B, n, 3) landmarks after the step
    w: NDArray[np.float64],  # (B, n)
    r: NDArray[np.float64],  # (B, n, 3) residuals before the step
    J: NDArray[np.float64],  # (B, n, 3, nv) Jacobians before the step
    dq: NDArray[np.float64],  # (B, nv) the step
    cols_ptr: NDArray[np.int64],
    cols: NDArray[np.int64],
    r_new: NDArray[np.float64],  # out (B, n, 3) residuals after the step
    fit_new: NDArray[np.float64],  # out (B,) Σ w ‖r_new‖²
    fit_model: NDArray[np.float64],  # out (B,) Σ w ‖r − J dq‖², the linearised prediction
) -> None:  # pragma: no cover - compiled
    """The true and the linearised weighted squared residual after an IK step."""
    for b in range(T.shape[0]):
        f_new, f_mod = 0.0, 0.0
        for k in range(T.shape[1]):
            for c in range(3):
                r_new[b, k, c] = T[b, k, c] - pos_new[b, k, c]
            if w[b, k] <= 0.0:
                continue
            for c in range(3):
                lin = r[b, k, c]
                for ii in range(cols_ptr[k], cols_ptr[k + 1]):
                    lin -= J[b, k, c, cols[ii]] * dq[b, cols[ii]]
                f_new += w[b, k] * r_new[b, k, c] * r_new[b, k, c]
                f_mod += w[b, k] * lin * lin
        fit_new[b] = f_new
        fit_model[b] = f_mod


@numba.njit(cache=True)
def merge_rows(
    x: NDArray[np.float64],  # (R, N, 3) cleaned detections (NaN: missing)
    w: NDArray[np.float64],  # (R, N) weights
    owner: NDArray[np.int64],  # (R,) body of each row
    targets: NDArray[np.float64],  # out (B, N, 3), zero-filled by the caller
    wsum: NDArray[np.float64],  # out (B, N), zero-filled by the caller
) -> None:  # pragma: no cover - compiled
    """Per body and keypoint the weighted mean of its detections' finite keypoints."""
    for r in range(x.shape[0]):
        b = owner[r]
        for k in range(x.shape[1]):
            wk = w[r, k]
            if wk > 0.0 and np.isfinite(x[r, k, 0] + x[r, k, 1] + x[r, k, 2]):
                wsum[b, k] += wk
                for c in range(3):
                    targets[b, k, c] += wk * x[r, k, c]
    for b in range(targets.shape[0]):
        for k in range(targets.shape[1]):
            if wsum[b, k] > 0.0:
                for c in range(3):
                    targets[b, k, c] /= wsum[b, k]


@numba.njit(cache=True)
def information(
    J: NDArray[np.float64],  # (B, n, 3, nv)
    w: NDArray[np.float64],  # (B, n)
    cols_ptr: NDArray[np.int64],
    cols: NDArray[np.int64],
    out: NDArray[np.float64],  # out (B, nv)
) -> None:  # pragma: no cover - compiled
    """Diagonal of Σ_k W_k J_kᵀJ_k per body."""
    out[:] = 0.0
    for b in range(J.shape[0]):
        for k in range(J.shape[1]):
            if w[b, k] <= 0.0:
                continue
            for ii in range(cols_ptr[k], cols_ptr[k + 1]):
                i = cols[ii]
                out[b, i] += w[b, k] * (
                    J[b, k, 0, i] ** 2 + J[b, k, 1, i] ** 2 + J[b, k, 2, i] ** 2
                )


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


@numba.njit(cache=True)
def ik_progress(
    cost_old: NDArray[np.float64],  # (m,) cost before the step
    cost_new: NDArray[np.float64],  # (m,) cost after it
    fit_new: NDArray[np.float64],  # (m,) weighted squared residual after it
    fit_model: NDArray[np.float64],  # (m,) the same as the linearised model predicted
    wsum: NDArray[np.float64],  # (m,) total weight
    dq: NDArray[np.float64],  # (m, nv) the step
    tolerance_m: float,
    model_stop: bool,
    better: NDArray[np.bool_],  # out (m,): the step lowered the cost (else it is undone)
    stop: NDArray[np.bool_],  # out (m,): the fit has converged
) -> None:  # pragma: no cover - compiled
    """The stopping rules of :func:`cometh.fusion.ik.solve_ik_batch` for one iteration."""
    for b in range(cost_old.shape[0]):
        better[b] = cost_new[b] <= cost_old[b]
        if not better[b]:
            stop[b] = True
            continue
        now = np.sqrt(max(fit_new[b], 0.0) / wsum[b])
        before = np.sqrt(max(fit_new[b] + cost_old[b] - cost_new[b], 0.0) / wsum[b])
        moved = False
        for i in range(dq.shape[1]):
            if dq[b, i] != 0.0:
                moved = True
                break
        stop[b] = before - now <= tolerance_m or not moved
        if model_stop and abs(now - np.sqrt(max(fit_model[b], 0.0) / wsum[b])) <= tolerance_m:
            stop[b] = True
