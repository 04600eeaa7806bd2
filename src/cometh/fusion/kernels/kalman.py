"""The Kalman filter in place: :func:`ca_predict` and :func:`kalman_correct` compute
:func:`cometh.fusion.kalman.predict` and :func:`cometh.fusion.kalman.update`.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["ca_predict", "kalman_correct"]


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
