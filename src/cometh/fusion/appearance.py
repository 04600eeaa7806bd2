"""Appearance descriptors: normalisation, cosine similarity and a running mean.

A detection may carry an appearance ``descriptor`` (docs/formats.md): a colour histogram
or a re-identification embedding of D numbers. Only its direction matters, so every
descriptor is L2-normalised, ``d̂ = d / ‖d‖₂``, and two are compared by their cosine
``cos(a, b) = â · b̂`` in [-1, 1] (1: same appearance; for histograms, which have no
negative entries, in [0, 1]). A descriptor that cannot be normalised (a zero vector, a
non-finite entry) is *absent*: a row of NaN, and every similarity with it is NaN, so
that callers can tell "no appearance" from "different appearance".

A track keeps the running mean of its descriptors with :func:`blend`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["blend", "cosine_matrix", "normalise"]

FloatArray = NDArray[np.float64]


def normalise(x: ArrayLike) -> FloatArray:
    """Rows scaled to unit L2 norm: ``x / ‖x‖₂`` along the last axis.

    Args:
        x: (..., D) descriptors.

    Returns:
        (..., D) float array; a row with a non-finite entry or zero norm (or any row when
        D = 0) is NaN.
    """
    a = np.array(x, dtype=float)  # a copy
    if a.ndim == 0:
        raise ValueError("descriptors must have at least one axis (..., D)")
    ok = np.isfinite(a).all(axis=-1)
    a = np.where(ok[..., None], a, 0.0)
    if a.shape[-1] == 0:
        return np.full(a.shape, np.nan)
    big = np.abs(a).max(axis=-1, keepdims=True)  # scaled first: no overflow of ‖x‖²
    ok &= big[..., 0] > 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        s = a / big
        out = s / np.linalg.norm(s, axis=-1, keepdims=True)
    out[~ok] = np.nan
    return out


def cosine_matrix(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Cosine similarity of every row of ``a`` with every row of ``b``.

    ``C[i, j] = â_i · b̂_j`` with rows L2-normalised first (:func:`normalise`), so the
    inputs may have any scale; clipped to [-1, 1] against rounding.

    Args:
        a: (B, D) descriptors, e.g. of tracks.
        b: (M, D) descriptors, e.g. of detections.

    Returns:
        (B, M) cosines; NaN where either row is absent (NaN, zero or non-finite).

    Raises:
        ValueError: ``a`` or ``b`` not 2-D, or of different D.
    """
    na, nb = normalise(a), normalise(b)
    if na.ndim != 2 or nb.ndim != 2:
        raise ValueError(f"expected (B, D) and (M, D) arrays, got shapes {na.shape}, {nb.shape}")
    if na.shape[1] != nb.shape[1]:
        raise ValueError(f"descriptor dimensions differ: {na.shape[1]} and {nb.shape[1]}")
    if na.shape[1] == 0:
        return np.full((na.shape[0], nb.shape[0]), np.nan)
    c = na @ nb.T  # NaN rows propagate to NaN entries
    return np.clip(c, -1.0, 1.0, out=c)


def blend(mean: ArrayLike, new: ArrayLike, weight: float) -> FloatArray:
    """One step of a normalised exponential running mean of descriptors.

    With ``m`` the current mean (unit length), ``d̂`` the new descriptor normalised and
    ``α = weight``::

        m' = ((1 − α) m + α d̂) / ‖(1 − α) m + α d̂‖₂

    an exponential moving average re-projected onto the unit sphere after every step:
    the direction of a new appearance takes over after about 1/α observations. Cases:

    - ``mean`` absent (NaN, a track without appearance yet): ``m' = d̂``;
    - ``new`` absent: ``m' = m`` (no information; the mean is not weakened);
    - both absent: NaN;
    - ``(1 − α) m + α d̂ = 0`` (opposite vectors, α = 1/2): ``m' = d̂``, the latest.

    Args:
        mean: (D,) current mean (any scale; it is normalised).
        new: (D,) new descriptor (any scale).
        weight: α in [0, 1]; 0 keeps the mean, 1 replaces it.

    Returns:
        (D,) unit vector, or NaN when both are absent.

    Raises:
        ValueError: ``weight`` outside [0, 1], or shapes that are not the same (D,).
    """
    if not 0.0 <= weight <= 1.0:
        raise ValueError(f"weight must lie in [0, 1], got {weight!r}")
    m, d = normalise(mean), normalise(new)
    if m.ndim != 1 or m.shape != d.shape:
        raise ValueError(f"expected two (D,) vectors, got shapes {m.shape}, {d.shape}")
    if np.isnan(d).any():
        return m
    if np.isnan(m).any():
        return d
    out = normalise((1.0 - weight) * m + weight * d)
    return d if np.isnan(out).any() else out
