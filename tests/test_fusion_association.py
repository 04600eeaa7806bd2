"""Association: the κ₂ cost, gating, and the Hungarian step against brute force."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cometh.fusion.association import (
    assign,
    association_cost,
    close_gates,
    group_detections,
    kappa2,
)


def test_kappa2_is_the_second_smallest() -> None:
    d = np.array([[5.0, 1.0, 3.0, np.nan], [np.nan, np.nan, 2.0, np.nan], [np.nan] * 4])
    np.testing.assert_array_equal(kappa2(d), [3.0, 2.0, np.inf])


def test_cost_ignores_one_outlier_keypoint() -> None:
    pred = np.zeros((1, 12, 3))
    det = np.full((1, 12, 3), 0.02)
    det[0, 3] = [5.0, 5.0, 5.0]  # one wild keypoint
    det[0, 5] = np.nan
    c = association_cost(det, pred)
    # κ₂ over the 11 present distances: all equal except the outlier.
    assert c.shape == (1, 1) and abs(c[0, 0] - np.sqrt(3) * 0.02) < 1e-12


def brute_force(cost: np.ndarray, gate: float) -> float:
    nb, nd = cost.shape
    best = (0, 0.0)  # (pairs, -total) maximise count, then minimise cost
    for k in range(min(nb, nd), 0, -1):
        for bs in itertools.combinations(range(nb), k):
            for ds in itertools.permutations(range(nd), k):
                cs = [cost[b, d] for b, d in zip(bs, ds, strict=True)]
                if all(c <= gate for c in cs):
                    cand = (k, -sum(cs))
                    if cand > best:
                        best = cand
        if best[0] == k:
            break
    return -best[1] if best[0] else 0.0


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 4), st.integers(0, 4), st.integers(0, 2**31 - 1))
def test_assignment_matches_brute_force(nb: int, nd: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    cost = rng.uniform(0, 1, (nb, nd))
    gate = 0.6
    res = assign(cost, gate)
    assert all(cost[b, d] <= gate for b, d in res.pairs)
    assert len({b for b, _ in res.pairs}) == len(res.pairs) == len({d for _, d in res.pairs})
    assert sorted([b for b, _ in res.pairs] + res.unassigned_bodies) == list(range(nb))
    assert sorted([d for _, d in res.pairs] + res.unassigned_detections) == list(range(nd))
    # With every pair within the gate, Hungarian is optimal for a full assignment.
    if (cost <= gate).all():
        assert len(res.pairs) == min(nb, nd)
        total = sum(cost[b, d] for b, d in res.pairs)
        assert abs(total - brute_force(cost, gate)) < 1e-12


def test_gating_forbids_far_pairs() -> None:
    res = assign(np.array([[0.1, 2.0], [3.0, 4.0]]), gate=0.5)
    assert (
        res.pairs == [(0, 0)] and res.unassigned_bodies == [1] and res.unassigned_detections == [1]
    )


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 6), st.integers(0, 10_000), st.floats(0.0, 2.0))
def test_close_gates_against_a_loop(n: int, seed: int, ratio: float) -> None:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-2, 2, size=(n, 2))
    xy[rng.random(n) < 0.2] = np.nan  # unknown centres are nobody's neighbour
    g = close_gates(xy, 0.6, ratio, 0.3)
    for b in range(n):
        others = [np.linalg.norm(xy[a] - xy[b]) for a in range(n) if a != b]
        finite = [d for d in others if np.isfinite(d)]
        want = 0.6
        if ratio > 0 and finite:
            want = min(max(ratio * min(finite), 0.3), 0.6)
        assert g[b] == np.float64(want) or abs(g[b] - want) < 1e-12, (b, g[b], want)


def test_close_gates_tighten_only_near_someone() -> None:
    xy = np.array([[0.0, 0.0], [0.5, 0.0], [3.0, 0.0]])
    g = close_gates(xy, 0.6, 0.7, 0.3)
    assert np.allclose(g, [0.35, 0.35, 0.6])
    assert np.allclose(close_gates(xy, 0.6, 0.0, 0.3), 0.6)  # ratio 0: off
    assert np.allclose(close_gates(xy[:1], 0.6, 0.7, 0.3), 0.6)  # nobody else


def test_group_detections_one_person_seen_by_three_devices() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(12, 3))
    b = a + np.array([3.0, 0.0, 0.0])
    sk = [a + 0.02, b, a - 0.02, b + 0.01, a]
    dev = ["c0", "c0", "c1", "c1", "c2"]
    groups = group_detections(sk, dev, gate=0.3)
    assert sorted(sorted(g) for g in groups) == [[0, 2, 4], [1, 3]]
    # Two detections of the same device are never one person, however close.
    assert len(group_detections([a, a + 0.01], ["c0", "c0"], gate=0.3)) == 2
