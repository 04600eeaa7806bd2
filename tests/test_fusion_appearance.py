"""Appearance helpers: normalisation, the cosine matrix and the running mean."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from cometh.fusion.appearance import blend, cosine_matrix, normalise


def _cos_direct(a: list[float], b: list[float]) -> float:
    """The textbook formula, one pair at a time, in plain Python."""
    dot = sum(x * y for x, y in zip(a, b, strict=True))
    na = math.sqrt(sum(x * x for x in a))
    nb = math.sqrt(sum(y * y for y in b))
    return dot / (na * nb)


def test_cosine_matrix_matches_the_per_pair_formula() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 7)) * rng.uniform(0.1, 50, size=(4, 1))
    b = rng.normal(size=(5, 7)) * rng.uniform(0.1, 50, size=(5, 1))
    c = cosine_matrix(a, b)
    assert c.shape == (4, 5)
    for i in range(4):
        for j in range(5):
            assert c[i, j] == pytest.approx(_cos_direct(a[i].tolist(), b[j].tolist()), abs=1e-12)


def test_absent_rows_give_nan_similarities_and_the_rest_is_kept() -> None:
    a = np.array([[1.0, 0.0, 0.0], [np.nan] * 3, [0.0, 0.0, 0.0], [1.0, np.inf, 0.0]])
    b = np.array([[2.0, 2.0, 0.0], [np.nan, 1.0, 1.0], [0.0, 0.0, -3.0]])
    c = cosine_matrix(a, b)
    assert c[0, 0] == pytest.approx(1 / math.sqrt(2))
    assert c[0, 2] == pytest.approx(0.0)
    assert np.isnan(c[0, 1])  # a partly NaN row is absent as a whole
    assert np.isnan(c[1:]).all()  # NaN, zero and infinite rows


def test_cosine_matrix_shapes_and_errors() -> None:
    assert cosine_matrix(np.zeros((0, 4)), np.ones((3, 4))).shape == (0, 3)
    assert cosine_matrix(np.ones((2, 4)), np.zeros((0, 4))).shape == (2, 0)
    empty_dim = cosine_matrix(np.zeros((2, 0)), np.zeros((3, 0)))
    assert empty_dim.shape == (2, 3) and np.isnan(empty_dim).all()
    with pytest.raises(ValueError, match="dimensions differ: 3 and 4"):
        cosine_matrix(np.ones((2, 3)), np.ones((2, 4)))
    with pytest.raises(ValueError, match="expected"):
        cosine_matrix(np.ones(3), np.ones((2, 3)))


def test_normalise_gives_unit_rows_and_survives_huge_values() -> None:
    x = np.array([[3.0, 4.0], [1e300, 1e300], [1e-300, 0.0], [0.0, 0.0]])
    n = normalise(x)
    np.testing.assert_allclose(n[0], [0.6, 0.8])
    np.testing.assert_allclose(n[1], [math.sqrt(0.5)] * 2)
    np.testing.assert_allclose(n[2], [1.0, 0.0])
    assert np.isnan(n[3]).all()
    np.testing.assert_allclose(normalise([0.0, -2.0]), [0.0, -1.0])
    assert x[0, 0] == 3.0  # the input is not modified


def test_blend_is_a_normalised_exponential_mean() -> None:
    m = np.array([1.0, 0.0, 0.0])
    d = np.array([0.0, 5.0, 0.0])
    out = blend(m, d, 0.25)
    expected = np.array([0.75, 0.25, 0.0]) / math.hypot(0.75, 0.25)
    np.testing.assert_allclose(out, expected)
    assert np.linalg.norm(out) == pytest.approx(1.0)
    np.testing.assert_allclose(blend(m, d, 0.0), m)
    np.testing.assert_allclose(blend(m, d, 1.0), [0.0, 1.0, 0.0])
    # repeated blending of one appearance converges to it
    cur = m
    for _ in range(60):
        cur = blend(cur, d, 0.2)
    assert float(cur @ normalise(d)) > 0.9999


def test_blend_with_absent_descriptors() -> None:
    d = np.array([0.0, 3.0])
    np.testing.assert_allclose(blend(np.full(2, np.nan), d, 0.1), [0.0, 1.0])  # first one
    np.testing.assert_allclose(blend([2.0, 0.0], [np.nan, 1.0], 0.9), [1.0, 0.0])  # kept
    assert np.isnan(blend(np.full(2, np.nan), np.zeros(2), 0.5)).all()
    np.testing.assert_allclose(blend([1.0, 0.0], [-1.0, 0.0], 0.5), [-1.0, 0.0])  # cancelling
    with pytest.raises(ValueError, match=r"weight must lie in \[0, 1\]"):
        blend(d, d, 1.5)
    with pytest.raises(ValueError, match="two"):
        blend(np.ones(3), np.ones(2), 0.5)


_rows = hnp.arrays(
    np.float64,
    st.tuples(st.integers(1, 5), st.just(6)),
    elements=st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False),
)


@settings(max_examples=80, deadline=None)
@given(_rows, _rows)
def test_cosines_lie_in_minus_one_one_and_are_symmetric(a: np.ndarray, b: np.ndarray) -> None:
    ab, ba = cosine_matrix(a, b), cosine_matrix(b, a)
    finite = ~np.isnan(ab)
    assert ((ab[finite] >= -1.0) & (ab[finite] <= 1.0)).all()
    np.testing.assert_allclose(ab, ba.T, atol=1e-12)  # NaN in the same places
    # NaN exactly where a row is all zero
    zero_a, zero_b = np.all(a == 0, axis=1), np.all(b == 0, axis=1)
    np.testing.assert_array_equal(~finite, zero_a[:, None] | zero_b[None, :])
    self_c = cosine_matrix(a, a)
    diag = np.diag(self_c)[~zero_a]
    np.testing.assert_allclose(diag, 1.0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(_rows, st.floats(0.0, 1.0))
def test_blend_stays_unit_and_between_its_inputs(rows: np.ndarray, w: float) -> None:
    if len(rows) < 2 or not rows[0].any() or not rows[1].any():
        return
    out = blend(rows[0], rows[1], w)
    assert np.linalg.norm(out) == pytest.approx(1.0)
    m, d = normalise(rows[0]), normalise(rows[1])
    # the result lies in the plane of m and d, on the arc between them (for w < 1/2 nearer m)
    c_md = float(m @ d)
    if c_md > -0.999:
        assert float(out @ m) >= c_md - 1e-9 and float(out @ d) >= c_md - 1e-9
