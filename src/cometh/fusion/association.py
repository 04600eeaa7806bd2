"""Association of one device's detections to tracked bodies (paper 3.2), and grouping of
the detections no body claimed into new people.

The cost between a body b and a detection j is the **second smallest** keypoint distance
between the detection and the body's predicted pose (the smallest may be a lucky
outlier; paper eq. 1): ``W[b, j] = κ₂({‖X_j[k] − FK(B_b)[k]‖ : k observed in X_j})``.
Pairs costing more than the gate are never assigned; the Hungarian algorithm (compiled,
:func:`cometh.fusion.kernels.hungarian`) picks the cheapest assignment of the rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from cometh.fusion.kernels import hungarian

__all__ = ["Association", "assign", "association_cost", "group_detections", "kappa2"]

_BIG = 1e9


@dataclass(frozen=True)
class Association:
    """Result of :func:`assign`.

    Attributes:
        pairs: (body index, detection index) of every assignment.
        unassigned_bodies: body indices left without a detection.
        unassigned_detections: detection indices left without a body.
    """

    pairs: list[tuple[int, int]] = field(default_factory=list)
    unassigned_bodies: list[int] = field(default_factory=list)
    unassigned_detections: list[int] = field(default_factory=list)


def kappa2(distances: NDArray[np.floating], axis: int = -1) -> NDArray[np.float64]:
    """Second smallest finite value along ``axis`` (the smallest if only one; inf if none)."""
    d = np.where(np.isfinite(distances), distances, np.inf)
    n = d.shape[axis]
    if n == 0:
        return np.full(np.delete(d.shape, axis), np.inf)
    if n == 1:
        return np.take(d, 0, axis=axis)
    part = np.partition(d, 1, axis=axis)
    first, second = np.take(part, 0, axis=axis), np.take(part, 1, axis=axis)
    return np.where(np.isfinite(second), second, first)


def association_cost(
    detections_m: NDArray[np.floating], predicted_m: NDArray[np.floating]
) -> NDArray[np.float64]:
    """Cost matrix (B, D) between predicted poses (B, K, 3) and detections (D, K, 3).

    Missing keypoints (NaN) of a detection are ignored; a detection with no finite
    keypoint costs inf.
    """
    det = np.asarray(detections_m, dtype=float)
    pred = np.asarray(predicted_m, dtype=float)
    if det.shape[0] == 0 or pred.shape[0] == 0:
        return np.zeros((pred.shape[0], det.shape[0]))
    dist = np.linalg.norm(pred[:, None, :, :] - det[None, :, :, :], axis=-1)  # (B, D, K)
    return kappa2(dist, axis=-1)


def assign(cost: NDArray[np.floating], gate: float) -> Association:
    """Hungarian assignment on ``cost`` (B, D) with pairs above ``gate`` forbidden."""
    c = np.asarray(cost, dtype=float)
    nb, nd = c.shape
    if nb == 0 or nd == 0:
        return Association([], list(range(nb)), list(range(nd)))
    allowed = c <= gate  # NaN and inf compare False (inf only when gate is inf)
    allowed &= np.isfinite(c)
    masked = np.where(allowed, c, _BIG)
    if nb <= nd:  # the compiled Hungarian (rows <= columns), else on the transpose
        rows, cols = np.arange(nb), hungarian(masked)
    else:
        rows, cols = hungarian(np.ascontiguousarray(masked.T)), np.arange(nd)
    keep = allowed[rows, cols]
    r, k = rows[keep].tolist(), cols[keep].tolist()
    used_b, used_d = set(r), set(k)
    return Association(
        list(zip(r, k, strict=True)),
        [b for b in range(nb) if b not in used_b],
        [d for d in range(nd) if d not in used_d],
    )


def group_detections(
    skeletons_m: list[NDArray[np.floating]], devices: list[str], gate: float
) -> list[list[int]]:
    """Group leftover detections of several devices into people.

    Greedy agglomeration in input order: a detection joins the group whose mean skeleton
    is cheapest (by :func:`association_cost`) if that cost is within ``gate`` and the
    group has no detection of the same device yet; otherwise it starts a group.

    Args:
        skeletons_m: detections, each (K, 3) in one common layout.
        devices: the device of each detection.

    Returns:
        Groups as lists of indices into ``skeletons_m``.
    """
    groups: list[list[int]] = []
    means: list[NDArray[np.float64]] = []
    for i, sk in enumerate(skeletons_m):
        best, best_cost = -1, gate
        for g, members in enumerate(groups):
            if any(devices[m] == devices[i] for m in members):
                continue
            c = float(association_cost(np.asarray(sk)[None], means[g][None])[0, 0])
            if c <= best_cost:
                best, best_cost = g, c
        if best < 0:
            groups.append([i])
            means.append(np.asarray(sk, dtype=float).copy())
        else:
            groups[best].append(i)
            stack = np.stack([np.asarray(skeletons_m[m], dtype=float) for m in groups[best]])
            with np.errstate(invalid="ignore"):
                means[best] = _nanmean0(stack)
    return groups


def _nanmean0(stack: NDArray[np.float64]) -> NDArray[np.float64]:
    """Mean over axis 0 ignoring NaN, NaN where every entry is NaN (no warning)."""
    ok = np.isfinite(stack)
    n = ok.sum(axis=0)
    s = np.where(ok, stack, 0.0).sum(axis=0)
    return np.where(n > 0, s / np.maximum(n, 1), np.nan)
