"""Hand-computed CLEAR, Identity, pose (MPJPE, PCK) and standard HOTA values; these run
without trackeval (test_eval_trackeval.py checks the same code against it)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cometh.eval import (
    STANDARD_ALPHAS,
    ScoredSequence,
    clear,
    evaluate,
    hota,
    hota_matches,
    identity,
    pose_accuracy,
)
from cometh.io.tracks import Body, Frame


def seq_of(steps: list[tuple[list[int], list[int], list[list[float]]]]) -> ScoredSequence:
    return ScoredSequence.from_arrays(
        [np.array(g, dtype=int) for g, _, _ in steps],
        [np.array(p, dtype=int) for _, p, _ in steps],
        [np.array(s, dtype=float).reshape(len(g), len(p)) for g, p, s in steps],
    )


DIAG = [[0.9, 0.1], [0.1, 0.9]]
SWAP = [[0.1, 0.9], [0.9, 0.1]]


def test_identity_swap_clear_and_idf1() -> None:
    seq = seq_of([([0, 1], [0, 1], DIAG)] * 3 + [([0, 1], [0, 1], SWAP)] * 3)
    c, i = clear(seq), identity(seq)
    assert (c.idsw, c.frag, c.tp, c.fp, c.fn) == (2, 0, 12, 0, 0)
    assert c.mota == pytest.approx(10 / 12) and c.motp == pytest.approx(0.9)
    assert (i.idtp, i.idfn, i.idfp) == (6, 6, 6) and i.idf1 == pytest.approx(0.5)
    h = hota(seq)  # AssA: every TP has c = 3 of n_g = n_p = 6 -> 3/9
    np.testing.assert_allclose(h.assa_alpha[h.alphas <= 0.9], 1 / 3)
    assert h.hota_alpha[0] == pytest.approx(math.sqrt(1 / 3))


def test_continuation_beats_better_similarity_in_clear() -> None:
    # Step 2: p1 fits g0 better (0.95 v 0.6) but p0 continues g0's match: no switch.
    seq = seq_of([([0], [0], [[0.9]]), ([0], [0, 1], [[0.6, 0.95]])])
    c = clear(seq)
    assert (c.idsw, c.tp, c.fp) == (0, 2, 1)
    assert c.motp == pytest.approx(0.75)


def test_fragmentation_and_mostly_tracked() -> None:
    # g0 tracked, lost (sim < 0.5) for one step, tracked again: 1 fragmentation.
    steps = [([0], [0], [[0.9]]), ([0], [0], [[0.2]]), ([0], [0], [[0.9]])] + [
        ([0], [0], [[0.9]])
    ] * 2
    c = clear(seq_of(steps))
    assert (c.frag, c.idsw, c.tp, c.fn, c.fp) == (1, 0, 4, 1, 1)
    assert (c.mt, c.pt, c.ml) == (0, 1, 0)  # matched 4 of 5 = 80 %, not > 80 %


def test_no_truth_gives_zero_mota_not_minus_fp() -> None:
    c = clear(seq_of([([], [0], [])] * 3))
    assert (c.fp, c.mota, c.moda) == (3, 0.0, 0.0)


def test_identity_cooccurrence_needs_half_similarity() -> None:
    i = identity(seq_of([([0], [0], [[0.49]]), ([0], [0], [[0.5]])]))
    assert (i.idtp, i.idfn, i.idfp) == (1, 1, 1)


def test_empty_sequence_standard_conventions() -> None:
    h = hota(seq_of([([], [], [])]))
    assert h.hota == 0.0 and h.deta == 0.0 and h.loca == 1.0
    assert len(STANDARD_ALPHAS) == 19 and STANDARD_ALPHAS[-1] == pytest.approx(0.95)


def test_pose_accuracy_hand_values() -> None:
    k = 4
    g = np.zeros((1, k, 3))
    p = np.zeros((1, k, 3))
    p[0, :, 0] = [0.02, 0.08, 0.12, 0.2]
    g2 = np.zeros((2, k, 3))
    p2 = np.zeros((2, k, 3))
    p2[0, :, 1] = 0.04
    p2[0, 3] = np.nan  # missing output keypoint: no distance, PCK counts it wrong
    p2[1] += 2.0  # second output person far away: not matched
    g2[1] += 10.0
    seq = ScoredSequence.from_arrays(
        [np.array([0]), np.array([0, 1])],
        [np.array([0]), np.array([0, 1])],
        [np.array([[0.9]]), np.array([[0.9, 0.0], [0.0, 0.0]])],
    )
    res = pose_accuracy([g, g2], [p, p2], hota_matches(seq), ["a", "b", "c", "d"])
    assert res.num_pairs == 2
    # Distances: step 1 [0.02, 0.08, 0.12, 0.2]; step 2 [0.04, 0.04, 0.04, missing].
    assert res.mpjpe_m == pytest.approx((0.42 + 0.12) / 7)
    np.testing.assert_allclose(res.mpjpe_per_keypoint_m, [0.03, 0.06, 0.08, 0.2])
    # PCK over the 8 truth keypoints: ≤5 cm: 0.02, 0.04 ×3 -> 4/8; ≤10 cm: +0.08 -> 5/8;
    # ≤15 cm: +0.12 -> 6/8.
    np.testing.assert_allclose(res.pck, [4 / 8, 5 / 8, 6 / 8])


def test_pose_uses_only_matches_at_half_similarity() -> None:
    base = np.column_stack([np.arange(12) / 8, np.zeros(12), np.arange(12) / 16])
    truth = [Frame(0.0, "body12", [Body(1, base)]), Frame(0.1, "body12", [Body(1, base)])]
    out = [
        Frame(0.0, "body12", [Body(1, base + np.array([0.0, 0.0, 0.125]))]),  # S = 0.875
        Frame(0.1, "body12", [Body(1, base + np.array([0.0, 0.0, 0.625]))]),  # S = 0.375
    ]
    res = evaluate(out, truth)
    assert res.pose.num_pairs == 1 and res.pose.mpjpe_m == 0.125
    d = res.to_dict()
    assert d["mpjpe_m"] == 0.125 and d["pck"] == {"0.05": 0.0, "0.1": 0.0, "0.15": 1.0}


def test_pose_without_pairs_is_nan_and_null_in_json() -> None:
    base = np.column_stack([np.arange(12) / 8, np.zeros(12), np.arange(12) / 16])
    res = evaluate([Frame(0.0, "body12", [])], [Frame(0.0, "body12", [Body(1, base)])])
    assert math.isnan(res.pose.mpjpe_m)
    d = res.to_dict()
    assert d["mpjpe_m"] is None and d["mpjpe_per_keypoint_m"]["left_wrist"] is None
    assert d["fn"] == 1 and d["hota"] == 0.0
