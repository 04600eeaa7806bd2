"""The depth-below-the-skin estimate (cometh.fusion.surface): its statistics against an
independent joint least-squares solution, recovery of a person's scale from noisy views,
and what one viewpoint, outliers and a zero prior spread teach it (nothing)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cometh.fusion.kernels.surface import surface_shift, surface_sums
from cometh.fusion.surface import (
    SurfaceDepth,
    SurfaceStatistics,
    surface_statistics,
    surface_vectors,
)

ZERO = np.zeros(8, dtype=np.intp)  # the owner of every detection: one person
UP = np.array([0.0, 0.0, 1.0])


def ones(p: np.ndarray) -> np.ndarray:
    """Equal weights for the detections ``p`` (D, N, 3)."""
    return np.ones(p.shape[:2])


def one(stats: SurfaceStatistics) -> tuple[np.ndarray, np.ndarray]:
    """The numerator and denominator of the only person."""
    assert stats.numerator_m2.shape[0] == 1
    return stats.numerator_m2[0], stats.denominator_m2[0]


def cameras(d: int, rng: np.random.Generator) -> np.ndarray:
    """(d, 3) camera centres around the origin, 2-3 m high."""
    a = rng.uniform(0, 2 * np.pi, d)
    r = rng.uniform(2.5, 4.5, d)
    return np.stack([r * np.cos(a), r * np.sin(a), rng.uniform(2.0, 3.0, d)], axis=1)


def views(
    x: np.ndarray, centres: np.ndarray, radius: np.ndarray, s_true: np.ndarray,
    noise_m: float, rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Corrected keypoints (D, N, 3) of joints ``x`` (N, 3) read ``s_true r`` (N,) in
    front of them by each camera, and their ``g`` (scale 1 correction applied)."""
    ray = x[None] - centres[:, None]
    unit = ray / np.linalg.norm(ray, axis=-1, keepdims=True)
    raw = x[None] - (s_true * radius)[None, :, None] * unit
    raw = raw + rng.normal(0, noise_m, raw.shape)
    g = surface_vectors(raw, centres, np.ones(len(centres)), radius)
    return raw + g, g


