"""Compiled kernels of :mod:`cometh.fusion.occlusion`: the distance between two segments,
and the readings of the keypoints the predicted bodies hide from their camera moved back
to the predicted depth (a tick tests a few dozen detections × keypoints against every
body's capsules, too many small steps for numpy)."""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["closest_approach", "segment_distance_sq", "unhide_readings"]


@numba.njit(cache=True)
def segment_distance_sq(
    p0: NDArray[np.float64], p1: NDArray[np.float64], q0: NDArray[np.float64],
    q1: NDArray[np.float64],
) -> float:  # fmt: skip
    """Squared distance (m²) between the segments [p0, p1] and [q0, q1] (each (3,))."""
    return closest_approach(p0, p1, q0, q1)[0]


@numba.njit(cache=True)
def closest_approach(
    p0: NDArray[np.float64], p1: NDArray[np.float64], q0: NDArray[np.float64],
    q1: NDArray[np.float64],
) -> tuple[float, float]:  # fmt: skip
    """Squared distance (m²) between the segments [p0, p1] and [q0, q1] (each (3,)), and
    the parameter s ∈ [0, 1] of the closest point ``p0 + s (p1 − p0)``.

    The closest points ``p0 + s d₁`` and ``q0 + t d₂`` minimise
    ``‖r + s d₁ − t d₂‖²`` (``r = p0 − q0``) over ``s, t ∈ [0, 1]``: the unconstrained
    ``s = (b f − c e) / (a e − b²)`` clamped, then ``t = (b s + f) / e``, and when ``t``
    leaves [0, 1] it is clamped and ``s`` solved again for it (``a = d₁·d₁``,
    ``b = d₁·d₂``, ``c = d₁·r``, ``e = d₂·d₂``, ``f = d₂·r``).
    """
    eps = 1e-12
    d10, d11, d12 = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    d20, d21, d22 = q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]
    r0, r1, r2 = p0[0] - q0[0], p0[1] - q0[1], p0[2] - q0[2]
    a = d10 * d10 + d11 * d11 + d12 * d12
    e = d20 * d20 + d21 * d21 + d22 * d22
    f = d20 * r0 + d21 * r1 + d22 * r2
    if a <= eps and e <= eps:
        s = t = 0.0
    elif a <= eps:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = d10 * r0 + d11 * r1 + d12 * r2
        if e <= eps:
            s, t = min(max(-c / a, 0.0), 1.0), 0.0
        else:
            b = d10 * d20 + d11 * d21 + d12 * d22
            den = a * e - b * b
            s = min(max((b * f - c * e) / den, 0.0), 1.0) if den > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = min(max(-c / a, 0.0), 1.0), 0.0
            elif t > 1.0:
                s, t = min(max((b - c) / a, 0.0), 1.0), 1.0
    x0 = r0 + s * d10 - t * d20
    x1 = r1 + s * d11 - t * d21
    x2 = r2 + s * d12 - t * d22
    return x0 * x0 + x1 * x1 + x2 * x2, s


