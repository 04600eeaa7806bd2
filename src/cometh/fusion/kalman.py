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

__all__ = ["KalmanState", "ca_transition", "initial_state", "predict", "update"]


@dataclass(frozen=True)
class KalmanState:
    """States ``x`` (n, 3) = [value, rate, acceleration] and covariances ``P`` (n, 3, 3)."""

    x: NDArray[np.float64]
    P: NDArray[np.float64]


def ca_transition(dt_s: float) -> NDArray[np.float64]:
    """F(dt) of the constant-acceleration model, (3, 3)."""
    return np.array([[1.0, dt_s, 0.5 * dt_s * dt_s], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0]])


def initial_state(values: NDArray[np.floating], variance: float = 1.0) -> KalmanState:
    """Filters at ``values`` (n,) with zero rate and acceleration, P = variance · I."""
    v = np.asarray(values, dtype=float)
    x = np.zeros((v.size, 3))
    x[:, 0] = v
    P = np.broadcast_to(np.eye(3) * variance, (v.size, 3, 3)).copy()
    return KalmanState(x, P)


def predict(
    state: KalmanState, dt_s: float, process_noise: float | NDArray[np.floating]
) -> KalmanState:
    """Equations 7-8 with Σ = process_noise · I (scalar or per DOF (n,))."""
    F = ca_transition(dt_s)
    x = state.x @ F.T
    P = F @ state.P @ F.T
    q = np.broadcast_to(np.asarray(process_noise, dtype=float), (state.x.shape[0],))
    P = P + q[:, None, None] * np.eye(3)
    return KalmanState(x, P)


def update(
    state: KalmanState,
    z: NDArray[np.floating],
    measurement_noise: float | NDArray[np.floating],
    mask: NDArray[np.bool_] | None = None,
) -> KalmanState:
    """Equations 9-11 for measurements ``z`` (n,) of the values; ``mask`` picks the DOFs
    that were measured (the others keep their prediction)."""
    P = state.P
    r = np.broadcast_to(np.asarray(measurement_noise, dtype=float), (state.x.shape[0],))
    s = P[:, 0, 0] + r  # H P Hᵀ + R
    K = P[:, :, 0] / s[:, None]  # (n, 3)
    innov = np.asarray(z, dtype=float) - state.x[:, 0]
    if mask is not None:
        K = K * mask[:, None]
    x = state.x + K * innov[:, None]
    P = P - K[:, :, None] * P[:, 0:1, :]  # (I - K H) P
    return KalmanState(x, P)
