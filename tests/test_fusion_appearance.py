"""Appearance helpers: normalisation, the cosine matrix and the running mean."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from cometh.fusion.appearance import blend, cosine_matrix, normalise
from cometh.fusion.config import FusionConfig
from cometh.fusion.preprocess import Observations, preprocess_messages
from cometh.io import Detection, Message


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


# -- pre-processing: Observations.descriptors


def _msg(device: str, descs: list[object], *, sparse: tuple[int, ...] = ()) -> Message:
    """A body12 message with one detection per entry of ``descs``; detections listed in
    ``sparse`` have too few keypoints to be kept."""
    rng = np.random.default_rng(len(descs) + len(device))
    dets = []
    for j, d in enumerate(descs):
        kp = rng.uniform(-1.0, 1.0, (12, 3)) + np.array([0.0, 0.0, 1.0])
        if j in sparse:
            kp[2:] = np.nan
        dets.append(Detection(kp, None, None if d is None else d))  # type: ignore[arg-type]
    return Message(device, 0.0, "body12", dets)


def _pre(msgs: list[Message], descriptor_dim: int | None = None) -> Observations:
    cfg = FusionConfig(min_keypoints=3)
    return preprocess_messages(
        msgs, [None] * len(msgs), cfg, [np.arange(12)] * len(msgs), 12,
        descriptor_dim=descriptor_dim,
    )  # fmt: skip


def test_messages_without_descriptors_give_an_m_by_0_array() -> None:
    obs = _pre([_msg("a", [None, None]), _msg("b", [None])])
    assert obs.descriptors.shape == (3, 0) and obs.descriptor_dim == 0
    assert obs.descriptor_rejects == 0
    assert Observations.empty(12).descriptors.shape == (0, 0)
    # the positional constructor of existing callers still works
    legacy = Observations(np.zeros((2, 12, 3)), np.zeros((2, 12)), ("a", "b"))
    assert legacy.descriptors.shape == (2, 0)
    with pytest.raises(ValueError, match=r"descriptors must be \(2, D\)"):
        Observations(np.zeros((2, 12, 3)), np.zeros((2, 12)), ("a", "b"), 0, np.zeros((3, 4)))


def test_descriptors_are_stacked_normalised_with_nan_rows_for_the_rest() -> None:
    a = np.array([3.0, 0.0, 4.0, 0.0])
    b = np.array([1.0, 1.0, 1.0, 1.0])
    obs = _pre([_msg("a", [None, a]), _msg("b", [b, np.zeros(4), np.ones(3)])])
    assert obs.descriptors.shape == (5, 4)
    assert np.isnan(obs.descriptors[0]).all()
    np.testing.assert_allclose(obs.descriptors[1], a / 5.0)
    np.testing.assert_allclose(obs.descriptors[2], b / 2.0)
    assert np.isnan(obs.descriptors[3]).all()  # zero: cannot be normalised
    assert np.isnan(obs.descriptors[4]).all()  # width 3 != the first seen, 4
    assert obs.descriptor_rejects == 2
    ok = ~np.isnan(obs.descriptors).any(axis=1)
    np.testing.assert_allclose(np.linalg.norm(obs.descriptors[ok], axis=1), 1.0)


def test_dropped_detections_take_their_descriptor_rows_with_them() -> None:
    d0, d1, d2 = np.eye(3)
    obs = _pre([_msg("a", [d0, np.ones(5), d2], sparse=(1,)), _msg("b", [d1])])
    assert obs.dropped == 1 and obs.devices == ("a", "a", "b")
    # the dropped width-5 descriptor neither sets D nor counts as a reject
    np.testing.assert_allclose(obs.descriptors, [d0, d2, d1])
    assert obs.descriptor_rejects == 0


def test_a_tick_that_drops_detections_without_descriptors_has_one_row_per_kept() -> None:
    obs = _pre([_msg("a", [None, None, None], sparse=(0, 2)), _msg("b", [None])])
    assert obs.dropped == 2 and obs.devices == ("a", "b")
    assert obs.descriptors.shape == (2, 0)
    fixed = _pre([_msg("a", [None, None], sparse=(1,))], descriptor_dim=4)
    assert fixed.descriptors.shape == (1, 4) and np.isnan(fixed.descriptors).all()


def test_a_fixed_descriptor_dim_rejects_other_widths() -> None:
    obs = _pre([_msg("a", [np.ones(3), np.ones(8), None])], descriptor_dim=8)
    assert obs.descriptors.shape == (3, 8) and obs.descriptor_rejects == 1
    assert np.isnan(obs.descriptors[0]).all() and np.isnan(obs.descriptors[2]).all()
    np.testing.assert_allclose(obs.descriptors[1], np.full(8, 8**-0.5))
    assert _pre([_msg("a", [None])], descriptor_dim=8).descriptors.shape == (1, 8)
    assert _pre([], descriptor_dim=8).descriptors.shape == (0, 8)
    off = _pre([_msg("a", [np.ones(3)])], descriptor_dim=0)
    assert off.descriptors.shape == (1, 0) and off.descriptor_rejects == 1


def test_unusable_in_memory_descriptors_are_rejected_not_raised() -> None:
    bad: list[object] = [np.array([1.0, np.nan]), np.ones((2, 2)), np.zeros(0), "ab", [1.0, 2.0]]
    obs = _pre([_msg("a", bad)])
    assert obs.descriptors.shape == (5, 2)
    np.testing.assert_allclose(obs.descriptors[4], np.array([1.0, 2.0]) / 5**0.5)  # a list is fine
    assert np.isnan(obs.descriptors[:4]).all() and obs.descriptor_rejects == 4


def test_concatenate_keeps_rows_in_order_and_aligns_widths() -> None:
    p1 = _pre([_msg("a", [None])])  # D = 0
    p2 = _pre([_msg("b", [np.ones(4), None])])  # D = 4
    p3 = _pre([_msg("c", [np.ones(2)])])  # D = 2: another width
    both = Observations.concatenate([p1, Observations.empty(12), p2, p3], 12)
    assert both.devices == ("a", "b", "b", "c")
    assert both.descriptors.shape == (4, 4)
    np.testing.assert_allclose(both.descriptors[1], np.full(4, 0.5))
    assert np.isnan(both.descriptors[[0, 2, 3]]).all()
    assert both.descriptor_rejects == 1
    none = Observations.concatenate([p1, p1], 12)
    assert none.descriptors.shape == (2, 0)
    assert Observations.concatenate([], 12).descriptors.shape == (0, 0)
