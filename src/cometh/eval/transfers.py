"""Identity-error accounting: which kind of id change each CLEAR identity switch is.

The matches are CLEAR's (:func:`clear_matches`, the per-step assignment of
:mod:`cometh.eval.clear` at similarity 0.5: Hungarian among the pairs with ``S ≥ 0.5``,
keeping the previous step's match whenever it is still possible). Let ``last(g)`` be the
output id truth person ``g`` was most recently matched to (at an earlier step) and
``owners(p)`` the truth people output id ``p`` was matched to at earlier steps. A match
``(g, p)`` at step ``t`` with ``last(g)`` defined and ``p ≠ last(g)`` is an **id change**
(exactly a CLEAR IDSW), and it is exactly one of:

- **return**: ``g ∈ owners(p)`` — an id this person had before comes back;
- **wrong transfer**: ``owners(p)`` is not empty and does not hold ``g`` — an id that was
  matched to a *different* truth person passes to ``g``. It is recorded as the event
  ``(p, from, g)`` with ``from`` the truth person ``p`` was most recently matched to;
- **new id**: ``owners(p)`` is empty — a fresh id (fragmentation).

So ``wrong_transfers + new_ids + returns = CLEAR IDSW`` on every sequence. One more event
is counted apart, because it is not an id change of anyone: **inherited** — a truth
person's *first* match is to an id already matched to another truth person (e.g. someone
entering the room gets the id of someone who left). Per output id,
``persons_per_output_id`` is the number of distinct truth people it was ever matched to.

Rates are per truth person-minute: ``person_minutes = truth person-frames · frame_dt_s / 60``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cometh.errors import EvaluationError
from cometh.eval.clear import step_assignment
from cometh.eval.scored import ScoredSequence

__all__ = ["IdTransfer", "IdentityEvents", "StepMatches", "clear_matches", "identity_events"]

IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class StepMatches:
    """CLEAR's matches of one time step: ``gt_ids[k]`` is matched to ``tracker_ids[k]``."""

    step: int
    gt_ids: IntArray
    tracker_ids: IntArray


def clear_matches(seq: ScoredSequence, threshold: float = 0.5) -> Iterator[StepMatches]:
    """CLEAR's per-step assignment (:func:`cometh.eval.clear.clear`), step by step.

    Per step with truth and output people, one Hungarian assignment maximising
    ``1000 · [p is g's match of the previous step] + S`` among the pairs with
    ``S ≥ threshold − ε``. A step with no truth or no output people yields no match and
    leaves "the previous step's match" unchanged, as in CLEAR.
    """
    prev_step = np.full(seq.num_gt_ids, -1, dtype=np.intp)
    for t, (g, p, s) in enumerate(zip(seq.gt_ids, seq.tracker_ids, seq.similarity, strict=True)):
        if g.size == 0 or p.size == 0:
            continue
        r, c = step_assignment(p, s, prev_step[g], threshold)
        mg, mp = g[r], p[c]
        prev_step[:] = -1
        prev_step[mg] = mp
        yield StepMatches(t, mg, mp)


@dataclass(frozen=True)
class IdTransfer:
    """One wrong transfer: at ``step``, ``output_id`` passes from truth ``from_gt`` to ``to_gt``.

    Ids are the sequence's (``0..n-1``); ``IdentityEvents.gt_labels`` /
    ``tracker_labels`` give the files' body ids.
    """

    step: int
    output_id: int
    from_gt: int
    to_gt: int


@dataclass(frozen=True)
class IdentityEvents:
    """Id changes of one sequence by kind (see the module docstring for the definitions).

    Attributes:
        threshold: similarity threshold of a match.
        id_changes: ``wrong_transfers + new_ids + returns`` (= CLEAR IDSW).
        wrong_transfers, new_ids, returns: id changes of each kind.
        inherited: first matches to an id already matched to another truth person.
        transfers: every wrong transfer, in time order.
        transfers_per_person, new_ids_per_person, returns_per_person: (num_gt_ids,) counts
            per truth person (a transfer counts for the person receiving the id).
        persons_per_output_id: (num_tracker_ids,) distinct truth people each output id was
            matched to (0: never matched).
        gt_labels, tracker_labels: the file body id of each sequence id.
        person_frames: truth person-frames. frame_dt_s: seconds per frame (NaN: unknown).
        person_minutes: ``person_frames · frame_dt_s / 60`` (NaN when ``frame_dt_s`` is).
    """

    threshold: float
    id_changes: int
    wrong_transfers: int
    new_ids: int
    returns: int
    inherited: int
    transfers: tuple[IdTransfer, ...]
    transfers_per_person: IntArray
    new_ids_per_person: IntArray
    returns_per_person: IntArray
    persons_per_output_id: IntArray
    gt_labels: IntArray
    tracker_labels: IntArray
    person_frames: int
    frame_dt_s: float
    person_minutes: float

    def per_minute(self, count: int) -> float:
        """``count`` per truth person-minute (NaN with no person-minute or unknown dt)."""
        pm = self.person_minutes
        return count / pm if pm > 0 else math.nan

    @property
    def shared_output_ids(self) -> int:
        """Output ids matched to two or more truth people."""
        return int(np.count_nonzero(self.persons_per_output_id >= 2))


