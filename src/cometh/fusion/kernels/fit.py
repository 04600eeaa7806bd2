"""A whole IK fit in one compiled call: every iteration of every body of a tick.

:func:`ik_fit` is the loop of :func:`cometh.fusion.ik.solve_ik_batch` with the
``"active-set"`` solver — for each body, until its stopping rule holds or the iteration
cap: the step box (:func:`step_box`), the QP terms (:func:`qp_terms`), the box QP
(:func:`cometh.fusion.boxqp.active_set_kernel`), the step ``q ← q ⊕ dq``
(:func:`cometh.model.kernels.integrate_kernel`), the landmarks and Jacobians there
(:func:`cometh.model.kernels.fk_kernel`), the true and linearised residuals
(:func:`step_fit`) and the stopping rules (:func:`ik_progress`) — so that no Python runs
between the kernels. Bodies are independent, so each is fitted to the end before the
next; the result is the batch loop's, body by body. A body whose QP the active-set
iteration could not solve is left where it started and flagged, for the caller to fit
again with the DAQP fallback.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from cometh.fusion.boxqp import BLOCK_TRIES, EXCHANGE_TOL, KKT_TOL, active_set_kernel
from cometh.fusion.kernels.ik import ik_progress, information, qp_terms, step_box, step_fit
from cometh.model.kernels import fk_kernel, integrate_kernel

__all__ = ["FIT_DONE", "FIT_QP_FAILED", "Limits", "Marks", "Tree", "ik_fit"]

FIT_DONE = 0
"""Status of a body fitted here."""
FIT_QP_FAILED = 1
"""Status of a body whose QP needs the fallback: its outputs are its inputs."""

_F = NDArray[np.float64]
_I = NDArray[np.int64]
Limits = tuple[_F, _F, _F, _F]
"""lower_rad, upper_rad, velocity_lower, velocity_upper: (nv,) each."""
Tree = tuple[_I, NDArray[np.bool_], _F, _F, _I, _I]
"""parents, free, axes, rot0, idx_q, idx_v of :class:`cometh.model.tree.KinematicTree`."""
Marks = tuple[_I, _I, _I, _I, _I, _I]
"""Of the landmarks: parent joint, row in the placements, chain_ptr, chain, cols_ptr, cols."""

_QP_ITERATIONS = 100  # active-set solves per QP before the fallback (1 % need over 20)


@numba.njit(cache=True)
def ik_fit(
    q: NDArray[np.float64],  # (B, nq) in: q0; out: the fitted q
    T: NDArray[np.float64],  # (B, n, 3) targets
    w: NDArray[np.float64],  # (B, n) weights
    dt_s: NDArray[np.float64],  # (B,) or empty: no velocity limits
    limits: Limits,
    params: NDArray[np.float64],  # damping, prior, gamma, velocity_scale, tolerance_m
    max_iterations: int,
    model_stop: bool,
    tree: Tree,
    placed: NDArray[np.float64],  # (B, nj + L, 3) the models' placements
    marks: Marks,
    pos: NDArray[np.float64],  # (B, n, 3) in: landmarks at q0; out: at the fitted q
    J: NDArray[np.float64],  # (B, n, 3, nv) in: Jacobians at q0; out: at the fitted q
    active: NDArray[np.int8],  # (B, nv) in: warm start; out: the last QP's active set
    iterations: NDArray[np.int64],  # out (B,)
    fit: NDArray[np.float64],  # out (B,) final weighted squared residual
    start_cost: NDArray[np.float64],  # out (B,)
    converged: NDArray[np.bool_],  # out (B,)
    info: NDArray[np.float64],  # out (B, nv) information diagonal
    status: NDArray[np.int64],  # out (B,) FIT_DONE or FIT_QP_FAILED
) -> None:  # pragma: no cover - compiled
    """Fit every body (see the module docstring); ``params`` holds the
    :func:`cometh.fusion.ik.solve_ik_batch` arguments of the same names."""
    parents, free, axes, rot0, idx_q, idx_v = tree
    lm_joint, lm_row, chain_ptr, chain, cols_ptr, cols = marks
    lower, upper, v_lower, v_upper = limits
    damping, prior, gamma, v_scale, tol = params[0], params[1], params[2], params[3], params[4]
    n_b, nq = q.shape
    n, nv = J.shape[1], J.shape[3]
    exact_ok = model_stop and dt_s.shape[0] > 0
    lo, hi = np.empty((1, nv)), np.empty((1, nv))
    H, g = np.empty((1, nv, nv)), np.empty((1, nv))
    q_new, taken = np.empty((1, nq)), np.empty((1, nv))
    pos_new, J_new = np.empty((1, n, 3)), np.empty((1, n, 3, nv))
    r, r_new = np.empty((1, n, 3)), np.empty((1, n, 3))
    fit_new, fit_model = np.empty(1), np.empty(1)
    cost_old, cost_new, wsum = np.empty(1), np.empty(1), np.empty(1)
    better, stop = np.empty(1, dtype=np.bool_), np.empty(1, dtype=np.bool_)
    dq, qp_iterations = np.empty((1, nv)), np.empty(1, dtype=np.int64)
    qp_failed = np.empty(1, dtype=np.bool_)
    dt_b = np.empty(0) if dt_s.shape[0] == 0 else np.empty(1)
    for b in range(n_b):
        qb, wb, Tb = q[b : b + 1], w[b : b + 1], T[b : b + 1]
        pb, Jb = pos[b : b + 1].copy(), J[b : b + 1].copy()
        if dt_b.shape[0] > 0:
            dt_b[0] = dt_s[b]
        cost = 0.0
        total = 0.0
        for k in range(n):
            total += w[b, k]
            for c in range(3):
                r[0, k, c] = T[b, k, c] - pb[0, k, c]
                cost += w[b, k] * r[0, k, c] * r[0, k, c]
        wsum[0] = max(total, 1e-300)
        start_cost[b] = cost
        fit_b = cost
        taken[:] = 0.0
        q0 = qb.copy()
        warm0 = active[b : b + 1].copy()
        status[b] = FIT_DONE
        converged[b] = False
        it = 0
        while it < max_iterations:
            step_box(qb, taken, dt_b, lower, upper, v_lower, v_upper, gamma, v_scale, wb,
                     cols_ptr, cols, prior == 0.0, lo, hi)  # fmt: skip
            qp_terms(Jb, r, wb, cols_ptr, cols, damping + prior, prior, taken, H, g)
            act = active[b : b + 1]  # the warm start, overwritten by the new active set
            if active_set_kernel(H, g, lo, hi, act, _QP_ITERATIONS, BLOCK_TRIES, EXCHANGE_TOL,
                                 KKT_TOL, dq, act, qp_iterations, qp_failed):  # fmt: skip
                status[b] = FIT_QP_FAILED
                break
            integrate_kernel(qb, dq, free, idx_q, idx_v, q_new)
            fk_kernel(q_new, parents, free, axes, rot0, placed[b : b + 1], idx_q, idx_v,
                      lm_joint, lm_row, chain_ptr, chain, pos_new, J_new)  # fmt: skip
            step_fit(Tb, pos_new, wb, r, Jb, dq, cols_ptr, cols, r_new, fit_new, fit_model)
            c_new = fit_new[0]
            if prior != 0.0:
                for i in range(nv):
                    c_new += prior * (taken[0, i] + dq[0, i]) ** 2
            cost_old[0], cost_new[0] = cost, c_new
            it += 1
            ik_progress(cost_old, cost_new, fit_new, fit_model, wsum, dq, tol, exact_ok,
                        better, stop)  # fmt: skip  # an overshoot is undone and ends the fit
            if better[0]:
                qb[0] = q_new[0]
                for i in range(nv):
                    taken[0, i] += dq[0, i]
                r, r_new = r_new, r  # swap the buffers: the new ones become current
                pb, pos_new = pos_new, pb
                Jb, J_new = J_new, Jb
                cost, fit_b = c_new, fit_new[0]
            if stop[0]:
                converged[b] = True
                break
        if status[b] == FIT_QP_FAILED:  # as it came in, for the caller's fallback
            qb[0] = q0[0]
            active[b] = warm0[0]
            continue
        iterations[b] = it
        fit[b] = fit_b
        pos[b] = pb[0]
        J[b] = Jb[0]
        information(Jb, wb, cols_ptr, cols, info[b : b + 1])
