"""What one aggregator tick may change, taken before it and put back if the tick fails
(``Aggregator.step``): the body states, the tracks and their fields, each body model's
geometry, the next id, the poses, the seen-apart pairs and the identity bookkeeping.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from cometh.fusion.identity import IdentityKeeper
from cometh.fusion.track import BodyStates, Track

if TYPE_CHECKING:
    from cometh.fusion.aggregator import Aggregator

__all__ = ["TickSnapshot"]


@dataclass
class TickSnapshot:
    """What a tick may change, taken before it, to put back if it fails."""

    states: BodyStates
    tracks: list[Track]
    copies: list[dict[str, Any]]
    geometry: list[tuple[float, dict[str, float], dict[str, float]]]
    next_id: int
    poses: NDArray[np.float64]
    apart: dict[frozenset[int], float]
    identity: IdentityKeeper

    @classmethod
    def take(cls, agg: Aggregator) -> TickSnapshot:
        st = agg._states
        states = BodyStates(
            st.q.copy(), st.kf_x.copy(), st.kf_P.copy(), st.active.copy(),
            st.observed_s.copy(), st.placed_m.copy(), st.rejected.copy(),
        )  # fmt: skip
        copies = []
        for tr in agg._tracks:  # the fields: cheaper than copy.copy
            c = tr.__dict__.copy()
            c["seen_by"] = set(tr.seen_by)
            copies.append(c)
        geometry = [
            (tr.body.height_m, tr.body.segment_scales, tr.body.proportions) for tr in agg._tracks
        ]
        return cls(states, list(agg._tracks), copies, geometry, agg._next_id, agg._poses,
                   dict(agg._apart), agg._identity.copy())  # fmt: skip

    def restore(self, agg: Aggregator) -> None:
        agg._states = self.states
        for tr, c, (h, scales, props) in zip(self.tracks, self.copies, self.geometry,
                                             strict=True):  # fmt: skip
            tr.__dict__.update(c)
            body = tr.body
            if body.height_m != h or body.segment_scales != scales or body.proportions != props:
                body.set_geometry(h, scales, {**{k: 1.0 for k in body.proportions}, **props})
        agg._tracks = self.tracks
        agg._next_id = self.next_id
        agg._poses = self.poses
        agg._apart = self.apart
        agg._identity = self.identity
