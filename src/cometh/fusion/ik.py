"""Multi-source QP inverse kinematics (paper 3.3.2, equations 4-5), in the efficient form.

Per iteration, with the current landmark positions ``x_k``, Jacobians ``J_k`` (3 x nv)
and targets ``x_{T,kc}`` from sources c with weights ``w_kc``, the paper's slack
formulation ``min dqᵀΛdq + Σ_c δ_cᵀ D δ_c`` s.t. ``x_c + J_c dq = x_{T,c} + δ_c`` is solved
with the slacks eliminated and the rows of one keypoint collapsed:

    Σ_c w_kc ‖J_k dq − r_kc‖² = W_k ‖J_k dq − r̄_k‖² + const,
    W_k = Σ_c w_kc,  r̄_k = Σ_c w_kc r_kc / W_k,  r_kc = x_{T,kc} − x_k,

so the QP is ``min ½ dqᵀ H dq + gᵀ dq`` with ``H = 2(Λ + Σ_k W_k J_kᵀJ_k)``,
``g = −2 Σ_k W_k J_kᵀ r̄_k``, under the box

    max(γ(q_L − q), v_L dt − dq₀) ≤ dq ≤ min(γ(q_U − q), v_U dt − dq₀),

the barrier of the position limits and the velocity limits over the real elapsed time
``dt`` (``dq₀`` is the displacement already taken in this step). DAQP solves the box QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np
from numpy.typing import NDArray

from cometh.model import BodyModel, Kinematics, LandmarkSet

__all__ = [
    "IKResult",
    "QPProblem",
    "QPSolution",
    "StepBounds",
    "build_qp",
    "solve_box_qp",
    "solve_ik",
    "step_bounds",
]


@dataclass(frozen=True)
class QPProblem:
    """``min ½ xᵀ H x + gᵀ x`` s.t. ``lower ≤ x ≤ upper``; H (n, n), g, lower, upper (n,)."""

    H: NDArray[np.float64]
    g: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]


@dataclass(frozen=True)
class IKResult:
    """Outcome of :func:`solve_ik`.

    Attributes:
        q: (nq,) fitted configuration.
        iterations: QP iterations made.
        residual: final weighted squared residual Σ_k W_k ‖x_k − r̄_k‖² (m² · weight).
        initial_residual: the same at the start.
        converged: whether the residual stopped improving before the iteration cap.
        active: active bounds of the last QP (-1 lower, +1 upper), to warm-start the next.
        information: (nv,) diagonal of the fit's information matrix Σ_k W_k J_kᵀJ_k at
            the last linearisation (1/rad², or 1/m² for the root translation); its inverse
            approximates the variance of each fitted DOF.
    """

    q: NDArray[np.float64]
    iterations: int
    residual: float
    initial_residual: float
    converged: bool
    active: NDArray[np.int8] | None = None
    information: NDArray[np.float64] | None = None


def build_qp(
    jacobians: NDArray[np.floating],
    residuals_m: NDArray[np.floating],
    weights: NDArray[np.floating],
    damping: float,
    lower: NDArray[np.floating],
    upper: NDArray[np.floating],
    prior: float = 0.0,
    dq_taken: NDArray[np.floating] | None = None,
) -> QPProblem:
    """Assemble the collapsed IK QP.

    With ``prior`` > 0 the cost also holds ``prior · ‖dq₀ + dq‖²``, a Gaussian prior
    centred on the start of the fit (the Kalman prediction): unlike the per-step damping
    it stays in the converged solution and keeps weakly observed DOFs from drifting.

    Args:
        jacobians: (n, 3, nv) point Jacobians of the n observed keypoints.
        residuals_m: (n, 3) weighted-mean target minus current position, r̄_k.
        weights: (n,) total weight W_k of each keypoint (1/m²).
        damping: Λ = damping · I.
        lower, upper: (nv,) box on ``dq``.
        dq_taken: (nv,) displacement already taken in this fit (for the prior).
    """
    J = np.asarray(jacobians, dtype=float)
    n, _, nv = J.shape
    sw = np.sqrt(np.asarray(weights, dtype=float))
    Jw = (J * sw[:, None, None]).reshape(3 * n, nv)
    rw = (np.asarray(residuals_m, dtype=float) * sw[:, None]).reshape(3 * n)
    H = 2.0 * (Jw.T @ Jw)
    H[np.diag_indices(nv)] += 2.0 * (damping + prior)
    g = -2.0 * (Jw.T @ rw)
    if prior > 0.0 and dq_taken is not None:
        g += 2.0 * prior * np.asarray(dq_taken, dtype=float)
    return QPProblem(H, g, np.asarray(lower, float), np.asarray(upper, float))


@dataclass(frozen=True)
class QPSolution:
    """Solution ``x`` of a box QP and its active bounds (-1 lower, +1 upper, 0 free)."""

    x: NDArray[np.float64]
    active: NDArray[np.int8]


def solve_box_qp(problem: QPProblem, warm: NDArray[np.int8] | None = None) -> QPSolution:
    """Solve a box-constrained QP with DAQP (its simple-bounds form).

    ``warm`` (active bounds of a previous, similar solve) seeds DAQP's working set.
    """
    H, g, lo, hi = problem.H, problem.g, problem.lower, problem.upper
    n = g.size
    sense = np.zeros(n, dtype=np.int32)
    if warm is not None:
        sense[warm > 0] = 1  # active at the upper bound
        sense[warm < 0] = 3  # active at the lower bound
    x, _, flag, _ = daqp.solve(H, g, np.zeros((0, n)), hi, lo, sense)
    if flag < 1 and warm is not None:  # a stale working set: solve cold
        x, _, flag, _ = daqp.solve(H, g, np.zeros((0, n)), hi, lo, np.zeros_like(sense))
    if flag < 1:  # numerically infeasible box: fall back to the clipped Newton step
        x = np.clip(np.linalg.solve(H, -g), lo, hi)
    x = np.asarray(x, dtype=float)
    span = 1e-12 * np.maximum(1.0, np.abs(x))
    active = np.zeros(n, dtype=np.int8)
    active[(x <= lo + span) & (lo < 0)] = -1
    active[(x >= hi - span) & (hi > 0)] = 1
    return QPSolution(x, active)


@dataclass(frozen=True)
class StepBounds:
    """The box ``lower ≤ dq ≤ upper`` (nv,) on the next IK step."""

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]


def step_bounds(
    body: BodyModel,
    q: NDArray[np.floating],
    dq_taken: NDArray[np.floating],
    dt_s: float | None,
    gamma: float,
    velocity_scale: float,
) -> StepBounds:
    """The box on the next ``dq`` (see the module docstring); ``dt_s=None`` drops the
    velocity limits (a body's first fit)."""
    angles = np.asarray(q, dtype=float)[7:]
    lo = np.full(body.nv, -np.inf)
    hi = np.full(body.nv, np.inf)
    lo[6:] = gamma * (body.lower_rad[6:] - angles)
    hi[6:] = gamma * (body.upper_rad[6:] - angles)
    if dt_s is not None:
        lo = np.maximum(lo, velocity_scale * body.velocity_lower * dt_s - dq_taken)
        hi = np.minimum(hi, velocity_scale * body.velocity_upper * dt_s - dq_taken)
    lo = np.minimum(lo, 0.0)  # a joint outside its range may always move back or stay
    hi = np.maximum(hi, 0.0)
    return StepBounds(lo, hi)


def solve_ik(
    body: BodyModel,
    q0: NDArray[np.floating],
    landmarks: LandmarkSet,
    targets_m: NDArray[np.floating],
    weights: NDArray[np.floating],
    *,
    dt_s: float | None,
    damping: float = 1.0,
    prior: float = 0.0,
    gamma: float = 1.0,
    velocity_scale: float = 1.0,
    max_iterations: int = 100,
    tolerance_m: float = 1e-3,
    warm: NDArray[np.int8] | None = None,
    start_kinematics: Kinematics | None = None,
    model_stop: bool = True,
) -> IKResult:
    """Iterate the QP from ``q0`` until the weighted squared residual converges.

    Args:
        landmarks: the n landmarks that have targets.
        targets_m: (n, 3) weighted-mean target of each landmark.
        weights: (n,) total weight of each landmark (positive).
        dt_s: real time since the last fit (velocity limits), or ``None``.
        prior: weight of the prior on the total displacement (see :func:`build_qp`).
        tolerance_m: converged when an iteration lowers the weighted RMS keypoint residual
            ``sqrt(Σ W_k‖r_k‖² / Σ W_k)`` by less than this (m), or when the residual it
            reached matches the linearised model's prediction to within this (then the
            point minimises the true cost in the box and a further step would not move).
        warm: active bounds of a previous fit, to seed the QP solver.
        start_kinematics: positions and Jacobians of ``landmarks`` at ``q0`` when the
            caller has them already.
        model_stop: allow the model-agreement stop (see ``tolerance_m``) when ``dt_s`` is
            given; a first fit from a rough guess always iterates on the residual alone.
    """
    q = np.asarray(q0, dtype=float).copy()
    T = np.asarray(targets_m, dtype=float)
    w = np.asarray(weights, dtype=float)
    wsum = float(w.sum())
    dq_taken = np.zeros(body.nv)
    kin = (
        start_kinematics if start_kinematics is not None else body.fk(q, landmarks, jacobians=True)
    )
    J = kin.jacobians
    if J is None:
        J = body.fk(q, landmarks, jacobians=True).jacobians
        assert J is not None
    r = T - kin.positions_m
    cost = float(np.sum(w * np.sum(r * r, axis=1)))
    start = fit = cost
    it, converged = 0, False
    active = np.zeros(body.nv, dtype=np.int8) if warm is None else warm.copy()
    while it < max_iterations:
        box = step_bounds(body, q, dq_taken, dt_s, gamma, velocity_scale)
        lo, hi = box.lower, box.upper
        # DOFs that move no observed keypoint stay put (0 is always inside the box): the
        # QP is solved over the others only.
        moving = np.abs(J).sum(axis=(0, 1)) > 0.0
        if prior > 0.0:
            moving |= dq_taken != 0.0
        cols = np.flatnonzero(moving)
        qp = build_qp(J[:, :, cols], r, w, damping, lo[cols], hi[cols], prior, dq_taken[cols])
        sol = solve_box_qp(qp, active[cols])
        dq = np.zeros(body.nv)
        dq[cols] = sol.x
        active[:] = 0
        active[cols] = sol.active
        q_new = body.integrate(q, dq)
        r_new = T - body.landmarks(q_new, landmarks)
        fit_new = float(np.sum(w * np.sum(r_new * r_new, axis=1)))
        r_model = r - J @ dq  # the residual the linearised model predicted
        fit_model = float(np.sum(w * np.sum(r_model * r_model, axis=1)))
        taken = dq_taken + dq
        cost_new = fit_new + prior * float(taken @ taken)
        it += 1
        if cost_new > cost:  # linearisation overshoot: keep the better iterate
            converged = True
            break
        gain = cost - cost_new
        q, r, dq_taken = q_new, r_new, taken
        cost, fit = cost_new, fit_new
        rms_gain = np.sqrt(max(fit + gain, 0.0) / wsum) - np.sqrt(max(fit, 0.0) / wsum)
        # The model was exact to within the tolerance: the new point already minimises the
        # true cost in the box, and another step would not move it.
        model_gap = abs(np.sqrt(max(fit, 0.0) / wsum) - np.sqrt(max(fit_model, 0.0) / wsum))
        exact = model_stop and dt_s is not None and model_gap <= tolerance_m
        if rms_gain <= tolerance_m or exact or not np.any(dq):
            converged = True
            break
        if it < max_iterations:  # linearise again only when another step will be taken
            J = body.fk(q, landmarks, jacobians=True).jacobians
            assert J is not None
    info = np.einsum("n,nij,nij->j", w, J, J)
    return IKResult(q, it, fit, start, converged, active, info)
