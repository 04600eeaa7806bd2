"""Compiled kernels of :mod:`cometh.fusion.surface`: a tick's correction vectors and the
shift of each body's detections by its learnt scale, and the statistics of the bodies'
depth below the skin. They compute what :func:`~cometh.fusion.surface.surface_vectors`
and :func:`~cometh.fusion.surface.surface_statistics` compute (the tests hold them
equal), without numpy's per-call overhead on a tick's few dozen detections."""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["surface_shift", "surface_sums"]


@numba.njit(cache=True)
def surface_shift(
    keypoints_m: NDArray[np.float64],  # (R, N, 3) detections, corrected at scale 1
    centres_m: NDArray[np.float64],  # (R, 3) camera centres (NaN: unknown)
    device_scale: NDArray[np.float64],  # (R,) surface_correction scales (0: none)
    radius_m: NDArray[np.float64],  # (N,) table depths below the skin
    applied: NDArray[np.float64],  # (B, N) each body's scale
    owner: NDArray[np.int64],  # (R,) the body of each detection
    vectors_m: NDArray[np.float64],  # out (R, N, 3): g, 0 where missing
    shifted_m: NDArray[np.float64],  # out (R, N, 3): p + (applied - 1) g
) -> None:
    """``g = a r (p − c) / ‖p − c‖`` and ``p + (s_bk − 1) g`` for every detection."""
    n_r, n_k = keypoints_m.shape[0], keypoints_m.shape[1]
    for r in range(n_r):
        b = owner[r]
        for k in range(n_k):
            x0, x1, x2 = keypoints_m[r, k, 0], keypoints_m[r, k, 1], keypoints_m[r, k, 2]
            d0, d1, d2 = x0 - centres_m[r, 0], x1 - centres_m[r, 1], x2 - centres_m[r, 2]
            norm = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            size = device_scale[r] * radius_m[k]
            if np.isfinite(norm) and norm > 0.0 and size != 0.0:
                f = size / norm
                g0, g1, g2 = f * d0, f * d1, f * d2
            else:
                g0 = g1 = g2 = 0.0
            vectors_m[r, k, 0], vectors_m[r, k, 1], vectors_m[r, k, 2] = g0, g1, g2
            m = applied[b, k] - 1.0
            shifted_m[r, k, 0] = x0 + m * g0
            shifted_m[r, k, 1] = x1 + m * g1
            shifted_m[r, k, 2] = x2 + m * g2


@numba.njit(cache=True)
def surface_sums(
    keypoints_m: NDArray[np.float64],  # (R, N, 3) corrected detections (NaN: not seen)
    vectors_m: NDArray[np.float64],  # (R, N, 3) their g (0: no correction)
    weights: NDArray[np.float64],  # (R, N) relative weights (>= 0)
    applied: NDArray[np.float64],  # (B, N) the scale of g in keypoints_m
    owner: NDArray[np.int64],  # (R,) body 0..B-1 of each detection
    reach_m: float,
    numerator_m2: NDArray[np.float64],  # out (B, N)
    denominator_m2: NDArray[np.float64],  # out (B, N)
) -> None:
    """Per body and keypoint ``−Σ w (o − ō)·(g − ḡ)`` and ``Σ w ‖g − ḡ‖²`` over its
    detections (weighted means), 0 with fewer than two or one farther than ``reach_m``
    from the mean."""
    n_r, n_k = keypoints_m.shape[0], keypoints_m.shape[1]
    n_b = numerator_m2.shape[0]
    count = np.zeros((n_b, n_k))
    total = np.zeros((n_b, n_k))
    mean_o = np.zeros((n_b, n_k, 3))
    mean_g = np.zeros((n_b, n_k, 3))
    raw = np.empty((n_r, n_k, 3))
    ok = np.zeros((n_r, n_k), dtype=np.bool_)
    for r in range(n_r):
        b = owner[r]
        for k in range(n_k):
            if (
                vectors_m[r, k, 0] == 0.0
                and vectors_m[r, k, 1] == 0.0
                and vectors_m[r, k, 2] == 0.0
            ):
                continue
            finite = True
            for c in range(3):
                v = keypoints_m[r, k, c] - applied[b, k] * vectors_m[r, k, c]
                raw[r, k, c] = v
                if not np.isfinite(v):
                    finite = False
            w = weights[r, k]
            if finite and w > 0.0:
                ok[r, k] = True
                count[b, k] += 1.0
                total[b, k] += w
                for c in range(3):
                    mean_o[b, k, c] += w * raw[r, k, c]
                    mean_g[b, k, c] += w * vectors_m[r, k, c]
    for b in range(n_b):
        for k in range(n_k):
            if total[b, k] > 0.0:
                for c in range(3):
                    mean_o[b, k, c] /= total[b, k]
                    mean_g[b, k, c] /= total[b, k]
    far = np.zeros((n_b, n_k), dtype=np.bool_)
    num = np.zeros((n_b, n_k))
    den = np.zeros((n_b, n_k))
    for r in range(n_r):
        b = owner[r]
        for k in range(n_k):
            if not ok[r, k]:
                continue
            spread = 0.0
            w = weights[r, k]
            for c in range(3):
                do = raw[r, k, c] - mean_o[b, k, c]
                dg = vectors_m[r, k, c] - mean_g[b, k, c]
                spread += do * do
                num[b, k] -= w * do * dg
                den[b, k] += w * dg * dg
            if spread > reach_m * reach_m:
                far[b, k] = True
    for b in range(n_b):
        for k in range(n_k):
            use = count[b, k] >= 2.0 and not far[b, k]
            numerator_m2[b, k] = num[b, k] if use else 0.0
            denominator_m2[b, k] = den[b, k] if use else 0.0
