"""The unscented Kalman filter (Julier & Uhlmann 1997; Wan & van der Merwe 2000), batched.

Pure functions; a filter state is a :class:`UkfState` of means ``x`` (..., n) and
covariances ``P`` (..., n, n), so one call filters many independent states at once (the
OpenPTrack baseline filters the K keypoints of a body together).

Sigma points (scaled, λ = α²(n + κ) − n)::

    χ₀ = x,   χᵢ = x + [√((n+λ)P)]ᵢ,   χᵢ₊ₙ = x − [√((n+λ)P)]ᵢ      (i = 1..n)
    Wm₀ = λ/(n+λ),   Wc₀ = Wm₀ + 1 − α² + β,   Wmᵢ = Wcᵢ = 1/(2(n+λ))

Predict: ``Y = f(χ)``, ``x̄ = Σ Wm Y``, ``P̄ = Σ Wc (Y−x̄)(Y−x̄)ᵀ + Q``.
Update with z: ``Z = h(χ(x̄, P̄))``, ``ẑ = Σ Wm Z``, ``S = Σ Wc (Z−ẑ)(Z−ẑ)ᵀ + R``,
``C = Σ Wc (χ−x̄)(Z−ẑ)ᵀ``, ``K = C S⁻¹``, ``x = x̄ + K(z − ẑ)``, ``P = P̄ − K S Kᵀ``.
For linear f and h this is exactly the Kalman filter.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "SigmaWeights",
    "UkfState",
    "UkfUpdate",
    "cv_process_noise",
    "cv_transition",
    "sigma_points",
    "sigma_weights",
    "ukf_predict",
    "ukf_update",
]

FloatArray = NDArray[np.float64]
BatchFn = Callable[[FloatArray], FloatArray]
"""A model applied to sigma points: (..., S, n) -> (..., S, m)."""


@dataclass(frozen=True)
class SigmaWeights:
    """Weights of the 2n + 1 scaled sigma points.

    Attributes:
        n: state dimension. scale: n + λ (the factor of P under the square root).
        wm, wc: (2n + 1,) weights of the mean and of the covariance.
    """

    n: int
    scale: float
    wm: FloatArray
    wc: FloatArray


@dataclass(frozen=True)
class UkfState:
    """Means (..., n) and covariances (..., n, n) of a batch of independent filters."""

    x: FloatArray
    P: FloatArray


@dataclass(frozen=True)
class UkfUpdate:
    """Result of :func:`ukf_update`: the corrected state, the innovation ``z − ẑ``
    (..., m) and its covariance ``S`` (..., m, m)."""

    state: UkfState
    innovation: FloatArray
    S: FloatArray


def sigma_weights(
    n: int, alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0
) -> SigmaWeights:
    """Weights of the scaled unscented transform for an n-dimensional state."""
    lam = alpha**2 * (n + kappa) - n
    scale = n + lam
    if scale <= 0:
        raise ValueError(f"n + λ must be positive (n={n}, α={alpha}, κ={kappa})")
    wm = np.full(2 * n + 1, 0.5 / scale)
    wc = wm.copy()
    wm[0] = lam / scale
    wc[0] = lam / scale + 1.0 - alpha**2 + beta
    return SigmaWeights(n, scale, wm, wc)


def sigma_points(state: UkfState, w: SigmaWeights) -> FloatArray:
    """The 2n + 1 sigma points of ``state``: (..., 2n + 1, n)."""
    L = np.linalg.cholesky(w.scale * _sym(state.P))  # (..., n, n), columns are the offsets
    offsets = np.swapaxes(L, -1, -2)  # (..., n, n), row i = column i of L
    x = state.x[..., None, :]
    return np.concatenate([x, x + offsets, x - offsets], axis=-2)


def _sym(P: FloatArray) -> FloatArray:
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def _moments(points: FloatArray, w: SigmaWeights) -> tuple[FloatArray, FloatArray]:
    mean = np.einsum("s,...sn->...n", w.wm, points)
    d = points - mean[..., None, :]
    return mean, np.einsum("s,...sn,...sm->...nm", w.wc, d, d)


def ukf_predict(state: UkfState, f: BatchFn, Q: FloatArray, w: SigmaWeights) -> UkfState:
    """Propagate ``state`` through the process model ``f`` and add process noise ``Q``."""
    y = f(sigma_points(state, w))
    x, P = _moments(y, w)
    return UkfState(x, _sym(P + Q))


def ukf_update(
    state: UkfState, z: FloatArray, h: BatchFn, R: FloatArray, w: SigmaWeights
) -> UkfUpdate:
    """Correct ``state`` with the measurement ``z`` (..., m) of model ``h``, noise ``R``."""
    chi = sigma_points(state, w)
    zs = h(chi)
    z_hat, S = _moments(zs, w)
    S = _sym(S + R)
    C = np.einsum(
        "s,...sn,...sm->...nm", w.wc, chi - state.x[..., None, :], zs - z_hat[..., None, :]
    )
    K = np.swapaxes(np.linalg.solve(S, np.swapaxes(C, -1, -2)), -1, -2)  # C S⁻¹
    nu = np.asarray(z, dtype=float) - z_hat
    x = state.x + np.einsum("...nm,...m->...n", K, nu)
    P = state.P - np.einsum("...nm,...mk,...lk->...nl", K, S, K)
    return UkfUpdate(UkfState(x, _sym(P)), nu, S)


def cv_transition(dt: float | FloatArray, dim: int = 3) -> FloatArray:
    """Constant-velocity transition (..., 2·dim, 2·dim) of a state ``[p, v]``: p += v·dt
    (one matrix per element of ``dt``)."""
    d = np.asarray(dt, dtype=float)[..., None, None]
    F = np.broadcast_to(np.eye(2 * dim), (*d.shape[:-2], 2 * dim, 2 * dim)).copy()
    F[..., :dim, dim:] = d * np.eye(dim)
    return F


def cv_process_noise(dt: float | FloatArray, accel_sd: float, dim: int = 3) -> FloatArray:
    """Process noise (..., 2·dim, 2·dim) of a white-acceleration (sd ``accel_sd``, m/s²)
    constant-velocity model: ``q·[[dt⁴/4, dt³/2], [dt³/2, dt²]] ⊗ I``, q = accel_sd²."""
    d = np.asarray(dt, dtype=float)[..., None, None]
    q, eye = accel_sd**2, np.eye(dim)
    Q = np.zeros((*d.shape[:-2], 2 * dim, 2 * dim))
    Q[..., :dim, :dim] = q * d**4 / 4 * eye
    Q[..., :dim, dim:] = Q[..., dim:, :dim] = q * d**3 / 2 * eye
    Q[..., dim:, dim:] = q * d**2 * eye
    return Q
