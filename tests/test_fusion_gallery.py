"""The re-identification gallery: expiry, gates, ambiguity, the shape distance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cometh.errors import CometError, ConfigError, ReidError, UnknownIdError
from cometh.fusion.gallery import (
    REASONS,
    Gallery,
    LostTrack,
    ReidMatch,
    Signature,
    descriptor_similarity,
    shape_distance,
)

# Stature, trunk, hip width, shoulder width, upper arm, forearm, thigh, shank (m).
BASE_M = np.array([1.75, 0.52, 0.30, 0.38, 0.29, 0.26, 0.43, 0.42])
SD_M = np.full(8, 0.01)


def sig(
    lengths: np.ndarray | None = None, sd: np.ndarray | None = None, desc: object = None
) -> Signature:
    return Signature(
        BASE_M.copy() if lengths is None else lengths,
        SD_M.copy() if sd is None else sd,
        None if desc is None else np.asarray(desc, dtype=float),
    )


def lost(
    id: int,
    signature: Signature | None = None,
    xy: tuple[float, float] = (0.0, 0.0),
    lost_s: float = 10.0,
    last_seen_s: float = 9.0,
) -> LostTrack:
    return LostTrack(
        id=id,
        signature=sig() if signature is None else signature,
        position_m=np.array([xy[0], xy[1], 0.95]),
        velocity_mps=np.zeros(3),
        lost_s=lost_s,
        last_seen_s=last_seen_s,
        devices=frozenset({"cam0"}),
    )


HERE = np.array([0.0, 0.0, 0.9])


# --- expiry ---------------------------------------------------------------------------


def test_expiry_at_the_window_edge() -> None:
    g = Gallery(window_s=60.0)
    g.add(lost(1, lost_s=10.0))
    g.add(lost(2, lost_s=20.0))
    assert g.expire(70.0) == []  # lost exactly window_s ago: kept
    assert g.match(sig(), HERE, 70.0).id is None  # two alive, identical: ambiguous
    assert g.expire(float(np.nextafter(70.0, np.inf))) == [1]
    assert [e.id for e in g.entries] == [2] and len(g) == 1
    assert g.expire(80.0) == [] and g.expire(80.5) == [2] and len(g) == 0


def test_match_ignores_entries_past_the_window_even_before_expire() -> None:
    g = Gallery(window_s=30.0, walk_speed_mps=10.0)
    g.add(lost(1, lost_s=10.0))
    assert g.match(sig(), HERE, 40.0) == ReidMatch(1, "match", ((1, 0.0),))
    assert g.match(sig(), HERE, 40.001) == ReidMatch(None, "none")
    assert len(g) == 1  # match changes nothing


# --- reachability ---------------------------------------------------------------------


def test_a_far_entry_is_unreachable_even_with_identical_shape() -> None:
    g = Gallery(walk_speed_mps=1.8, position_slack_m=0.75)
    g.add(lost(1, xy=(10.0, 0.0), lost_s=10.0, last_seen_s=9.0))
    # reach at t: 0.75 + 1.8 (t - 9); 10 m needs t >= 9 + 9.25 / 1.8 = 14.139
    assert g.match(sig(), HERE, 12.0).reason == "unreachable"
    assert g.match(sig(), HERE, 14.1).id is None
    m = g.match(sig(), HERE, 14.2)
    assert (m.id, m.reason) == (1, "match")


def test_reachability_is_horizontal() -> None:
    g = Gallery(position_slack_m=0.5, walk_speed_mps=0.0)
    g.add(lost(1, xy=(0.3, 0.3)))
    crouched = np.array([0.0, 0.0, 0.2])  # 0.42 m horizontally, 0.75 m lower
    assert g.match(sig(), crouched, 11.0).id == 1
    g2 = Gallery(position_slack_m=0.5, walk_speed_mps=0.0)
    g2.add(lost(1, xy=(0.4, 0.4)))  # 0.57 m horizontally
    assert g2.match(sig(), crouched, 11.0).reason == "unreachable"


# --- shape ----------------------------------------------------------------------------


def test_a_10cm_taller_person_is_rejected_when_sigma_is_1cm() -> None:
    g = Gallery()
    g.add(lost(1))
    taller = BASE_M.copy()
    taller[0] += 0.10
    d = shape_distance(sig(taller), sig())
    # one proportion of 8 off by 10 cm, variance 3 cm² (1 + 1 + floor 1): 100/3/8
    assert d == pytest.approx(100.0 / 3.0 / 8.0)
    assert d > g.shape_gate
    assert g.match(sig(taller), HERE, 11.0) == ReidMatch(None, "shape")
    # the same person, measured again with 1 cm noise, passes
    noisy = BASE_M + np.random.default_rng(3).normal(0.0, 0.01, BASE_M.shape)
    assert g.match(sig(noisy), HERE, 11.0).id == 1


def test_a_poorly_measured_signature_never_matches() -> None:
    g = Gallery()
    only_stature = np.full(8, np.nan)
    only_stature[0] = BASE_M[0]
    g.add(lost(1, sig(only_stature)))
    assert shape_distance(sig(), sig(only_stature)) == math.inf
    assert g.match(sig(), HERE, 11.0).reason == "shape"
    assert g.match(sig(only_stature), HERE, 11.0).reason == "shape"


def test_shape_distance_math() -> None:
    a = sig(np.array([1.0, 2.0, np.nan]), np.array([0.02, np.nan, 0.1]))
    b = sig(np.array([1.1, 2.0, 3.0]), np.array([0.0, 0.03, 0.1]))
    # common: 0 and 1; unknown sd counts as 0
    expect = (0.01 / (0.02**2 + 0.05**2) + 0.0) / 2
    assert shape_distance(a, b, floor_m=0.05) == pytest.approx(expect)
    assert shape_distance(a, b, min_common=3) == math.inf
    with pytest.raises(ReidError, match="different proportions"):
        shape_distance(a, sig())
    with pytest.raises(ReidError, match="floor_m"):
        shape_distance(a, b, floor_m=0.0)


length = st.one_of(st.floats(0.05, 2.5), st.just(math.nan))
sd = st.one_of(st.floats(0.0, 0.2), st.just(math.nan))
lengths = st.lists(length, min_size=4, max_size=4).map(np.array)
sds = st.lists(sd, min_size=4, max_size=4).map(np.array)


@settings(max_examples=200, deadline=None)
@given(la=lengths, lb=lengths, sa=sds, sb=sds, floor=st.floats(1e-3, 0.1))
def test_shape_distance_is_symmetric_and_non_negative(
    la: np.ndarray, lb: np.ndarray, sa: np.ndarray, sb: np.ndarray, floor: float
) -> None:
    a, b = Signature(la, sa), Signature(lb, sb)
    d_ab, d_ba = shape_distance(a, b, floor), shape_distance(b, a, floor)
    assert d_ab == d_ba or (math.isinf(d_ab) and math.isinf(d_ba))
    assert d_ab >= 0
    common = int((~np.isnan(la) & ~np.isnan(lb)).sum())
    assert math.isinf(d_ab) == (common < 2)
    if common >= 2:
        assert shape_distance(a, a, floor) == 0.0


# --- ambiguity ------------------------------------------------------------------------


def test_two_near_identical_entries_are_ambiguous() -> None:
    g = Gallery()
    g.add(lost(1, xy=(0.2, 0.0)))
    other = BASE_M.copy()
    other[1] += 0.002
    g.add(lost(2, sig(other), xy=(-0.2, 0.0)))
    m = g.match(sig(), HERE, 11.0)
    assert (m.id, m.reason) == (None, "ambiguous")
    assert [i for i, _ in m.candidates] == [1, 2]  # best first


def test_one_clearly_better_entry_wins() -> None:
    g = Gallery()
    other = BASE_M.copy()
    other[0] += 0.08  # d = 64/3/8 = 2.67: passes the gate, but clearly worse
    g.add(lost(1, sig(other)))
    g.add(lost(2))
    m = g.match(sig(), HERE, 11.0)
    assert (m.id, m.reason) == (2, "match")
    assert [i for i, _ in m.candidates] == [2, 1]
    assert m.candidates[1][1] == pytest.approx(64.0 / 3.0 / 8.0)


def test_the_score_floor_keeps_two_good_scores_ambiguous() -> None:
    g = Gallery(score_floor=1.0)
    a, b = BASE_M.copy(), BASE_M.copy()
    a[0] += 0.01  # d = 1/3/8 = 0.042
    b[0] += 0.03  # d = 9/3/8 = 0.375: 9 times worse, but both are good matches
    g.add(lost(1, sig(a)))
    g.add(lost(2, sig(b)))
    assert g.match(sig(), HERE, 11.0).reason == "ambiguous"
    g0 = Gallery(score_floor=0.0)
    for e in g.entries:
        g0.add(e)
    assert g0.match(sig(), HERE, 11.0).id == 1


# --- descriptors ----------------------------------------------------------------------


def test_descriptor_similarity() -> None:
    a, b = sig(desc=[3.0, 4.0]), sig(desc=[4.0, 3.0])
    assert descriptor_similarity(a, b) == pytest.approx(24.0 / 25.0)
    assert np.linalg.norm(a.descriptor) == pytest.approx(1.0)
    assert math.isnan(descriptor_similarity(a, sig()))
    assert math.isnan(descriptor_similarity(a, sig(desc=[1.0, 0.0, 0.0])))


def test_the_descriptor_gate_rejects_a_different_appearance() -> None:
    g = Gallery(descriptor_gate=0.5)
    g.add(lost(1, sig(desc=[1.0, 0.0, 0.0])))
    assert g.match(sig(desc=[0.0, 1.0, 0.0]), HERE, 11.0).reason == "shape"  # cos 0
    assert g.match(sig(desc=[1.0, 1.0, 0.0]), HERE, 11.0).id == 1  # cos 0.71
    assert g.match(sig(), HERE, 11.0).id == 1  # no descriptor: shape alone


def test_the_descriptor_breaks_a_shape_tie() -> None:
    g = Gallery(descriptor_gate=0.5)
    g.add(lost(1, sig(desc=[1.0, 0.0, 0.0])))
    g.add(lost(2, sig(desc=[0.6, 0.8, 0.0])))  # cos 0.6 with the query, passes the gate
    m = g.match(sig(desc=[1.0, 0.0, 0.0]), HERE, 11.0)
    assert (m.id, m.reason) == (1, "match")
    # score of 2: 0 + shape_gate (1 - 0.6) / (1 - 0.5)
    assert dict(m.candidates)[2] == pytest.approx(4.0 * 0.4 / 0.5)
    m = g.match(sig(desc=[0.6, 0.8, 0.0]), HERE, 11.0)
    assert m.id == 2
    # without a descriptor the query cannot tell them apart
    assert g.match(sig(), HERE, 11.0).reason == "ambiguous"


def test_the_descriptor_scores_only_when_every_candidate_has_one() -> None:
    g = Gallery(descriptor_gate=0.5)
    g.add(lost(1, sig(desc=[1.0, 0.0])))
    g.add(lost(2))  # no descriptor: its score would be 0 and unfairly beat entry 1
    m = g.match(sig(desc=[0.8, 0.6]), HERE, 11.0)
    assert m.reason == "ambiguous"
    assert dict(m.candidates) == {1: 0.0, 2: 0.0}
    assert m.candidates == ((1, 0.0), (2, 0.0))  # ties broken by id


# --- bookkeeping, errors, determinism -------------------------------------------------


def test_take_removes_and_absent_ids_raise() -> None:
    g = Gallery()
    e = lost(7)
    g.add(e)
    with pytest.raises(ReidError, match="already holds id 7"):
        g.add(lost(7))
    assert g.take(7) is e and len(g) == 0
    with pytest.raises(UnknownIdError, match="no id 7") as info:
        g.take(7)
    assert isinstance(info.value, KeyError) and isinstance(info.value, CometError)
    assert g.match(sig(), HERE, 11.0) == ReidMatch(None, "none")


def test_entries_are_read_only() -> None:
    g = Gallery()
    g.add(lost(1))
    assert isinstance(g.entries, tuple)
    with pytest.raises(ValueError):
        g.entries[0].position_m[0] = 5.0
    with pytest.raises(ValueError):
        g.entries[0].signature.lengths_m[0] = 5.0


def test_signatures_copy_their_inputs() -> None:
    x = BASE_M.copy()
    s = Signature(x, SD_M)
    x[0] = 9.0
    assert s.lengths_m[0] == BASE_M[0]


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"window_s": 0.0}, "window_s must be positive"),
        ({"window_s": math.inf}, "window_s must be a finite"),
        ({"walk_speed_mps": -1.0}, "walk_speed_mps"),
        ({"shape_gate": 0.0}, "shape_gate"),
        ({"ambiguity_ratio": 0.5}, "ambiguity_ratio must be at least 1"),
        ({"descriptor_gate": 1.0}, "descriptor_gate"),
        ({"position_slack_m": "1"}, "position_slack_m must be a finite number"),
    ],
)
def test_bad_config_is_a_config_error(kwargs: dict[str, object], needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        Gallery(**kwargs)  # type: ignore[arg-type]


def test_bad_inputs_are_value_errors() -> None:
    with pytest.raises(ReidError, match=r"sd_m must have shape \(8,\)"):
        Signature(BASE_M, np.zeros(3))
    with pytest.raises(ReidError, match="lengths_m must have shape"):
        Signature(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ReidError, match="positive or NaN"):
        Signature(-BASE_M, SD_M)
    with pytest.raises(ReidError, match="sd_m must be non-negative"):
        Signature(BASE_M, -SD_M)
    with pytest.raises(ReidError, match="all zeros"):
        sig(desc=[0.0, 0.0])
    with pytest.raises(ReidError, match="descriptor must be a finite"):
        sig(desc=[1.0, math.nan])
    with pytest.raises(ReidError, match="position_m must be finite"):
        LostTrack(1, sig(), np.array([0.0, math.nan, 0.0]), np.zeros(3), 1.0, 0.0)
    with pytest.raises(ReidError, match=r"velocity_mps must have shape \(3,\)"):
        LostTrack(1, sig(), np.zeros(3), np.zeros(2), 1.0, 0.0)
    with pytest.raises(ReidError, match="after lost_s"):
        LostTrack(1, sig(), np.zeros(3), np.zeros(3), 1.0, 2.0)
    with pytest.raises(ReidError, match="id must be an int"):
        LostTrack(True, sig(), np.zeros(3), np.zeros(3), 1.0, 0.0)
    g = Gallery()
    g.add(lost(1))
    with pytest.raises(ReidError, match="position_m must be finite"):
        g.match(sig(), np.array([math.inf, 0.0, 0.0]), 11.0)
    with pytest.raises(ReidError, match="t_s must be finite"):
        g.match(sig(), HERE, math.nan)
    with pytest.raises(ReidError, match="t_s must be finite"):
        g.expire(math.nan)
    assert issubclass(ReidError, ValueError)


def test_match_is_deterministic_and_pure() -> None:
    rng = np.random.default_rng(11)

    def build(order: list[int]) -> Gallery:
        g = Gallery()
        people = {
            i: BASE_M * (1 + 0.04 * np.random.default_rng(i).standard_normal(8)) for i in range(6)
        }
        for i in order:
            g.add(lost(i, sig(people[i]), xy=(0.1 * i, 0.0)))
        return g

    g1, g2 = build([0, 1, 2, 3, 4, 5]), build([5, 3, 1, 0, 4, 2])
    seen = set()
    for _ in range(50):
        q = sig(BASE_M * (1 + 0.04 * rng.standard_normal(8)))
        p = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), 0.9])
        m1, m2 = g1.match(q, p, 12.0), g2.match(q, p, 12.0)
        assert m1 == m2 and m1 == g1.match(q, p, 12.0)
        assert m1.reason in REASONS
        seen.add(m1.reason)
    assert len(g1) == len(g2) == 6
    assert "shape" in seen  # the random people are mostly told apart from the queries
