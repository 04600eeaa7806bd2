"""Association of one device's detections to tracked bodies (paper 3.2), and grouping of
the detections no body claimed into new people.

The paper's cost between a body b and a detection j is the **second smallest** keypoint
distance between the detection and the body's predicted pose (the smallest may be a
lucky outlier; paper eq. 1): ``W[b, j] = κ₂({‖X_j[k] − FK(B_b)[k]‖ : k observed in X_j})``.
Among the pairs the gate lets through, the aggregator ranks by a **quantile** of those
distances, by default the 35th percentile (``FusionConfig.association_cost`` and
``association_quantile``): κ₂ rests on two keypoints, and when two people are in contact
a neighbour's hand or shoulder is often the second-nearest keypoint, so detections were
given to the wrong body (constructed passes at 0.3–0.4 m, 3 cameras: 76 id changes in
24 runs with κ₂, none with the median or the 35th percentile). The median lost a little
detection on crowded simulator scenes (a partly occluded view's farther half), the 35th
percentile did not; either tolerates outlier keypoints (up to half, or two thirds).
The aggregator gates the quantile too, optionally more tightly for a body close to
another (:func:`close_gates`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from cometh.errors import ConfigError
from cometh.fusion.kernels import hungarian

__all__ = [
    "ASSOCIATION_STATISTICS",
    "Association",
    "Groups",
    "assign",
    "association_cost",
    "close_gates",
    "group_detections",
    "group_detections_swapped",
    "kappa2",
]

_BIG = 1e9
ASSOCIATION_STATISTICS = ("quantile", "kappa2")
"""The per-pair statistics of keypoint distances :func:`association_cost` offers."""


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
    detections_m: NDArray[np.floating],
    predicted_m: NDArray[np.floating],
    statistic: str = "kappa2",
    quantile: float = 0.35,
) -> NDArray[np.float64]:
    """Cost matrix (B, D) between predicted poses (B, K, 3) and detections (D, K, 3):
    per pair, ``statistic`` of the keypoint distances, ``"kappa2"`` (the paper's κ₂) or
    ``"quantile"`` (their ``quantile``-quantile, linear interpolation between order
    statistics).

    Missing keypoints (NaN) of a detection are ignored; a detection with no finite
    keypoint costs inf.

    Raises:
        ConfigError: an unknown statistic.
    """
    if statistic not in ASSOCIATION_STATISTICS:
        raise ConfigError(f"unknown association statistic {statistic!r}; valid: "
                          f"{', '.join(ASSOCIATION_STATISTICS)}")  # fmt: skip
    det = np.asarray(detections_m, dtype=float)
    pred = np.asarray(predicted_m, dtype=float)
    if det.shape[0] == 0 or pred.shape[0] == 0:
        return np.zeros((pred.shape[0], det.shape[0]))
    dist = np.linalg.norm(pred[:, None, :, :] - det[None, :, :, :], axis=-1)  # (B, D, K)
    if statistic == "kappa2":
        return kappa2(dist, axis=-1)
    d = np.where(np.isfinite(dist), dist, np.nan)
    none: NDArray[np.bool_] = np.asarray(~np.isfinite(d).any(axis=-1))
    with np.errstate(all="ignore"):
        q = np.nanquantile(np.where(none[..., None], 0.0, d), quantile, axis=-1)
    return np.where(none, np.inf, q)


def close_gates(
    centres_xy_m: NDArray[np.floating], gate_m: float, ratio: float, floor_m: float
) -> NDArray[np.float64]:
    """(B,) per-body gates that tighten near other bodies: for body b with horizontal
    centre ``c_b`` (B, 2; m, NaN: unknown) and nearest other body at ``d_b = min_{a≠b}
    ‖c_a − c_b‖``, ``g_b = clip(ratio · d_b, floor_m, gate_m)`` (``gate_m`` alone when
    ``ratio`` is 0, or for a body with no known neighbour).

    A detection of b lies nearer b than the half-way point to its neighbour, up to noise;
    one farther than ``ratio · d_b`` (ratio a little over ½) more likely belongs to the
    neighbour or to someone hidden behind them, and taking it would pull b onto them.
    """
    c = np.asarray(centres_xy_m, dtype=float)
    n = c.shape[0]
    out = np.full(n, float(gate_m))
    if ratio <= 0 or n < 2:
        return out
    d = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=-1)
    d[np.arange(n), np.arange(n)] = np.inf
    nearest = np.min(np.where(np.isfinite(d), d, np.inf), axis=1)
    tight = np.clip(ratio * nearest, floor_m, gate_m)
    return np.where(np.isfinite(nearest), tight, out)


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


@dataclass(frozen=True)
class Groups:
    """Detections grouped into people: ``members`` (indices, ascending per group), and the
    detections that joined their group left/right swapped (``swapped``)."""

    members: list[list[int]]
    swapped: frozenset[int] = frozenset()


def group_detections(
    skeletons_m: list[NDArray[np.floating]], devices: list[str], gate: float
) -> list[list[int]]:
    """The groups of :func:`group_detections_swapped` without swaps."""
    return group_detections_swapped(skeletons_m, devices, gate).members


def group_detections_swapped(
    skeletons_m: list[NDArray[np.floating]],
    devices: list[str],
    gate: float,
    swap: NDArray[np.intp] | None = None,
) -> Groups:
    """Group leftover detections of several devices into people.

    Device by device (in order of first appearance), the device's detections are
    assigned to the groups so far by the Hungarian method on :func:`association_cost`
    against each group's mean skeleton, pairs above ``gate`` forbidden (:func:`assign`);
    a detection left over starts a group. A group thus holds at most one detection per
    device, and one device's detections of two people close together compete for the
    groups jointly instead of the first taking the nearest (a greedy pass in input order
    put a second person's detection in the first person's group, and the first
    person's own detection of that device started a duplicate).

    With ``swap``, the index permutation of the whole-skeleton left/right swap, a
    detection costs the smaller of its direct and its swapped cost (as in association:
    estimators swap people seen from behind), and joins a group swapped when that is
    cheaper (listed in ``swapped``; the group's mean takes it swapped).

    Args:
        skeletons_m: detections, each (K, 3) in one common layout.
        devices: the device of each detection.
        gate: the largest cost of a detection joining a group.
        swap: (K,) the swap permutation, or ``None``.
    """
    groups: list[list[int]] = []
    oriented: dict[int, NDArray[np.float64]] = {}  # each detection as its group has it
    means: list[NDArray[np.float64]] = []
    swapped: set[int] = set()
    by_device: dict[str, list[int]] = {}
    for i, dev in enumerate(devices):
        by_device.setdefault(dev, []).append(i)
    for members in by_device.values():
        dets = np.stack([np.asarray(skeletons_m[i], dtype=float) for i in members])
        joined: dict[int, int] = {}  # group -> detection
        flip = np.zeros((0, 0), dtype=bool)
        if groups:
            cost = association_cost(dets, np.stack(means))  # (G, D)
            if swap is not None:
                mirrored = association_cost(dets[:, swap], np.stack(means))
                flip = mirrored < cost
                cost = np.minimum(cost, mirrored)
            joined = dict(assign(cost, gate).pairs)
        for g, j in joined.items():
            i = members[j]
            turn = bool(flip.size and flip[g, j])
            oriented[i] = dets[j][swap] if turn and swap is not None else dets[j]
            if turn:
                swapped.add(i)
            groups[g].append(i)
            with np.errstate(invalid="ignore"):
                means[g] = _nanmean0(np.stack([oriented[m] for m in groups[g]]))
        for j, i in enumerate(members):
            if j not in joined.values():
                groups.append([i])
                oriented[i] = dets[j]
                means.append(dets[j].copy())
    return Groups([sorted(g) for g in groups], frozenset(swapped))


def _nanmean0(stack: NDArray[np.float64]) -> NDArray[np.float64]:
    """Mean over axis 0 ignoring NaN, NaN where every entry is NaN (no warning)."""
    ok = np.isfinite(stack)
    n = ok.sum(axis=0)
    s = np.where(ok, stack, 0.0).sum(axis=0)
    return np.where(n > 0, s / np.maximum(n, 1), np.nan)