def _labels(labels: NDArray[np.integer] | None, n: int, what: str) -> IntArray:
    if labels is None:
        return np.arange(n, dtype=np.intp)
    out = np.asarray(labels, dtype=np.intp).reshape(-1)
    if out.size != n:
        raise EvaluationError(f"{what} labels: {out.size} given for {n} ids")
    return out


def identity_events(
    seq: ScoredSequence,
    frame_dt_s: float | None = None,
    threshold: float = 0.5,
    *,
    gt_labels: NDArray[np.integer] | None = None,
    tracker_labels: NDArray[np.integer] | None = None,
) -> IdentityEvents:
    """Classify every id change of ``seq`` (module docstring) and count them.

    Args:
        seq: ids and similarities per step, in time order.
        frame_dt_s: seconds per time step, for the per-person-minute rates (None: unknown,
            rates NaN). ``score_sequence`` passes the median step of the truth timestamps.
        threshold: similarity of a match (CLEAR's 0.5).
        gt_labels, tracker_labels: file body id of each sequence id, kept in the result.

    Raises:
        EvaluationError: a negative or non-finite ``frame_dt_s``, labels of the wrong size.
    """
    if frame_dt_s is not None and not (math.isfinite(frame_dt_s) and frame_dt_s >= 0.0):
        raise EvaluationError(f"frame_dt_s must be a non-negative number, got {frame_dt_s!r}")
    ng, nt = seq.num_gt_ids, seq.num_tracker_ids
    last = np.full(ng, -1, dtype=np.intp)  # g's latest output id
    owner = np.full(nt, -1, dtype=np.intp)  # p's latest truth person
    had: set[tuple[int, int]] = set()  # (g, p) matched at some earlier step
    transfers: list[IdTransfer] = []
    n_tr, n_new, n_ret = (np.zeros(ng, dtype=np.intp) for _ in range(3))
    persons = np.zeros(nt, dtype=np.intp)
    inherited = 0
    for m in clear_matches(seq, threshold):
        for g, p in zip(m.gt_ids.tolist(), m.tracker_ids.tolist(), strict=True):
            before = int(last[g])
            if before < 0:
                inherited += int(owner[p] >= 0)
            elif p != before:
                if (g, p) in had:
                    n_ret[g] += 1
                elif owner[p] >= 0:
                    n_tr[g] += 1
                    transfers.append(IdTransfer(m.step, p, int(owner[p]), g))
                else:
                    n_new[g] += 1
        # Update after the whole step: "earlier" means an earlier step.
        for g, p in zip(m.gt_ids.tolist(), m.tracker_ids.tolist(), strict=True):
            if (g, p) not in had:
                had.add((g, p))
                persons[p] += 1
        last[m.gt_ids] = m.tracker_ids
        owner[m.tracker_ids] = m.gt_ids
    dt = math.nan if frame_dt_s is None else float(frame_dt_s)
    frames = seq.num_gt_dets
    counts = int(n_tr.sum()), int(n_new.sum()), int(n_ret.sum())
    return IdentityEvents(
        threshold=float(threshold),
        id_changes=sum(counts),
        wrong_transfers=counts[0],
        new_ids=counts[1],
        returns=counts[2],
        inherited=inherited,
        transfers=tuple(transfers),
        transfers_per_person=n_tr,
        new_ids_per_person=n_new,
        returns_per_person=n_ret,
        persons_per_output_id=persons,
        gt_labels=_labels(gt_labels, ng, "truth"),
        tracker_labels=_labels(tracker_labels, nt, "output"),
        person_frames=frames,
        frame_dt_s=dt,
        person_minutes=frames * dt / 60.0,
    )
