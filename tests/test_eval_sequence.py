"""Frame pairing by timestamp and building the scored sequence from frames."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cometh.errors import CometError, EvaluationError, LayoutError
from cometh.eval import ScoredSequence, build_sequence, evaluate, pair_frames
from cometh.io.tracks import Body, Frame
from cometh.layouts import convert


def test_pairs_nearest_within_tolerance_one_to_one() -> None:
    truth = np.array([0.0, 1 / 30, 2 / 30, 3 / 30, 4 / 30])
    out = np.array([0.004, 1 / 30 - 0.0099, 2 / 30 + 0.02, 3 / 30 + 0.01, 4 / 30 + 0.003])
    pr = pair_frames(truth, out, 0.01)
    assert list(pr.output_index) == [0, 1, -1, 3, 4]
    assert (pr.num_paired, pr.num_truth_unpaired, pr.num_output_unpaired) == (4, 1, 1)


def test_a_closer_truth_frame_keeps_the_output_frame() -> None:
    # Output at 0.005 is within 10 ms of both truth frames; truth 0.008 is closer.
    pr = pair_frames(np.array([0.0, 0.008]), np.array([0.005]), 0.01)
    assert list(pr.output_index) == [-1, 0]
    # With a second output frame the other truth frame gets it.
    pr = pair_frames(np.array([0.0, 0.008]), np.array([0.005, -0.006]), 0.01)
    assert list(pr.output_index) == [1, 0]


def test_unsorted_input_and_empty_sides() -> None:
    pr = pair_frames(np.array([0.2, 0.0, 0.1]), np.array([0.1, 0.2, 0.0]), 0.001)
    assert list(pr.output_index) == [1, 2, 0]
    assert list(pair_frames(np.array([0.0]), np.zeros(0), 0.01).output_index) == [-1]
    assert pair_frames(np.zeros(0), np.array([0.0]), 0.01).num_output_unpaired == 1


@pytest.mark.parametrize("tol", [-0.1, float("nan")])
def test_bad_tolerance(tol: float) -> None:
    with pytest.raises(EvaluationError, match="tolerance"):
        pair_frames(np.array([0.0]), np.array([0.0]), tol)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(0, 10), min_size=0, max_size=30, unique=True),
    st.lists(st.floats(0, 10), min_size=0, max_size=30, unique=True),
    st.floats(0, 0.5),
)
def test_pairing_is_one_to_one_and_within_tolerance(
    truth: list[float], out: list[float], tol: float
) -> None:
    pr = pair_frames(np.array(truth), np.array(out), tol)
    used = pr.output_index[pr.output_index >= 0]
    assert np.unique(used).size == used.size
    for i, j in enumerate(pr.output_index):
        if j >= 0:
            assert abs(truth[i] - out[j]) <= tol + 1e-9
        else:  # unpaired only if every output frame in range is taken
            near = [k for k, t in enumerate(out) if abs(truth[i] - t) <= tol]
            assert all(k in set(used.tolist()) for k in near)


def body12(x: float) -> np.ndarray:
    return np.column_stack([np.full(12, x), np.arange(12) * 0.1, np.linspace(0.1, 1.5, 12)])


def test_truth_frame_without_output_counts_everyone_missed() -> None:
    truth = [Frame(k / 30, "body12", [Body(1, body12(0)), Body(2, body12(2))]) for k in range(3)]
    out = [Frame(k / 30, "body12", [Body(7, body12(0)), Body(8, body12(2))]) for k in (0, 2)]
    res = evaluate(out, truth)
    assert res.frames.truth_frames_unpaired == 1
    assert res.clear.fn == 2 and res.clear.tp == 4 and res.clear.fp == 0
    assert list(res.hota.fn_alpha) == [2] * 19
    assert res.hota.deta == pytest.approx(4 / 6)


def test_output_frames_without_truth_are_not_scored() -> None:
    truth = [Frame(0.0, "body12", [Body(1, body12(0))])]
    out = [
        Frame(0.0, "body12", [Body(1, body12(0))]),
        Frame(0.5, "body12", [Body(1, body12(0)), Body(2, body12(1))]),
    ]
    res = evaluate(out, truth)
    assert res.frames.output_frames_unpaired == 1 and res.clear.fp == 0
    assert res.hota.hota == pytest.approx(1.0)


def test_layouts_are_converted_by_keypoint_name() -> None:
    rng = np.random.default_rng(3)
    truth_kp = [rng.uniform(-1, 1, (12, 3)) for _ in range(2)]
    out_kp = [k + rng.normal(0, 0.05, (12, 3)) for k in truth_kp]
    truth = [Frame(0.0, "body12", [Body(i, k) for i, k in enumerate(truth_kp)])]
    out12 = [Frame(0.0, "body12", [Body(i, k) for i, k in enumerate(out_kp)])]
    # The same output written as coco19 (CMU Panoptic order) and as body25.
    out19 = [
        Frame(
            0.0, "coco19", [Body(i, convert(k, "body12", "coco19")) for i, k in enumerate(out_kp)]
        )
    ]
    out25 = [
        Frame(
            0.0, "body25", [Body(i, convert(k, "body12", "body25")) for i, k in enumerate(out_kp)]
        )
    ]
    ref = evaluate(out12, truth)
    for other in (out19, out25):
        res = evaluate(other, truth)
        assert res.hota.loca == pytest.approx(ref.hota.loca, abs=1e-12)
        assert res.pose.mpjpe_m == pytest.approx(ref.pose.mpjpe_m, abs=1e-12)
    # Scoring in coco17: the face keypoints are missing on both sides; same numbers.
    assert evaluate(out19, truth, layout="coco17").hota.loca == pytest.approx(ref.hota.loca)


def test_relabels_file_ids_and_keeps_labels() -> None:
    truth = [Frame(0.0, "body12", [Body(40, body12(0)), Body(-3, body12(2))])]
    out = [Frame(0.0, "body12", [Body(1000, body12(2))])]
    seq = build_sequence(out, truth)
    assert list(seq.gt_labels) == [-3, 40] and list(seq.tracker_labels) == [1000]
    assert seq.scored.num_gt_ids == 2 and seq.scored.num_tracker_ids == 1
    assert seq.scored.similarity[0].shape == (2, 1)


def test_bodies_without_any_keypoint_are_ignored_and_counted() -> None:
    empty = np.full((12, 3), np.nan)
    truth = [Frame(0.0, "body12", [Body(1, body12(0)), Body(2, empty)])]
    out = [Frame(0.0, "body12", [Body(1, body12(0)), Body(3, empty)])]
    res = evaluate(out, truth)
    assert (res.frames.dropped_truth_bodies, res.frames.dropped_output_bodies) == (1, 1)
    assert res.hota.hota == pytest.approx(1.0)


def test_errors_are_comet_errors() -> None:
    f = [Frame(0.0, "body12", [Body(1, body12(0))])]
    with pytest.raises(LayoutError, match="valid layouts"):
        evaluate(f, f, layout="nope")
    with pytest.raises(EvaluationError, match="metric"):
        evaluate(f, f, metric="hota2")
    dup = [Frame(0.0, "body12", []), Frame(0.0, "body12", [])]
    with pytest.raises(EvaluationError, match="share the timestamp"):
        evaluate(f, dup)
    bad = [Frame(0.0, "body12", [Body(1, np.zeros((17, 3)))])]
    with pytest.raises(EvaluationError, match="shape"):
        evaluate(bad, f)
    with pytest.raises(CometError, match="cannot read"):
        evaluate("/nonexistent/tracks.jsonl", f)


def test_scored_sequence_validates() -> None:
    ok = ([np.array([0])], [np.array([0])], [np.array([[0.5]])])
    ScoredSequence.from_arrays(*ok)
    with pytest.raises(EvaluationError, match="shape"):
        ScoredSequence.from_arrays([np.array([0, 1])], [np.array([0])], [np.array([[0.5]])])
    with pytest.raises(EvaluationError, match=r"\[0, 1\]"):
        ScoredSequence.from_arrays([np.array([0])], [np.array([0])], [np.array([[1.5]])])
    with pytest.raises(EvaluationError, match="repeated"):
        ScoredSequence.from_arrays([np.array([0, 0])], [np.array([0])], [np.zeros((2, 1))])
    with pytest.raises(EvaluationError, match="out of"):
        ScoredSequence((np.array([3]),), (np.array([0]),), (np.zeros((1, 1)),), 2, 1)
