"""Inverse kinematics: the QP terms, its box, the residuals and stopping rules of a step.

- :func:`qp_terms`, :func:`step_box` — :func:`cometh.fusion.qp.build_qp_batch`'s H and
  g, and :func:`cometh.fusion.qp.step_bounds_batch`;
- :func:`step_fit`, :func:`ik_progress` — the residuals and stopping rules of
  :func:`cometh.fusion.ik.solve_ik_batch`;
- :func:`information` — the diagonal of a fit's information matrix.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["ik_progress", "information", "qp_terms", "step_box", "step_fit"]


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
