"""Readings of hidden keypoints: the depth of the occluder, moved back to the body's.

An RGB-D device that back-projects 2D keypoints reads the depth of the first surface at
each keypoint's pixel. For a keypoint hidden from the camera — the far hip behind the
trunk, an arm behind the back, a person behind another — that surface is the occluder's,
so the reading sits in front of the joint by the occluder's distance from it (10–30 cm,
and all of it toward the camera); the 2D estimator still places the keypoint well. Left
as it is, one camera pulls the body toward itself, and with several the hidden readings
bias the average.

The fuser knows each body's predicted pose and each camera's centre ``c``. A keypoint
``k`` of body ``b`` is *hidden* from camera ``c`` when the sight line from ``c`` to its
predicted position ``p``, stopped at its depth below the skin ``r_k`` short of ``p``,

    {c + λ (p − c) : 0 ≤ λ ≤ 1 − r_k / ‖p − c‖},

passes through a capsule of a predicted body (a segment between two keypoints with a
radius): any segment of another body, or one of its own body's that does not end at
``k``. The capsules are the model's rigid bones and the two sides of the trunk
(shoulder to hip), with the larger of their ends' depths below the skin as radius
(:data:`cometh.model` ``surface`` table, scaled by the body's stature and learnt depths).

A hidden keypoint's reading ``x`` whose depth ``‖x − c‖`` along its own ray
``u = (x − c)/‖x − c‖`` is more than ``margin`` in front of the predicted one,
``u·(p − c)``, and no more than ``margin`` in front of where the sight line enters the
nearest capsule that hides it, is taken for the occluder's surface: it keeps its ray (the
2D position) and is moved along it to the predicted depth, ``x' = c + u (u·(p − c))``.
Kept as they are:

- a reading at or behind the predicted depth (it can only be the joint itself, or an
  outlier the later tests handle);
- a reading well in front of the occluder (something nearer still, such as the keypoint
  itself come forward of the body: the prediction was wrong, and the reading corrects it);
- every reading of a keypoint the prediction does not hide, so a limb that really moved
  toward the camera is not held back.

For a capsule of radius ρ whose axis passes at distance δ from the sight line, closest
at depth λ along it, the entry depth is taken as ``λ − √(ρ² − δ²)`` (exact for an axis
across the line).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from cometh.fusion.kernels.occlusion import segment_distance_sq, unhide_readings
from cometh.fusion.outliers import BoneSet

__all__ = ["TRUNK_SIDES", "occluder_segments", "reveal_hidden", "segment_distance"]

TRUNK_SIDES = (("left_shoulder", "left_hip"), ("right_shoulder", "right_hip"))
"""Occluding segments besides the rigid bones: the sides of the trunk."""


def occluder_segments(
    names: tuple[str, ...], bones: BoneSet
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The (S,) end indices of the occluding segments among keypoints ``names`` (a name
    ``base@convention`` counts as ``base``, the first of each): ``bones``, then the
    :data:`TRUNK_SIDES` present."""
    first: dict[str, int] = {}
    for i, n in enumerate(names):
        first.setdefault(n.split("@", 1)[0], i)
    a, b = list(map(int, bones.a)), list(map(int, bones.b))
    for u, v in TRUNK_SIDES:
        if u in first and v in first:
            a.append(first[u])
            b.append(first[v])
    return np.array(a, dtype=np.int64), np.array(b, dtype=np.int64)


def segment_distance(
    p0: NDArray[np.floating], p1: NDArray[np.floating], q0: NDArray[np.floating],
    q1: NDArray[np.floating],
) -> float:  # fmt: skip
    """Distance (m) between the segments [p0, p1] and [q0, q1] (each (3,))."""
    pts = [np.ascontiguousarray(x, dtype=float) for x in (p0, p1, q0, q1)]
    return float(np.sqrt(segment_distance_sq(*pts)))


def reveal_hidden(
    keypoints_m: NDArray[np.floating],
    centres_m: NDArray[np.floating],
    reads_depth: NDArray[np.bool_],
    body_of: NDArray[np.integer],
    usable: NDArray[np.bool_],
    predicted_m: NDArray[np.floating],
    occludes: NDArray[np.bool_],
    segments: tuple[NDArray[np.int64], NDArray[np.int64]],
    radius_m: NDArray[np.floating],
    margin_m: float,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The readings with those of hidden keypoints moved to the predicted depth (module
    docstring), and the (R, N) mask of those moved.

    Args:
        keypoints_m: (R, N, 3) detections (NaN: missing); centres_m: (R, 3) their camera
            centres (NaN: unknown: nothing moved); reads_depth: (R,) whether the device
            reads depth at its pixels (the devices with a surface correction).
        body_of: (R,) each detection's body among the T of ``predicted_m``; usable: (R, N)
            whether that body's prediction of the keypoint may be used (a confirmed body
            that saw it recently).
        predicted_m: (T, N, 3) the predicted bodies; occludes: (T,) which of them hide
            others (NaN keypoints end no capsule).
        segments: the (S,) end indices of :func:`occluder_segments`.
        radius_m: (T, N) each keypoint's depth below the skin; a capsule's radius is the
            larger of its ends'.
        margin_m: how far in front of the predicted depth a reading must be.
    """
    a, b = segments
    x = np.ascontiguousarray(keypoints_m, dtype=float)
    out = np.empty_like(x)
    moved = np.empty(x.shape[:2], dtype=bool)
    unhide_readings(
        x, np.ascontiguousarray(centres_m, dtype=float), np.ascontiguousarray(reads_depth),
        np.ascontiguousarray(body_of, dtype=np.int64), np.ascontiguousarray(usable),
        np.ascontiguousarray(predicted_m, dtype=float), np.ascontiguousarray(occludes), a, b,
        np.ascontiguousarray(radius_m, dtype=float), float(margin_m), out, moved,
    )  # fmt: skip
    return out, moved
