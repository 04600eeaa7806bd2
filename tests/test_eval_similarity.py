"""Skeleton similarity S = max(0, 1 − MPJPE / zero_distance) over common keypoints."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cometh.errors import CometError, EvaluationError
from cometh.eval import keypoint_distances, mpjpe_matrix, similarity_matrix


def test_hand_values_with_missing_keypoints() -> None:
    g = np.zeros((1, 4, 3))
    p = np.zeros((2, 4, 3))
    p[0, :, 0] = [0.1, 0.2, 0.3, 10.0]  # keypoint 3 is far but missing in the truth
    g[0, 3] = np.nan
    p[1, 0] = [0.0, 0.0, 0.4]
    p[1, 1:] = np.nan  # only keypoint 0 in common
    d = keypoint_distances(g, p)
    assert d.shape == (1, 2, 4)
    np.testing.assert_allclose(d[0, 0, :3], [0.1, 0.2, 0.3])
    assert np.isnan(d[0, 0, 3]) and np.isnan(d[0, 1, 1:]).all()
    np.testing.assert_allclose(mpjpe_matrix(d), [[0.2, 0.4]])
    np.testing.assert_allclose(similarity_matrix(g, p), [[0.8, 0.6]])
    np.testing.assert_allclose(similarity_matrix(g, p, zero_distance=0.5), [[0.6, 0.2]])
    # Clipped at 0 once the mean error exceeds the zero distance.
    np.testing.assert_allclose(similarity_matrix(g, p, zero_distance=0.3), [[1 / 3, 0.0]])


def test_no_common_keypoint_gives_zero_similarity_and_nan_mpjpe() -> None:
    g = np.zeros((1, 3, 3))
    g[0, 1:] = np.nan
    p = np.zeros((1, 3, 3))
    p[0, 0] = np.nan
    assert np.isnan(mpjpe_matrix(keypoint_distances(g, p))[0, 0])
    assert similarity_matrix(g, p)[0, 0] == 0.0


def test_empty_sides() -> None:
    assert similarity_matrix(np.zeros((0, 12, 3)), np.zeros((3, 12, 3))).shape == (0, 3)
    assert similarity_matrix(np.zeros((2, 12, 3)), np.zeros((0, 12, 3))).shape == (2, 0)


@pytest.mark.parametrize("z", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_zero_distance_is_a_comet_error(z: float) -> None:
    with pytest.raises(EvaluationError, match="zero distance"):
        similarity_matrix(np.zeros((1, 2, 3)), np.zeros((1, 2, 3)), zero_distance=z)


def test_shape_mismatch_is_a_comet_error() -> None:
    with pytest.raises(CometError, match="keypoints"):
        similarity_matrix(np.zeros((1, 12, 3)), np.zeros((1, 17, 3)))
    with pytest.raises(CometError, match="shape"):
        similarity_matrix(np.zeros((12, 3)), np.zeros((1, 12, 3)))


coords = st.one_of(st.floats(-3, 3, allow_nan=False), st.just(float("nan")))


@settings(max_examples=80, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(0, 3), st.just(5), st.just(3)), elements=coords),
    arrays(np.float64, st.tuples(st.integers(0, 3), st.just(5), st.just(3)), elements=coords),
    st.floats(0.1, 3.0),
)
def test_matches_a_brute_force_loop(g: np.ndarray, p: np.ndarray, z: float) -> None:
    sim = similarity_matrix(g, p, z)
    assert sim.shape == (g.shape[0], p.shape[0])
    for i in range(g.shape[0]):
        for j in range(p.shape[0]):
            both = ~np.isnan(g[i]).any(axis=1) & ~np.isnan(p[j]).any(axis=1)
            if not both.any():
                assert sim[i, j] == 0.0
                continue
            mpjpe = np.mean([np.linalg.norm(g[i, k] - p[j, k]) for k in np.flatnonzero(both)])
            assert sim[i, j] == pytest.approx(max(0.0, 1.0 - mpjpe / z), abs=1e-12)
    assert np.all((sim >= 0) & (sim <= 1))
    np.testing.assert_allclose(similarity_matrix(p, g, z), sim.T, atol=1e-12)
