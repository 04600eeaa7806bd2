"""Identity-error accounting (cometh.eval.transfers) on sequences whose answers are known."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence

import numpy as np
import pytest

from cometh.cli.evaluate import format_table
from cometh.errors import EvaluationError
from cometh.eval import (
    IdTransfer,
    ScoredSequence,
    clear,
    clear_matches,
    evaluate,
    identity_events,
)
from cometh.io.tracks import Body, Frame

Step = Mapping[int, int | None]
"""truth id -> the output id tracking it (None: the person is missed)."""


def scripted(steps: Sequence[Step], strangers: int = 0) -> ScoredSequence:
    """A sequence from a script: each truth person is close (S = 0.9) to the output id the
    script gives it and far (S = 0) from every other output id of the step."""
    gts, trs, sims = [], [], []
    for step in steps:
        g = sorted(step)
        p = sorted({v for v in step.values() if v is not None})
        s = np.zeros((len(g), len(p)))
        for i, gid in enumerate(g):
            if step[gid] is not None:
                s[i, p.index(step[gid])] = 0.9
        gts.append(np.array(g))
        trs.append(np.array(p))
        sims.append(s)
    return ScoredSequence.from_arrays(gts, trs, sims)


def test_clean_swap_is_two_wrong_transfers() -> None:
    seq = scripted([{0: 0, 1: 1}] * 3 + [{0: 1, 1: 0}] * 3)
    ev = identity_events(seq)
    assert (ev.wrong_transfers, ev.new_ids, ev.returns, ev.inherited) == (2, 0, 0, 0)
    assert set(ev.transfers) == {IdTransfer(3, 1, 1, 0), IdTransfer(3, 0, 0, 1)}
    assert ev.transfers_per_person.tolist() == [1, 1]
    assert ev.persons_per_output_id.tolist() == [2, 2] and ev.shared_output_ids == 2
    assert clear(seq).idsw == 2


def test_lost_and_reborn_track_is_one_new_id() -> None:
    seq = scripted([{0: 0}] * 3 + [{0: None}] * 2 + [{0: 1}] * 3)
    ev = identity_events(seq)
    assert (ev.wrong_transfers, ev.new_ids, ev.returns) == (0, 1, 0)
    assert ev.new_ids_per_person.tolist() == [1]
    assert ev.persons_per_output_id.tolist() == [1, 1] and ev.shared_output_ids == 0


def test_an_id_coming_back_is_a_return() -> None:
    seq = scripted([{0: 0}] * 2 + [{0: 1}] * 2 + [{0: 0}] * 2)
    ev = identity_events(seq)
    assert (ev.wrong_transfers, ev.new_ids, ev.returns) == (0, 1, 1)
    assert ev.returns_per_person.tolist() == [1]


def test_chain_two_transfers_and_a_new_id() -> None:
    """A takes B's id, B takes C's, C gets a fresh one."""
    seq = scripted([{0: 0, 1: 1, 2: 2}] * 2 + [{0: 1, 1: 2, 2: 3}] * 2)
    ev = identity_events(seq)
    assert (ev.wrong_transfers, ev.new_ids, ev.returns) == (2, 1, 0)
    assert ev.transfers == (IdTransfer(2, 1, 1, 0), IdTransfer(2, 2, 2, 1))
    assert ev.new_ids_per_person.tolist() == [0, 0, 1]
    assert ev.id_changes == clear(seq).idsw == 3


def test_swap_back_is_two_returns_and_from_is_the_latest_owner() -> None:
    seq = scripted([{0: 0, 1: 1}, {0: 1, 1: 0}, {0: 0, 1: 1}])
    ev = identity_events(seq)
    assert (ev.wrong_transfers, ev.returns) == (2, 2)
    # A third person later gets id 0, last held by person 0 (held by person 1 before).
    seq = scripted([{0: 0, 1: 1}, {0: 1, 1: 0}, {0: 0, 1: 1}, {2: 5}, {2: 0}])
    ev = identity_events(seq)
    assert ev.transfers[-1] == IdTransfer(4, 0, 0, 2)
    assert ev.persons_per_output_id[0] == 3


def test_first_match_to_someone_elses_id_is_inherited_not_a_switch() -> None:
    seq = scripted([{0: 0}] * 2 + [{1: 0}] * 2)
    ev = identity_events(seq)
    assert (ev.id_changes, ev.inherited, ev.shared_output_ids) == (0, 1, 1)
    assert clear(seq).idsw == 0


def test_the_previous_match_is_kept_as_in_clear() -> None:
    """Both outputs are within the threshold of both people and the swapped pairing is
    closer from step 1 on: CLEAR keeps the previous matches, so there is no id change."""
    s0 = np.array([[0.9, 0.6], [0.6, 0.9]])
    s1 = np.array([[0.6, 0.9], [0.9, 0.6]])
    seq = ScoredSequence.from_arrays([[0, 1]] * 4, [[0, 1]] * 4, [s0, s1, s1, s1])
    assert identity_events(seq).id_changes == 0 == clear(seq).idsw
    assert [m.tracker_ids.tolist() for m in clear_matches(seq)] == [[0, 1]] * 4


def _random_sequence(rng: np.random.Generator, steps: int = 60) -> ScoredSequence:
    """People and outputs that come and go; similarities near 0.5 so that matches change
    often, plus ids that are reused by different people."""
    ng, nt = 5, 8
    gts, trs, sims = [], [], []
    for _ in range(steps):
        g = np.flatnonzero(rng.random(ng) < 0.7)
        p = np.flatnonzero(rng.random(nt) < 0.5)
        s = np.clip(rng.normal(0.45, 0.25, (g.size, p.size)), 0.0, 1.0)
        gts.append(g)
        trs.append(p)
        sims.append(s)
    return ScoredSequence(tuple(gts), tuple(trs), tuple(sims), ng, nt)


@pytest.mark.parametrize("seed", range(20))
def test_kinds_add_up_to_clear_idsw_on_random_sequences(seed: int) -> None:
    seq = _random_sequence(np.random.default_rng(seed))
    ev, c = identity_events(seq), clear(seq)
    assert ev.wrong_transfers + ev.new_ids + ev.returns == ev.id_changes == c.idsw
    assert c.idsw > 0  # the check is not vacuous
    assert len(ev.transfers) == ev.wrong_transfers
    assert sum(m.gt_ids.size for m in clear_matches(seq)) == c.tp
    # Each per-output count is the number of distinct people CLEAR ever matched it to.
    pairs = {
        (g, p) for m in clear_matches(seq) for g, p in zip(m.gt_ids, m.tracker_ids, strict=True)
    }
    expected = [sum(1 for _, q in pairs if q == p) for p in range(seq.num_tracker_ids)]
    assert ev.persons_per_output_id.tolist() == expected


def test_rates_per_person_minute() -> None:
    seq = scripted([{0: 0, 1: 1}] * 450 + [{0: 1, 1: 0}] * 450)  # 1800 person-frames
    ev = identity_events(seq, frame_dt_s=1 / 30)
    assert ev.person_minutes == pytest.approx(1.0)
    assert ev.per_minute(ev.wrong_transfers) == pytest.approx(2.0)
    assert np.isnan(identity_events(seq).per_minute(2))  # no dt: no rate


def test_bad_arguments_are_refused() -> None:
    seq = scripted([{0: 0}])
    with pytest.raises(EvaluationError, match="frame_dt_s"):
        identity_events(seq, frame_dt_s=-1.0)
    with pytest.raises(EvaluationError, match="labels"):
        identity_events(seq, gt_labels=np.array([1, 2]))


def _skeleton(x: float) -> np.ndarray:
    return np.column_stack([np.full(12, x), np.arange(12) / 8, np.arange(12) / 16])


def test_evaluate_reports_events_with_the_files_ids() -> None:
    """Truth 7 and 9 (2 m apart); the output ids 40 and 41 swap at frame 3 of 6."""
    truth, out = [], []
    for k in range(6):
        t = k / 30
        truth.append(Frame(t, "body12", [Body(7, _skeleton(0.0)), Body(9, _skeleton(2.0))]))
        ids = (40, 41) if k < 3 else (41, 40)
        out.append(
            Frame(t, "body12", [Body(ids[0], _skeleton(0.02)), Body(ids[1], _skeleton(2.0))])
        )
    r = evaluate(out, truth)
    assert r.id_events.wrong_transfers == 2 == r.clear.idsw
    assert r.id_events.frame_dt_s == pytest.approx(1 / 30)
    assert r.id_events.person_minutes == pytest.approx(12 / 30 / 60)
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert (d["wrong_transfers"], d["new_ids"], d["id_returns"], d["id_changes"]) == (2, 0, 0, 2)
    assert d["wrong_transfers_per_min"] == pytest.approx(2 / (12 / 30 / 60))
    moved = {(x["output_id"], x["from"], x["to"]) for x in d["id_events"]["transfers"]}
    assert moved == {(41, 9, 7), (40, 7, 9)}
    assert d["id_events"]["per_person"]["7"] == {"wrong_transfers": 1, "new_ids": 0, "returns": 0}
    assert d["id_events"]["persons_per_output_id"] == {"40": 2, "41": 2}
    table = format_table(r, per_joint=False, per_alpha=False)
    assert "transfer" in table and "IDSW/min" in table
