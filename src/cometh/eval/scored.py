"""The sequence the tracking metrics score: per time step, ids and a similarity matrix.

:class:`ScoredSequence` is the input of every tracking metric (HOTA, the paper's HOTA,
CLEAR, Identity). It carries exactly what TrackEval's ``eval_sequence`` takes: for time
step ``t``, the truth ids ``gt_ids[t]`` (G_t,), the output ids ``tracker_ids[t]`` (T_t,),
both numbered ``0..num_ids-1``, and the similarity ``similarity[t]`` (G_t, T_t) in
[0, 1]. So any similarity can be scored, and results can be checked against TrackEval.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cometh.errors import EvaluationError

__all__ = ["ScoredSequence"]

IntArray = NDArray[np.intp]
FloatArray = NDArray[np.float64]


def _check_ids(ids: Sequence[IntArray], bound: int, what: str) -> None:
    """Raise unless every id is in ``0..bound-1`` and no id repeats within a step."""
    flat = np.concatenate([np.zeros(0, dtype=np.intp), *ids])
    if flat.size == 0:
        return
    if flat.min() < 0 or flat.max() >= bound:
        raise EvaluationError(f"{what} id out of 0..{bound - 1}")
    step = np.repeat(np.arange(len(ids)), [a.size for a in ids])
    if np.unique(step * bound + flat).size != flat.size:
        raise EvaluationError(f"repeated {what} id within one time step")


def _as_matrix(m: FloatArray, rows: int, cols: int) -> FloatArray:
    """An empty similarity of any shape becomes (rows, cols); others are kept as given."""
    return m.reshape(rows, cols) if m.size == 0 and rows * cols == 0 else m


@dataclass(frozen=True)
class ScoredSequence:
    """Ids and similarities per time step (TrackEval's ``eval_sequence`` data).

    Attributes:
        gt_ids: per step, (G_t,) truth ids in ``0..num_gt_ids-1``, distinct within a step.
        tracker_ids: per step, (T_t,) output ids in ``0..num_tracker_ids-1``, distinct.
        similarity: per step, (G_t, T_t) similarity in [0, 1].
        num_gt_ids: number of distinct truth ids.
        num_tracker_ids: number of distinct output ids.
    """

    gt_ids: tuple[IntArray, ...]
    tracker_ids: tuple[IntArray, ...]
    similarity: tuple[FloatArray, ...]
    num_gt_ids: int
    num_tracker_ids: int

    def __post_init__(self) -> None:
        # Coerce (the dataclass is frozen, hence object.__setattr__) so that lists work too.
        object.__setattr__(self, "gt_ids", tuple(np.asarray(a, dtype=np.intp) for a in self.gt_ids))
        object.__setattr__(
            self, "tracker_ids", tuple(np.asarray(a, dtype=np.intp) for a in self.tracker_ids)
        )
        object.__setattr__(
            self, "similarity", tuple(np.asarray(m, dtype=float) for m in self.similarity)
        )
        n = len(self.gt_ids)
        if len(self.tracker_ids) != n or len(self.similarity) != n:
            raise EvaluationError(
                f"gt_ids, tracker_ids and similarity have {n}, {len(self.tracker_ids)} and "
                f"{len(self.similarity)} time steps"
            )
        for t in range(n):
            g, p, s = self.gt_ids[t], self.tracker_ids[t], self.similarity[t]
            if g.ndim != 1 or p.ndim != 1 or s.shape != (g.size, p.size):
                raise EvaluationError(
                    f"time step {t}: similarity of shape {s.shape} does not fit "
                    f"{g.size} truth and {p.size} output ids"
                )
        _check_ids(self.gt_ids, self.num_gt_ids, "truth")
        _check_ids(self.tracker_ids, self.num_tracker_ids, "output")
        flat = np.concatenate([np.zeros(0), *(m.ravel() for m in self.similarity)])
        if not np.all((flat >= 0.0) & (flat <= 1.0)):
            raise EvaluationError("similarity outside [0, 1] (or NaN)")

    @classmethod
    def from_arrays(
        cls,
        gt_ids: Sequence[NDArray[np.integer]],
        tracker_ids: Sequence[NDArray[np.integer]],
        similarity: Sequence[NDArray[np.floating]],
    ) -> ScoredSequence:
        """Build from per-step arrays; ids are taken as given (must be ``0..n-1``).

        ``num_gt_ids`` / ``num_tracker_ids`` are one more than the largest id seen.
        """
        g = tuple(np.asarray(a, dtype=np.intp).reshape(-1) for a in gt_ids)
        p = tuple(np.asarray(a, dtype=np.intp).reshape(-1) for a in tracker_ids)
        if not len(g) == len(p) == len(similarity):
            raise EvaluationError(
                f"gt_ids, tracker_ids and similarity have {len(g)}, {len(p)} and "
                f"{len(similarity)} time steps"
            )
        s = tuple(
            _as_matrix(np.asarray(m, dtype=float), a.size, b.size)
            for m, a, b in zip(similarity, g, p, strict=True)
        )
        ng = max((int(a.max()) + 1 for a in g if a.size), default=0)
        nt = max((int(a.max()) + 1 for a in p if a.size), default=0)
        return cls(g, p, s, ng, nt)

    @property
    def num_timesteps(self) -> int:
        return len(self.gt_ids)

    @property
    def num_gt_dets(self) -> int:
        """Truth person-frames."""
        return int(sum(a.size for a in self.gt_ids))

    @property
    def num_tracker_dets(self) -> int:
        """Output person-frames."""
        return int(sum(a.size for a in self.tracker_ids))
