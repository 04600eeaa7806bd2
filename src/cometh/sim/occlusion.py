"""What each camera sees of the bodies: a capsule z-buffer queried at pixels.

Capsules (:mod:`cometh.sim.shape`) are projected into the image as thick segments:
a pixel at image distance ``d`` from the projected axis, where the projected radius is
``r_px = f r / z``, is covered when ``d < r_px`` and sees the surface at depth
``z_axis - r sqrt(1 - (d / r_px)^2)`` (a sphere-swept profile; exact for spheres seen
head-on, a close approximation for limbs at a few metres).

:func:`query_surfaces` answers, for many pixels at once, the front-most surface and whose
it is, how far the pixel is from that silhouette's edge, whether another surface of
similar depth also covers it (no depth discontinuity), the next surface behind, and the
nearest silhouette when the pixel is on no body. :func:`keypoint_visibility` uses it to
classify keypoints as visible, partly occluded or hidden (self- or inter-person), and
the noise model uses it to read depth at the estimator's 2D keypoints.

Queries only test the capsules of people whose image bounding box is near the pixel,
so the cost grows with overlaps, not with the square of the number of people.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "HIDDEN",
    "PARTIAL",
    "VISIBLE",
    "ProjectedCapsules",
    "SurfaceQuery",
    "Visibility",
    "keypoint_visibility",
    "project_capsules",
    "query_surfaces",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

VISIBLE, PARTIAL, HIDDEN = 0, 1, 2
"""Keypoint visibility states."""

_NEAR_M = 0.05  # capsule ends nearer than this to the camera plane are not rendered


@dataclass(frozen=True)
class ProjectedCapsules:
    """Capsules of P people in F frames, in one camera's image.

    Attributes:
        a, b: (F, P, C, 2) projected end points (px).
        za, zb: (F, P, C) end depths (m).
        ra, rb: (F, P, C) projected radii at the ends (px).
        radius_m: (P, C) radii (m).
        valid: (F, P, C) rendered capsules (person present, in front of the camera).
        bbox: (F, P, 4) image bounding box ``(u0, v0, u1, v1)`` of each person's
            capsules (empty when none is valid).
        packed: (F, P, C, 10) float32 working copy for queries: a (u, v), b - a,
            1 / |b - a|^2, ra, rb - ra, za, zb - za, radius (radius NaN when invalid).
    """

    a: FloatArray
    b: FloatArray
    za: FloatArray
    zb: FloatArray
    ra: FloatArray
    rb: FloatArray
    radius_m: FloatArray
    valid: BoolArray
    bbox: FloatArray
    packed: NDArray[np.float32]


def project_capsules(
    uv: FloatArray,
    depth: FloatArray,
    present: BoolArray,
    ends: IntArray,
    radius_m: FloatArray,
    focal_px: float,
) -> ProjectedCapsules:
    """Project every person's capsules.

    Args:
        uv: (F, P, L, 2) landmark pixels; depth: (F, P, L) landmark depths (m).
        present: (F, P) whether each person is in the scene.
        ends: (P, C, 2) landmark indices of the capsule ends; radius_m: (P, C).
        focal_px: focal length used for the projected radii.
    """
    P = present.shape[1]
    pidx = np.arange(P)[:, None]
    a = uv[:, pidx, ends[:, :, 0]]
    b = uv[:, pidx, ends[:, :, 1]]
    za = depth[:, pidx, ends[:, :, 0]]
    zb = depth[:, pidx, ends[:, :, 1]]
    valid = (
        present[:, :, None]
        & (radius_m[None] > 0)
        & (za > _NEAR_M)
        & (zb > _NEAR_M)
        & np.isfinite(a).all(-1)
        & np.isfinite(b).all(-1)
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        ra = np.where(valid, focal_px * radius_m[None] / za, 0.0)
        rb = np.where(valid, focal_px * radius_m[None] / zb, 0.0)
    lo = np.minimum(a - ra[..., None], b - rb[..., None])
    hi = np.maximum(a + ra[..., None], b + rb[..., None])
    lo = np.where(valid[..., None], lo, np.inf).min(axis=2)
    hi = np.where(valid[..., None], hi, -np.inf).max(axis=2)
    bbox = np.concatenate([lo, hi], axis=-1)
    ab = b - a
    L2 = np.einsum("...j,...j->...", ab, ab)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(L2 > 1e-12, 1.0 / L2, 0.0)
    rad = np.where(valid, radius_m[None], np.nan)
    packed = np.stack(
        [a[..., 0], a[..., 1], ab[..., 0], ab[..., 1], inv, ra, rb - ra, za, zb - za, rad], axis=-1
    ).astype(np.float32)
    return ProjectedCapsules(a, b, za, zb, ra, rb, radius_m, valid, bbox, packed)


@dataclass(frozen=True)
class SurfaceQuery:
    """What the camera sees at Q pixels in each of F frames (all arrays (F, Q)).

    Attributes:
        z_front: depth of the front-most body surface (inf: no body there).
        front_person: whose surface it is (-1: none).
        front_edge_px: distance inside the front capsule's silhouette edge (NaN: none).
        same_depth_cover: another capsule covers the pixel within ``jump_m`` of
            ``z_front`` (so no depth discontinuity at that edge).
        z_behind: the next surface more than ``jump_m`` behind ``z_front`` (inf: none).
        out_gap_px: for uncovered pixels, the distance to the nearest silhouette (inf).
        out_z: depth of that silhouette's rim (NaN: none); out_person: its owner (-1).
        occluder_gap_px: distance to the nearest silhouette of a capsule whose nearest
            surface is in front of the query's threshold depth (inf: none, or no
            threshold given); <= 0 when such a capsule covers the pixel.
    """

    z_front: FloatArray
    front_person: IntArray
    front_edge_px: FloatArray
    same_depth_cover: BoolArray
    z_behind: FloatArray
    out_gap_px: FloatArray
    out_z: FloatArray
    out_person: IntArray
    occluder_gap_px: FloatArray


def _group_argmin(
    groups: IntArray, values: FloatArray, n_groups: int
) -> tuple[FloatArray, IntArray]:
    """Per group the minimum of ``values`` and the index of the row holding it (-1).

    ``groups`` must be sorted (non-decreasing), as :func:`numpy.nonzero` yields them.
    """
    best = np.full(n_groups, np.inf)
    arg = np.full(n_groups, -1, dtype=np.intp)
    if groups.size == 0:
        return best, arg
    starts = np.flatnonzero(np.r_[True, groups[1:] != groups[:-1]])
    seg_min = np.minimum.reduceat(values, starts)
    seg = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, groups.size]))
    hit = np.flatnonzero(values == seg_min[seg])
    first = hit[np.r_[True, seg[hit][1:] != seg[hit][:-1]]]
    ok = np.isfinite(values[first])
    best[groups[first][ok]] = values[first][ok]
    arg[groups[first][ok]] = first[ok]
    return best, arg


def query_surfaces(
    caps: ProjectedCapsules,
    points: FloatArray,
    threshold_z: FloatArray | None = None,
    *,
    jump_m: float = 0.15,
    reach_px: float = 60.0,
    details: bool = True,
) -> SurfaceQuery:
    """Query the capsule z-buffer at ``points`` (F, Q, 2) pixels (NaN points: nothing).

    Args:
        caps: projected capsules of the same F frames.
        points: query pixels.
        threshold_z: (F, Q) depths for :attr:`SurfaceQuery.occluder_gap_px`, or ``None``.
        jump_m: smallest depth step counted as a discontinuity.
        reach_px: how far beyond a person's bounding box silhouettes are searched
            (bounds ``out_gap_px`` and ``occluder_gap_px``).
        details: compute the edge, discontinuity and nearest-silhouette fields (else
            they are left at their "none" values).
    """
    F, Q = points.shape[:2]
    n_groups = F * Q
    bb = caps.bbox
    u, v = points[..., 0][:, :, None], points[..., 1][:, :, None]
    near = (
        (u >= bb[:, None, :, 0] - reach_px)
        & (u <= bb[:, None, :, 2] + reach_px)
        & (v >= bb[:, None, :, 1] - reach_px)
        & (v <= bb[:, None, :, 3] + reach_px)
    )
    f, q, p = np.nonzero(near)
    g = f * Q + q  # query group of each pair (sorted)
    k = caps.packed[f, p]  # (n, C, 10)
    X = points[f, q].astype(np.float32)
    xu, xv = X[:, 0:1] - k[..., 0], X[:, 1:2] - k[..., 1]
    t = np.clip((xu * k[..., 2] + xv * k[..., 3]) * k[..., 4], 0.0, 1.0)
    du, dv = xu - t * k[..., 2], xv - t * k[..., 3]
    d = np.sqrt(du * du + dv * dv)
    rt = k[..., 5] + t * k[..., 6]
    zt = k[..., 7] + t * k[..., 8]
    R = k[..., 9]
    with np.errstate(invalid="ignore", divide="ignore"):
        covered = d < rt  # False where invalid (NaN radius -> NaN rt)
        ratio = np.where(covered, d / rt, 1.0)
        zs = np.where(covered, zt - R * np.sqrt(1.0 - ratio * ratio), np.inf)
        gap = np.where(np.isfinite(R), d - rt, np.inf)
    rows = np.arange(len(f))
    c_best = np.argmin(zs, axis=1)
    z_front, arg = _group_argmin(g, zs[rows, c_best].astype(np.float64), n_groups)
    hit = arg >= 0
    front_person = np.full(n_groups, -1, dtype=np.intp)
    front_person[hit] = p[arg[hit]]
    front_edge = np.full(n_groups, np.nan)
    same_cover = np.zeros(n_groups, dtype=bool)
    z_behind = np.full(n_groups, np.inf)
    out_gap = np.full(n_groups, np.inf)
    out_z = np.full(n_groups, np.nan)
    out_person = np.full(n_groups, -1, dtype=np.intp)
    if details:
        fr = arg[hit]
        front_edge[hit] = (rt - d)[fr, c_best[fr]]
        zf = z_front[g][:, None]
        is_front = np.zeros_like(covered)
        is_front[fr, c_best[fr]] = True
        same = covered & ~is_front & (zs <= zf + jump_m)
        np.logical_or.at(same_cover, g, same.any(axis=1))
        behind_vals = np.where(zs > zf + jump_m, zs, np.inf).min(axis=1)
        z_behind, _ = _group_argmin(g, behind_vals.astype(np.float64), n_groups)
        c_gap = np.argmin(gap, axis=1)
        out_gap, arg_o = _group_argmin(g, gap[rows, c_gap].astype(np.float64), n_groups)
        ok = (arg_o >= 0) & ~hit
        out_z[ok] = zt[arg_o[ok], c_gap[arg_o[ok]]]
        out_person[ok] = p[arg_o[ok]]
        out_gap[hit] = np.inf
    occ_gap = np.full(n_groups, np.inf)
    if threshold_z is not None:
        thr = threshold_z.reshape(-1)[g][:, None]
        with np.errstate(invalid="ignore"):
            occ_pair = np.where(zt - R < thr, gap, np.inf).min(axis=1)
        occ_gap, _ = _group_argmin(g, occ_pair.astype(np.float64), n_groups)
    shape = (F, Q)
    return SurfaceQuery(
        z_front.reshape(shape),
        front_person.reshape(shape),
        front_edge.reshape(shape),
        same_cover.reshape(shape),
        z_behind.reshape(shape),
        out_gap.reshape(shape),
        out_z.reshape(shape),
        out_person.reshape(shape),
        occ_gap.reshape(shape),
    )


@dataclass(frozen=True)
class Visibility:
    """Visibility of every keypoint of every person (arrays (F, P, K)).

    Attributes:
        state: :data:`VISIBLE`, :data:`PARTIAL` (an occluder's silhouette is within the
            keypoint's own projected radius) or :data:`HIDDEN` (a surface lies more than
            ``margin`` in front of the keypoint's own limb surface).
        occluder: index of the person hiding the keypoint (itself for self-occlusion),
            or -1.
    """

    state: NDArray[np.int8]
    occluder: IntArray


def keypoint_visibility(
    caps: ProjectedCapsules,
    uv: FloatArray,
    depth: FloatArray,
    own_radius_m: FloatArray,
    margin_m: float,
    focal_px: float,
) -> Visibility:
    """Classify keypoints (true pixels ``uv`` (F, P, K, 2), ``depth`` (F, P, K)).

    Args:
        own_radius_m: (P, K) radius of each keypoint's own limb surface.
        margin_m: how far in front of that surface an occluder must be.
    """
    F, P, K = depth.shape
    thr = depth - own_radius_m[None] - margin_m
    with np.errstate(divide="ignore", invalid="ignore"):
        own_px = focal_px * own_radius_m[None] / depth
    finite = own_px[np.isfinite(own_px) & (depth > 0)]
    reach = float(min(100.0, finite.max())) + 1.0 if finite.size else 1.0
    res = query_surfaces(
        caps, uv.reshape(F, P * K, 2), thr.reshape(F, P * K), reach_px=reach, details=False
    )
    zf = res.z_front.reshape(F, P, K)
    hidden = np.isfinite(zf) & (zf < thr)
    partial = ~hidden & (res.occluder_gap_px.reshape(F, P, K) < own_px)
    state = np.where(hidden, HIDDEN, np.where(partial, PARTIAL, VISIBLE)).astype(np.int8)
    occluder = np.where(hidden, res.front_person.reshape(F, P, K), -1)
    return Visibility(state, occluder)
