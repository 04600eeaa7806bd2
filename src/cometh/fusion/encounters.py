"""Delayed identity decisions around close encounters.

When two tracked people come close (pelvis centres within ``encounter_m``), detections
fit both bodies about equally well and the tracker may follow the wrong one. Rather than
trusting each tick's assignment, the aggregator records an :class:`Encounter`: the
members' identity evidence from *before* it (position, velocity, recent bone lengths and
appearance; :class:`Evidence`). Once the members have been apart for a settling time, the
evidence gathered *after* it decides which track carries which id: every permutation of
the members' ids is scored (:func:`identity_costs`, :func:`decide`) and a swap made during
the encounter is undone by exchanging the ids back.

Cost of giving the id of pre-encounter person ``i`` to post-encounter track ``j``
(each term a squared normalised residual, capped at ``cap`` so one wild term cannot win
alone):

- motion: ``‖x_j − (x_i + v_i Δt)‖² / (σ_x² + (σ_v Δt)²) + ‖v_j − v_i‖² / σ_v²`` with Δt
  the time between the two summaries (a walker keeps her heading and speed through a pass);
- shape: ``Σ_p (ℓ_ip − ℓ_jp)² / (s_ip² + s_jp² + floor²)`` over the bones both measured
  (ℓ median length, s its standard error);
- appearance: ``(1 − cos(d_i, d_j)) / σ_d`` when both have a descriptor.

Build (the cost matrix) is kept apart from the decision (a brute-force minimum over the
``k!`` permutations; groups are small, at most :data:`MAX_GROUP` members).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "MAX_GROUP",
    "Decision",
    "Encounter",
    "Evidence",
    "decide",
    "identity_costs",
    "summarise",
]

MAX_GROUP = 5
"""Largest group whose ids are decided jointly (5! = 120 permutations)."""

_MAD_TO_SD = 1.4826


@dataclass(frozen=True)
class Evidence:
    """One body's identity evidence over a time span.

    Attributes:
        t_s: time of the last sample (s).
        xy_m: (2,) horizontal position at ``t_s`` (least-squares line over the span).
        v_mps: (2,) horizontal velocity over the span.
        lengths_m: (P,) median bone lengths (NaN: not measured) and ``lengths_se_m`` (P,)
            their standard errors.
        descriptor: (D,) unit appearance vector, or ``None``.
        samples: position samples used.
    """

    t_s: float
    xy_m: NDArray[np.float64]
    v_mps: NDArray[np.float64]
    lengths_m: NDArray[np.float64]
    lengths_se_m: NDArray[np.float64]
    descriptor: NDArray[np.float64] | None
    samples: int


@dataclass(frozen=True)
class Encounter:
    """Bodies that came close: ``members`` (ids), when it began (``start_s``), the last
    time any two members were close (``close_s``), and each member's evidence from before
    it (``before``: id → :class:`Evidence`)."""

    members: frozenset[int]
    start_s: float
    close_s: float
    before: dict[int, Evidence]


@dataclass(frozen=True)
class Decision:
    """Result of :func:`decide`: ``assignment[i]`` is the track (column) that gets the id
    of row ``i``; ``cost`` of it and ``kept_cost`` of keeping every id; ``swapped``: the
    assignment differs from keeping the ids; ``ambiguous``: a different permutation costs
    within the margin of the best (then the ids are kept)."""

    assignment: tuple[int, ...]
    cost: float
    kept_cost: float
    swapped: bool
    ambiguous: bool


def summarise(
    t_s: NDArray[np.float64],
    xy_m: NDArray[np.float64],
    lengths_m: NDArray[np.float64],
    descriptor: NDArray[np.float64] | None,
    since_s: float = -np.inf,
    until_s: float = np.inf,
    min_samples: int = 3,
) -> Evidence | None:
    """Evidence from the samples with ``since_s < t ≤ until_s``: times (W,), positions
    (W, 2), bone lengths (W, P); ``None`` with fewer than ``min_samples`` positions.

    Position and velocity are the least-squares line ``x(t) = x₀ + v (t − t_last)``.
    """
    sel = (t_s > since_s) & (t_s <= until_s)
    n = int(sel.sum())
    if n < min_samples:
        return None
    t, xy = t_s[sel], xy_m[sel]
    tc = t - t[-1]
    a = np.stack([np.ones(n), tc], axis=1)
    coef, *_ = np.linalg.lstsq(a, xy, rcond=None)
    lengths = lengths_m[sel]
    ok = np.isfinite(lengths)
    count = ok.sum(axis=0)
    med = np.full(lengths.shape[1], np.nan)
    mad = np.full(lengths.shape[1], np.nan)
    cols = np.flatnonzero(count > 0)
    if cols.size:  # nanmedian of the measured columns only (an all-NaN one warns)
        part = lengths[:, cols]
        med[cols] = np.nanmedian(part, axis=0)
        mad[cols] = np.nanmedian(np.abs(part - med[cols]), axis=0)
    # Consecutive ticks are correlated: about one independent sample in three.
    se = _MAD_TO_SD * mad / np.sqrt(np.maximum(count / 3.0, 1.0))
    med = np.where(count >= min_samples, med, np.nan)
    return Evidence(float(t[-1]), coef[0], coef[1], med, se, descriptor, n)


def identity_costs(
    before: list[Evidence],
    after: list[Evidence],
    sigma_xy_m: float = 0.25,
    sigma_v_mps: float = 0.5,
    length_floor_m: float = 0.03,
    sigma_descriptor: float = 0.05,
    cap: float = 50.0,
) -> NDArray[np.float64]:
    """(k, k) cost of giving the id of ``before[i]`` to the track of ``after[j]`` (module
    docstring)."""
    k = len(before)
    out = np.zeros((k, len(after)))
    for i, b in enumerate(before):
        for j, a in enumerate(after):
            dt = max(a.t_s - b.t_s, 0.0)
            pred = b.xy_m + b.v_mps * dt
            var = sigma_xy_m**2 + (sigma_v_mps * dt) ** 2
            motion = float(np.sum((a.xy_m - pred) ** 2) / var)
            motion += float(np.sum((a.v_mps - b.v_mps) ** 2) / sigma_v_mps**2)
            both = np.isfinite(b.lengths_m) & np.isfinite(a.lengths_m)
            shape = 0.0
            if both.any():
                d = b.lengths_m[both] - a.lengths_m[both]
                s2 = b.lengths_se_m[both] ** 2 + a.lengths_se_m[both] ** 2 + length_floor_m**2
                shape = float(np.sum(d * d / s2))
            look = 0.0
            if b.descriptor is not None and a.descriptor is not None:
                look = float(1.0 - np.dot(b.descriptor, a.descriptor)) / sigma_descriptor
            out[i, j] = min(motion, cap) + min(shape, cap) + min(look, cap)
    return out


def decide(costs: NDArray[np.float64], margin: float = 4.0) -> Decision:
    """The permutation of minimum total cost of a square cost matrix (k ≤ MAX_GROUP);
    it replaces keeping the ids only when it is cheaper by more than ``margin`` per id it
    moves (many permutations of a large group: one of them fits noise better by chance)
    and no other permutation comes within ``margin`` of it."""
    c = np.asarray(costs, dtype=float)
    k = c.shape[0]
    if c.shape != (k, k) or k > MAX_GROUP:
        raise ValueError(f"need a square cost matrix of at most {MAX_GROUP} rows, got {c.shape}")
    rows = np.arange(k)
    kept = tuple(range(k))
    kept_cost = float(c[rows, rows].sum())
    scored = sorted((float(c[rows, list(p)].sum()), p) for p in itertools.permutations(range(k)))
    best_cost, best = scored[0]
    runner = next((s for s, p in scored[1:] if p != best), np.inf)
    moved = sum(1 for i, j in enumerate(best) if i != j)
    if best == kept or kept_cost - best_cost <= margin * moved:
        return Decision(kept, kept_cost, kept_cost, False, best != kept)
    if runner - best_cost <= margin:
        return Decision(kept, kept_cost, kept_cost, False, True)
    return Decision(tuple(int(x) for x in best), best_cost, kept_cost, True, False)
