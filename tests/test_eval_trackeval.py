"""Standard HOTA, CLEAR and Identity against TrackEval, fed the same similarity matrices
and ids, to 1e-9: random sequences (seeded and hypothesis) and hand-made ones."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cometh.eval import (
    ScoredSequence,
    build_sequence,
    clear,
    evaluate,
    hota,
    identity,
)
from cometh.io.tracks import Body, Frame

trackeval = pytest.importorskip(
    "trackeval", reason="trackeval is the reference (test-only: pip install --no-deps trackeval)"
)
from trackeval.metrics import CLEAR, HOTA, Identity  # noqa: E402

TOL = 1e-9
_CFG = {"PRINT_CONFIG": False}

HOTA_FIELDS = {
    "HOTA": "hota_alpha",
    "DetA": "deta_alpha",
    "AssA": "assa_alpha",
    "LocA": "loca_alpha",
    "DetRe": "detre_alpha",
    "DetPr": "detpr_alpha",
    "AssRe": "assre_alpha",
    "AssPr": "asspr_alpha",
    "HOTA_TP": "tp_alpha",
    "HOTA_FN": "fn_alpha",
    "HOTA_FP": "fp_alpha",
}
CLEAR_FIELDS = {
    "MOTA": "mota",
    "MODA": "moda",
    "MOTP": "motp",
    "IDSW": "idsw",
    "Frag": "frag",
    "CLR_TP": "tp",
    "CLR_FN": "fn",
    "CLR_FP": "fp",
    "MT": "mt",
    "PT": "pt",
    "ML": "ml",
}
ID_FIELDS = {
    "IDF1": "idf1",
    "IDP": "idp",
    "IDR": "idr",
    "IDTP": "idtp",
    "IDFN": "idfn",
    "IDFP": "idfp",
}


def to_trackeval(seq: ScoredSequence) -> dict[str, Any]:
    return {
        "num_timesteps": seq.num_timesteps,
        "num_gt_ids": seq.num_gt_ids,
        "num_tracker_ids": seq.num_tracker_ids,
        "num_gt_dets": seq.num_gt_dets,
        "num_tracker_dets": seq.num_tracker_dets,
        "gt_ids": [a.copy() for a in seq.gt_ids],
        "tracker_ids": [a.copy() for a in seq.tracker_ids],
        "similarity_scores": [s.copy() for s in seq.similarity],
    }


def assert_matches_trackeval(seq: ScoredSequence) -> None:
    """Every HOTA (per α and derived), CLEAR and Identity field agrees to 1e-9."""
    data = to_trackeval(seq)
    with np.errstate(divide="ignore", invalid="ignore"):
        ref_h = HOTA().eval_sequence(data)
    ours_h = hota(seq)
    for ref_key, attr in HOTA_FIELDS.items():
        np.testing.assert_allclose(
            getattr(ours_h, attr), ref_h[ref_key], rtol=0, atol=TOL, err_msg=ref_key
        )
    assert ours_h.hota_0 == pytest.approx(float(ref_h["HOTA(0)"]), abs=TOL)
    assert ours_h.loca_0 == pytest.approx(float(ref_h["LocA(0)"]), abs=TOL)
    assert ours_h.hotaloca_0 == pytest.approx(float(ref_h["HOTALocA(0)"]), abs=TOL)
    # The reported figure is the mean over α, as TrackEval's summaries.
    assert ours_h.hota == pytest.approx(float(np.mean(ref_h["HOTA"])), abs=TOL)
    assert ours_h.assa == pytest.approx(float(np.mean(ref_h["AssA"])), abs=TOL)

    ref_c = CLEAR(_CFG).eval_sequence(data)
    ours_c = clear(seq)
    for ref_key, attr in CLEAR_FIELDS.items():
        assert getattr(ours_c, attr) == pytest.approx(float(ref_c[ref_key]), abs=TOL), ref_key

    ref_i = Identity(_CFG).eval_sequence(data)
    ours_i = identity(seq)
    for ref_key, attr in ID_FIELDS.items():
        assert getattr(ours_i, attr) == pytest.approx(float(ref_i[ref_key]), abs=TOL), ref_key


def random_sequence(
    rng: np.random.Generator, *, quantise: bool = False, max_steps: int = 40
) -> ScoredSequence:
    """Random ids per step (some steps empty on either side) and similarities with zeros;
    ``quantise`` puts them on a 0.05 grid, exercising ties and values equal to α."""
    steps = int(rng.integers(1, max_steps))
    ng, nt = int(rng.integers(1, 7)), int(rng.integers(1, 10))
    gts, trs, sims = [], [], []
    for _ in range(steps):
        g = rng.permutation(ng)[: rng.integers(0, ng + 1)]
        p = rng.permutation(nt)[: rng.integers(0, nt + 1)]
        s = rng.random((g.size, p.size))
        s[s < 0.3] = 0.0
        if quantise:
            s = np.round(s * 20) / 20
        gts.append(g)
        trs.append(p)
        sims.append(s)
    # Relabel so that ids are 0..n-1 over the ids that appear, as TrackEval expects.
    return relabel(gts, trs, sims)


def relabel(
    gts: Sequence[np.ndarray], trs: Sequence[np.ndarray], sims: Sequence[np.ndarray]
) -> ScoredSequence:
    g_all = np.unique(np.concatenate([np.zeros(0, int), *gts]))
    t_all = np.unique(np.concatenate([np.zeros(0, int), *trs]))
    g_new = [np.searchsorted(g_all, g) for g in gts]
    t_new = [np.searchsorted(t_all, t) for t in trs]
    return ScoredSequence(
        tuple(np.asarray(a, dtype=np.intp) for a in g_new),
        tuple(np.asarray(a, dtype=np.intp) for a in t_new),
        tuple(
            np.asarray(s, dtype=float).reshape(len(a), len(b))
            for s, a, b in zip(sims, gts, trs, strict=True)
        ),
        int(g_all.size),
        int(t_all.size),
    )


@pytest.mark.parametrize("seed", range(60))
def test_random_sequences_match_trackeval(seed: int) -> None:
    rng = np.random.default_rng(seed)
    assert_matches_trackeval(random_sequence(rng, quantise=seed % 2 == 1))


@st.composite
def scored_sequences(draw: st.DrawFn) -> ScoredSequence:
    ng = draw(st.integers(1, 5))
    nt = draw(st.integers(1, 6))
    steps = draw(st.integers(1, 12))
    values = st.sampled_from([0.0, 0.0, 0.04, 0.05, 0.3, 0.5, 0.5, 0.51, 0.75, 0.95, 1.0])
    gts, trs, sims = [], [], []
    for _ in range(steps):
        g = draw(st.lists(st.integers(0, ng - 1), unique=True, max_size=ng))
        p = draw(st.lists(st.integers(0, nt - 1), unique=True, max_size=nt))
        flat = draw(
            st.lists(values | st.floats(0, 1), min_size=len(g) * len(p), max_size=len(g) * len(p))
        )
        gts.append(np.array(g, dtype=int))
        trs.append(np.array(p, dtype=int))
        sims.append(np.array(flat, dtype=float).reshape(len(g), len(p)))
    return relabel(gts, trs, sims)


@settings(max_examples=150, deadline=None)
@given(scored_sequences())
def test_hypothesis_sequences_match_trackeval(seq: ScoredSequence) -> None:
    assert_matches_trackeval(seq)


def seq_of(steps: list[tuple[list[int], list[int], list[list[float]]]]) -> ScoredSequence:
    gts = [np.array(g, dtype=int) for g, _, _ in steps]
    trs = [np.array(p, dtype=int) for _, p, _ in steps]
    sims = [np.array(s, dtype=float).reshape(len(g), len(p)) for g, p, s in steps]
    return relabel(gts, trs, sims)


HAND_MADE = {
    "perfect": [([0, 1], [0, 1], [[1, 0], [0, 1]])] * 5,
    "empty_sequence": [([], [], [])] * 3,
    "no_output": [([0, 1], [], [])] * 4,
    "no_truth": [([], [0, 1], [])] * 4,
    "empty_frames_between": [
        ([0], [0], [[0.9]]),
        ([], [], []),
        ([0], [], []),
        ([], [0], []),
        ([0], [0], [[0.8]]),
    ],
    "identity_swap": [([0, 1], [0, 1], [[0.9, 0.1], [0.1, 0.9]])] * 3
    + [([0, 1], [0, 1], [[0.1, 0.9], [0.9, 0.1]])] * 3,
    "missed_and_extra": [
        ([0, 1, 2], [0, 1], [[0.9, 0.0], [0.0, 0.8], [0.0, 0.0]]),
        ([0, 1], [0, 1, 7], [[0.7, 0.0, 0.2], [0.0, 0.6, 0.0]]),
        ([0, 1, 2], [0, 1, 2], [[0.9, 0, 0], [0, 0.4, 0], [0, 0, 0.55]]),
    ],
    "similarity_at_threshold": [([0], [0], [[0.5]]), ([0], [1], [[0.5]]), ([0], [0], [[0.05]])],
    "new_id_after_dropout": [([0], [0], [[0.9]])] * 3
    + [([0], [], [])] * 2
    + [([0], [5], [[0.9]])] * 3,
}


@pytest.mark.parametrize("name", sorted(HAND_MADE))
def test_hand_made_sequences_match_trackeval(name: str) -> None:
    assert_matches_trackeval(seq_of(HAND_MADE[name]))


def skeleton(centre: Sequence[float], k: int = 12) -> np.ndarray:
    rng = np.random.default_rng(int(1000 * sum(centre)) % 2**32)
    return np.asarray(centre, dtype=float) + rng.uniform(-0.3, 0.3, size=(k, 3))


def test_full_pipeline_matches_trackeval_on_skeletons() -> None:
    """evaluate() on frames (missing keypoints, misses, extras, a swap, an unpaired truth
    frame, a coco17 output) agrees with TrackEval fed the similarity it computed."""
    rng = np.random.default_rng(7)
    truth, out = [], []
    people = [skeleton((x, 0.0, 1.0)) for x in (0.0, 0.8, 1.6, 2.4)]
    for k in range(40):
        t = k / 30.0
        pts = [p + np.array([0.01 * k, 0.0, 0.0]) for p in people]
        truth.append(Frame(t, "body12", [Body(10 + i, pts[i]) for i in range(4)]))
        if k == 17:
            continue  # no output frame: everyone missed
        bodies = []
        for i in range(4):
            if rng.random() < 0.1:
                continue
            est = pts[i] + rng.normal(0, 0.05 + 0.1 * i, size=(12, 3))
            est[rng.random(12) < 0.2] = np.nan
            coco = np.full((17, 3), np.nan)
            coco[5:] = est
            oid = i if k < 20 or i > 1 else 1 - i  # swap 0 and 1 at step 20
            bodies.append(Body(oid, coco))
        if rng.random() < 0.2:
            bodies.append(Body(99, np.full((17, 3), 5.0) + rng.normal(0, 0.1, (17, 3))))
        out.append(Frame(t + rng.uniform(-0.004, 0.004), "coco17", bodies))
    seq = build_sequence(out, truth)
    assert seq.frames.truth_frames_unpaired == 1
    assert_matches_trackeval(seq.scored)
    res = evaluate(out, truth)
    data = to_trackeval(seq.scored)
    ref = HOTA().eval_sequence(data)
    assert res.hota.hota == pytest.approx(float(np.mean(ref["HOTA"])), abs=TOL)
    assert res.hota.loca == pytest.approx(float(np.mean(ref["LocA"])), abs=TOL)
    assert res.clear.mota == pytest.approx(float(CLEAR(_CFG).eval_sequence(data)["MOTA"]), abs=TOL)
    assert res.identity.idf1 == pytest.approx(
        float(Identity(_CFG).eval_sequence(data)["IDF1"]), abs=TOL
    )
    assert res.clear.idsw >= 1