@numba.njit(cache=True)
def unhide_readings(
    keypoints_m: NDArray[np.float64],  # (R, N, 3) detections (NaN: missing)
    centres_m: NDArray[np.float64],  # (R, 3) camera centres (NaN: unknown)
    reads_depth: NDArray[np.bool_],  # (R,) whether the device reads depth at its pixels
    body_of: NDArray[np.int64],  # (R,) each detection's body, 0..T-1
    usable: NDArray[np.bool_],  # (R, N) whether the body's prediction of k can be used
    predicted_m: NDArray[np.float64],  # (T, N, 3) every occluding body's prediction
    occludes: NDArray[np.bool_],  # (T,) which bodies are occluders
    seg_a: NDArray[np.int64],  # (S,) segment ends (keypoint indices)
    seg_b: NDArray[np.int64],
    radius_m: NDArray[np.float64],  # (T, N) depth of each keypoint below the skin
    margin_m: float,
    out_m: NDArray[np.float64],  # out (R, N, 3): the readings, hidden ones moved
    moved: NDArray[np.bool_],  # out (R, N): which were moved
) -> None:
    """A keypoint is hidden when the sight line from its camera to the predicted keypoint,
    stopped ``radius`` short of it, passes through a capsule of a body (its own body's
    except the segments that end at it); a hidden keypoint's reading that lies more than
    ``margin_m`` in front of the predicted depth along its own ray, and no more than
    ``margin_m`` in front of where the sight line enters the nearest such capsule, is the
    occluder's surface, and is moved along that ray to the predicted depth.

    The entry depth of a capsule of radius ρ whose axis passes at distance δ from the
    sight line, closest at depth λ along it, is taken as ``λ − √(ρ² − δ²)`` (exact for an
    axis across the line). A capsule's radius is the larger of its ends'; a body whose
    bounding sphere the sight line misses is not tested further."""
    n_r, n_k = keypoints_m.shape[0], keypoints_m.shape[1]
    n_t, n_s = predicted_m.shape[0], seg_a.shape[0]
    s0 = np.empty(3)
    s1 = np.empty(3)
    seg_radius = np.empty((n_t, n_s))
    centre = np.zeros((n_t, 3))
    bound = np.full(n_t, -1.0)  # bounding-sphere radius (m); < 0: no occluder
    for o in range(n_t):
        for s in range(n_s):
            seg_radius[o, s] = max(radius_m[o, seg_a[s]], radius_m[o, seg_b[s]])
        if not occludes[o]:
            continue
        count = 0
        for k in range(n_k):
            p = predicted_m[o, k]
            if np.isfinite(p[0]) and np.isfinite(p[1]) and np.isfinite(p[2]):
                centre[o] += p
                count += 1
        if count == 0:
            continue
        centre[o] /= count
        far = 0.0
        for k in range(n_k):
            p = predicted_m[o, k]
            d = np.sqrt((p[0] - centre[o, 0]) ** 2 + (p[1] - centre[o, 1]) ** 2
                        + (p[2] - centre[o, 2]) ** 2)  # fmt: skip
            if d > far:  # NaN compares False
                far = d
        widest = 0.0
        for s in range(n_s):
            if seg_radius[o, s] > widest:
                widest = seg_radius[o, s]
        bound[o] = far + widest
    for r in range(n_r):
        c = centres_m[r]
        b = body_of[r]
        for k in range(n_k):
            x = keypoints_m[r, k]
            out_m[r, k, 0], out_m[r, k, 1], out_m[r, k, 2] = x[0], x[1], x[2]
            moved[r, k] = False
            if not (reads_depth[r] and usable[r, k]):
                continue
            p = predicted_m[b, k]
            v0, v1, v2 = p[0] - c[0], p[1] - c[1], p[2] - c[2]
            w0, w1, w2 = x[0] - c[0], x[1] - c[1], x[2] - c[2]
            span = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
            depth = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
            if not (np.isfinite(span) and np.isfinite(depth)) or depth <= 0.0:
                continue
            ahead = (w0 * v0 + w1 * v1 + w2 * v2) / depth  # predicted depth along the ray
            if not depth < ahead - margin_m:
                continue
            reach = (span - radius_m[b, k]) / span
            if reach <= 0.0:
                continue
            s0[0], s0[1], s0[2] = c[0], c[1], c[2]
            s1[0], s1[1], s1[2] = c[0] + reach * v0, c[1] + reach * v1, c[2] + reach * v2
            length = reach * span
            entry = np.inf  # where the sight line enters the nearest capsule (m from c)
            for o in range(n_t):
                if bound[o] < 0.0:
                    continue
                # the sight line's distance to the body's centre, against its sphere
                e0, e1, e2 = s1[0] - s0[0], s1[1] - s0[1], s1[2] - s0[2]
                f0, f1, f2 = centre[o, 0] - s0[0], centre[o, 1] - s0[1], centre[o, 2] - s0[2]
                lam = min(max((f0 * e0 + f1 * e1 + f2 * e2) / (length * length), 0.0), 1.0)
                g0, g1, g2 = f0 - lam * e0, f1 - lam * e1, f2 - lam * e2
                if g0 * g0 + g1 * g1 + g2 * g2 > bound[o] * bound[o]:
                    continue
                for s in range(n_s):
                    i, j = seg_a[s], seg_b[s]
                    if o == b and (i == k or j == k):
                        continue
                    rho = seg_radius[o, s]
                    d2, at = closest_approach(s0, s1, predicted_m[o, i], predicted_m[o, j])
                    if d2 < rho * rho:  # NaN ends compare False: no capsule
                        entry = min(entry, at * length - np.sqrt(rho * rho - d2))
            if depth >= entry - margin_m:  # never with no capsule (entry = inf)
                f = ahead / depth
                out_m[r, k, 0] = c[0] + f * w0
                out_m[r, k, 1] = c[1] + f * w1
                out_m[r, k, 2] = c[2] + f * w2
                moved[r, k] = True