def still_person(
    seed: int, n: int, d: int, s_true: float, noise_m: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """``views`` of n joints near the origin by d cameras, depth radius 5 cm."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.5, 0.5, (n, 3)) + UP
    return views(x, cameras(d, rng), np.full(n, 0.05), np.full(n, s_true), noise_m, rng)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 5), st.integers(1, 6))
def test_statistics_are_the_joint_least_squares_solution(seed: int, d: int, ticks: int) -> None:
    """Σ numerator / Σ denominator is the s of min over (x_1..x_T, s) of
    Σ_t Σ_d w_td ‖o_td + s g_td − x_t‖², solved here as one stacked linear system."""
    rng = np.random.default_rng(seed)
    radius = np.array([0.06])
    num = den = 0.0
    rows, rhs = [], []
    for t in range(ticks):
        centres = cameras(d, rng)
        x = rng.uniform(-1, 1, (1, 3)) + UP
        p, g = views(x, centres, radius, np.array([1.7]), 0.03, rng)
        w = rng.uniform(0.2, 2.0, (d, 1))
        stats = surface_statistics(p, g, w, np.ones((1, 1)), ZERO[:d], reach_m=10.0)
        num += stats.numerator_m2[0, 0]
        den += stats.denominator_m2[0, 0]
        raw = p[:, 0] - g[:, 0]
        for k in range(d):  # x_t - s g = o  (3 rows per detection)
            a = np.zeros((3, 3 * ticks + 1))
            a[:, 3 * t : 3 * t + 3] = np.eye(3)
            a[:, -1] = -g[k, 0]
            rows.append(np.sqrt(w[k, 0]) * a)  # weighted least squares
            rhs.append(np.sqrt(w[k, 0]) * raw[k])
    sol = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    assert num / den == pytest.approx(sol[-1], rel=1e-8, abs=1e-9)


def test_a_person_scale_is_recovered_from_noisy_views() -> None:
    rng = np.random.default_rng(3)
    n = 12
    radius = rng.uniform(0.03, 0.08, n)
    s_true = np.full(n, 1.6)
    s_true[:3] = 1.1  # three keypoints less deep than the rest
    est = SurfaceDepth(n, prior_sd=0.5, keypoint_sd=0.5, noise_m=0.03)
    for _ in range(600):
        x = rng.uniform(-0.5, 0.5, (n, 3)) + UP
        p, g = views(x, cameras(4, rng), radius, s_true, 0.03, rng)
        est.add(*one(surface_statistics(p, g, ones(p), np.ones((1, n)), ZERO[:4], reach_m=0.25)))
    assert est.scale == pytest.approx(1.6 * 9 / 12 + 1.1 * 3 / 12, abs=0.1)
    np.testing.assert_allclose(est.scales[3:], 1.6, atol=0.15)
    np.testing.assert_allclose(est.scales[:3], 1.1, atol=0.2)


def test_several_people_at_once_are_each_on_their_own() -> None:
    """One batched call over three people (rows grouped by person) gives each person's
    own statistics, whatever the others' detections and applied scales."""
    rng = np.random.default_rng(8)
    radius = rng.uniform(0.03, 0.08, 6)
    parts, owners, applied, alone = [], [], [], []
    for b, d in enumerate((3, 1, 4)):
        x = rng.uniform(-0.5, 0.5, (6, 3)) + UP + [b, 0.0, 0.0]
        p, g = views(x, cameras(d, rng), radius, np.full(6, 1.5), 0.02, rng)
        p[rng.random(p.shape[:2]) < 0.2] = np.nan
        a = rng.uniform(0.8, 1.5, 6)
        p = p + (a - 1.0)[None, :, None] * g
        parts.append((p, g))
        owners.append(np.full(d, b, dtype=np.intp))
        applied.append(a)
        alone.append(one(surface_statistics(p, g, ones(p), a[None], ZERO[:d], reach_m=0.25)))
    both = surface_statistics(
        np.concatenate([p for p, _ in parts]), np.concatenate([g for _, g in parts]),
        np.ones((sum(p.shape[0] for p, _ in parts), 6)),
        np.array(applied), np.concatenate(owners), reach_m=0.25,
    )  # fmt: skip
    for b, (num, den) in enumerate(alone):
        np.testing.assert_allclose(both.numerator_m2[b], num, atol=1e-15)
        np.testing.assert_allclose(both.denominator_m2[b], den, atol=1e-15)
    assert not both.denominator_m2[1].any()  # one camera: nothing


def test_statistics_account_for_the_scale_already_applied() -> None:
    p, g = still_person(4, 5, 3, 1.4)
    once = one(surface_statistics(p, g, ones(p), np.ones((1, 5)), ZERO[:3], reach_m=1.0))
    moved = one(
        surface_statistics(p + 0.3 * g, g, ones(p), np.full((1, 5), 1.3), ZERO[:3], reach_m=1.0)
    )
    np.testing.assert_allclose(once[0] / once[1], 1.4, atol=1e-9)
    np.testing.assert_allclose(moved[0], once[0], atol=1e-12)


def test_one_viewpoint_teaches_nothing() -> None:
    rng = np.random.default_rng(5)
    radius = np.full(6, 0.05)
    centre = cameras(1, rng)
    x = rng.uniform(-0.5, 0.5, (6, 3)) + UP
    p, g = views(x, np.repeat(centre, 3, axis=0), radius, np.full(6, 2.0), 0.0, rng)
    stats = one(surface_statistics(p, g, ones(p), np.ones((1, 6)), ZERO[:3], reach_m=1.0))
    np.testing.assert_allclose(stats[1], 0.0, atol=1e-20)
    single = one(
        surface_statistics(p[:1], g[:1], ones(p[:1]), np.ones((1, 6)), ZERO[:1], reach_m=1.0)
    )
    assert not single[1].any() and not single[0].any()
    est = SurfaceDepth(6)
    est.add(*single)
    assert est.scale == 1.0
    np.testing.assert_array_equal(est.scales, 1.0)


def test_a_keypoint_with_a_far_detection_gives_no_sample() -> None:
    p, g = still_person(6, 4, 3, 1.5, noise_m=0.01)
    p[1, 2] += [0.6, 0.0, 0.0]  # keypoint 2 of one detection on the wall behind
    p[0, 3] = np.nan  # keypoint 3 seen by two cameras only: still a sample
    num, den = one(surface_statistics(p, g, ones(p), np.ones((1, 4)), ZERO[:3], reach_m=0.25))
    assert den[2] == 0 and num[2] == 0
    assert (den[[0, 1, 3]] > 0).all()


def test_zero_prior_spread_turns_learning_off_and_growing_keeps_evidence() -> None:
    p, g = still_person(7, 3, 4, 2.0)
    stats = one(surface_statistics(p, g, ones(p), np.ones((1, 3)), ZERO[:4], reach_m=1.0))
    off = SurfaceDepth(3, prior_sd=0.0)
    off.add(*stats)
    assert off.scale == 1.0 and (off.scales == 1.0).all()
    on = SurfaceDepth(3, prior_sd=0.5, keypoint_sd=0.0)
    on.add(*stats)
    assert 1.0 < on.scale <= 2.0 and np.allclose(on.scales, on.scale)
    big = on.grown(5)
    assert big.scale == on.scale
    np.testing.assert_array_equal(big.scales[:3], on.scales)
    np.testing.assert_array_equal(big.denominator_m2[3:], 0.0)
    twin = on.copy()
    twin.add(*stats)
    assert twin.scale != on.scale  # independent evidence


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.lists(st.integers(1, 4), min_size=1, max_size=4))
def test_the_compiled_kernels_compute_what_the_numpy_functions_do(
    seed: int, sizes: list[int]
) -> None:
    rng = np.random.default_rng(seed)
    n, r = 7, sum(sizes)
    kp = rng.uniform(-1, 1, (r, n, 3)) + UP
    kp[rng.random((r, n)) < 0.15] = np.nan
    centres = cameras(r, rng)
    centres[rng.random(r) < 0.1] = np.nan  # a device the rig does not place
    scale = np.where(rng.random(r) < 0.2, 0.0, rng.uniform(0.5, 1.5, r))
    radius = np.where(rng.random(n) < 0.2, 0.0, rng.uniform(0.02, 0.08, n))
    owner = np.repeat(np.arange(len(sizes)), sizes)
    applied = rng.uniform(0.5, 2.0, (len(sizes), n))
    vectors, shifted = np.empty_like(kp), np.empty_like(kp)
    surface_shift(kp, centres, scale, radius, applied, owner, vectors, shifted)
    want = surface_vectors(kp, centres, scale, radius)
    np.testing.assert_allclose(vectors, want, atol=1e-15)
    np.testing.assert_allclose(shifted, kp + (applied[owner] - 1.0)[..., None] * want,
                               atol=1e-15)  # fmt: skip
    reach = float(rng.uniform(0.3, 2.0))
    num, den = np.empty_like(applied), np.empty_like(applied)
    w = np.where(rng.random((r, n)) < 0.1, 0.0, rng.uniform(0.1, 3.0, (r, n)))
    surface_sums(shifted, vectors, w, applied, owner, reach, num, den)
    ref = surface_statistics(shifted, vectors, w, applied, owner, reach)
    np.testing.assert_allclose(num, ref.numerator_m2, atol=1e-12)
    np.testing.assert_allclose(den, ref.denominator_m2, atol=1e-12)
