"""Constant-acceleration Kalman filter per DOF (paper 3.3.3, equations 6-11).

Each of the n DOFs has the state ``[q, q̇, q̈]`` with transition

    F(dt) = [[1, dt, dt²/2], [0, 1, dt], [0, 0, 1]],   H = [1, 0, 0],

prediction ``x⁻ = F x⁺``, ``P⁻ = F P⁺ Fᵀ + Σ`` and correction with the gain
``K = P⁻ Hᵀ (H P⁻ Hᵀ + R)⁻¹``: ``x⁺ = x⁻ + K (z − H x⁻)``, ``P⁺ = (I − K H) P⁻``.
All n filters run at once; the functions are pure, taking and returning (x, P).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "KalmanState",
    "ca_transition",
    "ca_transition_batch",
    "initial_state",
    "predict",
    "update",
]


@dataclass(frozen=True)
class KalmanState:
    """States ``x`` (n, 3) = [value, rate, acceleration] and covariances ``P`` (n, 3, 3)."""

    x: NDArray[np.float64]
    P: NDArray[np.float64]


def ca_transition(dt_s: float) -> NDArray[np.float64]:
    """F(dt) of the constant-acceleration model, (3, 3)."""
    return ca_transition_batch(np.asarray(dt_s, dtype=float))


def ca_transition_batch(dt_s: NDArray[np.floating]) -> NDArray[np.float64]:
    """F(dt) for an array of steps: (..., 3, 3) for ``dt_s`` of shape (...)."""
    dt = np.asarray(dt_s, dtype=float)
    F = np.zeros((*dt.shape, 3, 3))
    F[..., 0, 0] = F[..., 1, 1] = F[..., 2, 2] = 1.0
    F[..., 0, 1] = F[..., 1, 2] = dt
    F[..., 0, 2] = 0.5 * dt * dt
    return F


def initial_state(values: NDArray[np.floating], variance: float = 1.0) -> KalmanState:
    """Filters at ``values`` (n,) with zero rate and acceleration, P = variance · I."""
    v = np.asarray(values, dtype=float)
    x = np.zeros((v.size, 3))
    x[:, 0] = v
    P = np.broadcast_to(np.eye(3) * variance, (v.size, 3, 3)).copy()
    return KalmanState(x, P)


def predict(
    state: KalmanState,
    dt_s: float | NDArray[np.floating],
    process_noise: float | NDArray[np.floating],
) -> KalmanState:
    """Equations 7-8 with Σ = process_noise · I.

    The state may hold a batch: ``x`` (..., n, 3) and ``P`` (..., n, 3, 3), with ``dt_s``
    a scalar or one step per batch entry (shape ``x.shape[:-2]``) and ``process_noise``
    broadcastable to ``x.shape[:-1]``. In closed form, with ``x = [q, q̇, q̈]``:
    ``q⁻ = q + dt q̇ + dt²/2 q̈``, ``q̇⁻ = q̇ + dt q̈``.
    """
    F = ca_transition_batch(np.asarray(dt_s, dtype=float))  # (..., 3, 3)
    x, P = state.x, state.P
    x_new = x @ np.swapaxes(F, -1, -2)
    # vec(F P Fᵀ) = (F ⊗ F) vec(P) (row-major vec): one product for the n filters.
    kron = (F[..., :, None, :, None] * F[..., None, :, None, :]).reshape(*F.shape[:-2], 9, 9)
    P_new = (P.reshape(*P.shape[:-2], 9) @ np.swapaxes(kron, -1, -2)).reshape(P.shape)
    q = np.broadcast_to(np.asarray(process_noise, dtype=float), x.shape[:-1])
    P_new[..., 0, 0] += q
    P_new[..., 1, 1] += q
    P_new[..., 2, 2] += q
    return KalmanState(x_new, P_new)


def update(
    state: KalmanState,
    z: NDArray[np.floating],
    measurement_noise: float | NDArray[np.floating],
    mask: NDArray[np.bool_] | None = None,
) -> KalmanState:
    """Equations 9-11 for measurements ``z`` (..., n) of the values (any batch shape, as
    in :func:`predict`); ``mask`` picks the DOFs that were measured (the others keep
    their prediction)."""
    P = state.P
    r = np.broadcast_to(np.asarray(measurement_noise, dtype=float), state.x.shape[:-1])
    s = P[..., 0, 0] + r  # H P Hᵀ + R
    K = P[..., :, 0] / s[..., None]  # (..., n, 3)
    innov = np.asarray(z, dtype=float) - state.x[..., 0]
    if mask is not None:
        K = K * mask[..., None]
    x = state.x + K * innov[..., None]
    P = P - K[..., :, None] * P[..., 0:1, :]  # (I - K H) P
    return KalmanState(x, P)
