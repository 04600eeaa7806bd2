"""The aggregator's life-cycle steps, as a mixin of
:class:`cometh.fusion.aggregator.Aggregator`: births from the detections no body claimed,
confirmation, deletion after the coast timeout (a confirmed body leaves its signature in
the gallery), re-identification of newly confirmed bodies, and the merge of duplicate
bodies on one person (the elder kept, unless one device saw the two apart lately). The
state these steps change is the aggregator's own (its tracks and their states, the next
id, the poses); they run inside ``Aggregator.step`` only.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from cometh.fusion.births import births
from cometh.fusion.config import FusionConfig
from cometh.fusion.gallery import LostTrack
from cometh.fusion.identity import IdentityKeeper
from cometh.fusion.kernels import mean_distances
from cometh.fusion.preprocess import Observations
from cometh.fusion.surface import SurfaceDepth
from cometh.fusion.track import BodyStates, Track, TrackStatus
from cometh.layouts import Layout
from cometh.model import BodyModel, LandmarkSet
from cometh.model.batch import fk_batch

if TYPE_CHECKING:
    from cometh.fusion.aggregator import AggregatorStats

__all__ = ["LifeCycleSteps"]

log = logging.getLogger("cometh.fusion")


class LifeCycleSteps:
    """The life-cycle steps of the aggregator (module docstring); the attributes are the
    aggregator's."""

    config: FusionConfig
    stats: AggregatorStats
    _tracks: list[Track]
    _states: BodyStates
    _poses: NDArray[np.float64]
    _next_id: int
    _template: BodyModel
    _lset: LandmarkSet
    _layout_int: Layout
    _identity: IdentityKeeper
    _apart: dict[frozenset[int], float]
    _names: tuple[str, ...]

    _bone_lengths: Callable[[BodyModel], NDArray[np.float64]]
    _lost_entry: Callable[[Track, float], LostTrack]  # identity steps
    _reidentify: Callable[[Track, list[Track], float], Track | None]  # identity steps

    def _create_tracks(self, obs: Observations, leftovers: list[int], t: float) -> None:
        """Register the bodies the leftover detections start (:func:`births`)."""
        cfg = self.config
        born = births(obs, leftovers, self._template, self._lset, self._layout_int, cfg)
        self.stats.failed_fits += born.failed
        for new in born.bodies:
            observed = np.where(new.seen, t, -np.inf)
            self._states.append(new.q, new.kalman.x, new.kalman.P, observed, new.body.placements_m)
            tr = Track(
                id=self._next_id, body=new.body, calibration=new.calibration, t_s=t,
                born_s=t, last_seen_s=t, bone_lengths_m=self._bone_lengths(new.body),
                surface=SurfaceDepth(len(self._names), cfg.surface_prior_sd,
                                     cfg.surface_keypoint_sd, cfg.surface_noise_m),
            )  # fmt: skip
            if self.config.confirm_hits <= 1:
                tr.status = TrackStatus.CONFIRMED
            self._next_id += 1
            self._tracks.append(tr)
            self.stats.bodies_created += 1
            log.debug("body %d born at %.3f from %d detection(s)", tr.id, t, new.detections)

    def _life_cycle(self, t: float) -> None:
        cfg = self.config
        tracks = self._tracks
        keep = []
        confirmed_now = []
        for i, tr in enumerate(tracks):
            if (
                tr.status is TrackStatus.TENTATIVE
                and tr.hits >= cfg.confirm_hits
                and (len(tr.seen_by) >= 2 or tr.contradictions <= cfg.ghost_ratio * tr.support)
            ):
                tr.status = TrackStatus.CONFIRMED
                tr.reid_until_s = t + cfg.reid_grace_s
                confirmed_now.append(i)
            timeout = (
                cfg.coast_timeout_s
                if tr.status is TrackStatus.CONFIRMED
                else cfg.tentative_timeout_s
            )
            if tr.unseen_for(t) > timeout:
                self.stats.bodies_deleted += 1
                log.debug("body %d deleted at %.3f (unseen %.2f s)", tr.id, t, tr.unseen_for(t))
                if tr.status is TrackStatus.CONFIRMED and (
                    tr.last_seen_s - tr.born_s >= cfg.reid_min_tracked_s
                ):  # a short-lived body (a ghost, a stray view) leaves no signature
                    self._identity.lose(self._lost_entry(tr, t), tr.calibration)
                continue
            keep.append(i)
        self._identity.expire(t)
        retry = [i for i in keep if tracks[i].reid_until_s >= t and i not in confirmed_now
                 and (tracks[i].hold_until_s >= t or (tracks[i].hits + tracks[i].id) % 5 == 0)
                 ]  # fmt: skip
        for i in confirmed_now + retry:
            if i in keep:
                gone = self._reidentify(tracks[i], [tracks[k] for k in keep], t)
                if gone is not None:
                    keep.remove(tracks.index(gone))
        # Two bodies on one person: keep the elder (confirmed first, then older).
        keep.sort(key=lambda i: (tracks[i].status is not TrackStatus.CONFIRMED,
                                 tracks[i].born_s, tracks[i].id))  # fmt: skip
        st = self._states
        poses = fk_batch(
            [tracks[i].body for i in keep], st.q[keep], self._lset, placements_m=st.placed_m[keep]
        ).positions_m
        # Mean keypoint distance between every two bodies, then the elder-first sweep;
        # bodies a device saw apart lately are two people however close.
        close = (mean_distances(poses) < cfg.duplicate_merge_m).tolist()
        recent = t - cfg.duplicate_apart_s
        ids = [tracks[i].id for i in keep]
        alive: list[int] = []
        for a in range(len(keep)):
            if any(
                close[b][a] and self._apart.get(frozenset((ids[a], ids[b])), -np.inf) < recent
                for b in alive
            ):
                self.stats.bodies_deleted += 1
                log.debug("body %d merged into an elder duplicate", tracks[keep[a]].id)
            else:
                alive.append(a)
        alive.sort(key=lambda a: tracks[keep[a]].id)
        rows = [keep[a] for a in alive]
        if rows != list(range(len(tracks))):
            self._tracks = [tracks[i] for i in rows]
            st.take(rows)
        self._poses = poses[alive]
