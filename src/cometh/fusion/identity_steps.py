"""The aggregator's identity steps (docs/fusion.md "Identities"), as a mixin of
:class:`cometh.fusion.aggregator.Aggregator`: which detections are ambiguous, which bodies
one device saw apart, when a camera that should see a body misses it, the per-tick
evidence and encounter decisions, and re-identification against the gallery of lost
bodies (:mod:`cometh.fusion.identity`, :mod:`cometh.fusion.encounters`,
:mod:`cometh.fusion.gallery`). The state these steps change is the aggregator's own
(its tracks, ``_identity`` and ``_apart``); they run inside ``Aggregator.step`` only.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from cometh.fusion.config import FusionConfig
from cometh.fusion.encounters import Encounter, decide, identity_costs
from cometh.fusion.gallery import Gallery, LostTrack
from cometh.fusion.geometry import in_view
from cometh.fusion.identity import IdentityKeeper, signature_of
from cometh.fusion.outliers import BoneSet
from cometh.fusion.track import Track, TrackStatus
from cometh.io import Rig
from cometh.layouts import Layout

if TYPE_CHECKING:
    from cometh.fusion.aggregator import AggregatorStats

__all__ = ["IdentitySteps"]

log = logging.getLogger("cometh.fusion")


class IdentitySteps:
    """The identity steps of the aggregator (module docstring); the attributes are the
    aggregator's."""

    config: FusionConfig
    rig: Rig | None
    stats: AggregatorStats
    _tracks: list[Track]
    _poses: NDArray[np.float64]
    _names: tuple[str, ...]
    _hip_cols: tuple[NDArray[np.intp], int] | None
    _identity: IdentityKeeper
    _apart: dict[frozenset[int], float]
    _bones: BoneSet
    _signature_names: tuple[str, ...]
    _layout_int: Layout
    _rescale: Callable[[Track], None]

    def _ambiguous(self, cost: NDArray[np.float64], body_of: list[int]) -> set[int]:
        """The bodies given a detection that costs within ``ambiguity_margin_m`` as much
        for another body (it adds nothing to their identity evidence)."""
        bj = np.asarray(body_of)
        used = np.flatnonzero(bj >= 0)
        if cost.shape[0] < 2 or not used.size:
            return set()
        c = cost[:, used].copy()
        cols = np.arange(used.size)
        own = c[bj[used], cols]
        c[bj[used], cols] = np.inf
        near = c.min(axis=0) - own < self.config.ambiguity_margin_m
        return set(bj[used][near].tolist())

    def _seen_apart(
        self, body_of: list[int], group: NDArray[np.int64], t: float, poses: NDArray[np.float64]
    ) -> None:
        """Record the pairs of bodies (predicted ``poses`` (B, N, 3)) within 1.5 m of each
        other that one device's message saw apart at ``t``."""
        n_b = poses.shape[0]
        if n_b < 2:
            return
        xy = self._centroids(poses)
        d2 = ((xy[:, None] - xy[None]) ** 2).sum(axis=-1)
        near = np.argwhere(np.triu(d2 < 1.5**2, 1)).tolist()
        if not near:
            return
        by_device: dict[int, set[int]] = {}
        for g, b in zip(group.tolist(), body_of, strict=True):
            if b >= 0:
                by_device.setdefault(g, set()).add(b)
        for a, b in near:
            if any(a in s and b in s for s in by_device.values()):
                self._apart[frozenset((self._tracks[a].id, self._tracks[b].id))] = t
        if len(self._apart) > 4 * len(self._tracks) ** 2 + 16:  # bounded: forget stale pairs
            horizon = t - self.config.duplicate_apart_s
            self._apart = {k: v for k, v in self._apart.items() if v >= horizon}

    def _missed(self, b: int, tr: Track, devices: set[str], preds: NDArray[np.float64]) -> None:
        """A confirmed body without a detection: note when a device that sent a message
        should have seen it (its centre in the view, no other body within 0.4 m of the
        line of sight in front of it) and did not — the start of its vanishing."""
        if tr.missed_in_view_s < np.inf:
            return
        ok = np.isfinite(preds[b]).all(axis=1)
        if not ok.any():
            return
        centre = preds[b][ok].mean(axis=0)
        others = np.array([p[f].mean(axis=0) for k, p in enumerate(preds)
                           if k != b and (f := np.isfinite(p).all(axis=1)).any()])  # fmt: skip
        for dev_id in devices:
            dev = self.rig.get(dev_id) if self.rig is not None else None
            if dev is None or not in_view(dev, centre, self.config.range_scale):
                continue
            if len(others):  # an occluder: a body nearer the camera, close to the ray
                ray = centre - dev.position_m
                depth = ray @ ray
                s = np.clip((others - dev.position_m) @ ray / depth, 0.0, 1.0)
                gap = np.linalg.norm(dev.position_m + s[:, None] * ray - others, axis=1)
                if np.any((s < 0.95) & (gap < 0.4)):
                    continue
            tr.missed_in_view_s = tr.last_seen_s
            return

    def _centroids(self, poses: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """(B, 2) horizontal pelvis centres of ``poses`` (B, N, 3), by default the tracks'
        poses (mean of the hips, or of every landmark when the layout has no hips)."""
        poses = self._poses if poses is None else poses
        names = self._names
        if self._hip_cols is None or self._hip_cols[1] != len(names):
            hips = [names.index(n) for n in ("left_hip", "right_hip") if n in names]
            cols = hips if len(hips) == 2 else list(range(len(names)))
            self._hip_cols = (np.array(cols, dtype=np.intp), len(names))
        return np.asarray(poses[:, self._hip_cols[0], :2].mean(axis=1), dtype=float)

    def _identities(self, t: float) -> None:
        """Evidence, encounters and their decisions (:mod:`cometh.fusion.identity`)."""
        cfg = self.config
        tracks = self._tracks
        xy = self._centroids()
        rows = [i for i, tr in enumerate(tracks)
                if tr.status is TrackStatus.CONFIRMED and np.isfinite(xy[i]).all()]  # fmt: skip
        nan = np.full(len(self._bones.a), np.nan)
        for i in rows:
            tr = tracks[i]
            if tr.last_seen_s == t:
                lengths = nan if tr.tick_lengths_m is None else tr.tick_lengths_m
                tr.trail = tr.trail.append(t, xy[i], lengths, cfg.evidence_window)
        if len(rows) < 2 and not self._identity.encounters:
            return
        trails = {tracks[i].id: tracks[i].trail for i in rows}
        self._identity.track_encounters(
            t, [tracks[i].id for i in rows], xy[rows], trails, cfg.encounter_m,
            1.25 * cfg.encounter_m,
        )  # fmt: skip
        for enc in self._identity.due(t, cfg.encounter_settle_s, cfg.encounter_max_s):
            # A long encounter (walking side by side, working together) extrapolates
            # motion too far to tell anything: it is dropped undecided, as are groups.
            if enc.close_s - enc.start_s < cfg.encounter_max_s and len(enc.members) == 2:
                self._decide(enc, t)
            else:
                log.debug("encounter of %s (%.2f-%.2f s) left undecided", sorted(enc.members),
                          enc.start_s, enc.close_s)  # fmt: skip

    def _decide(self, enc: Encounter, t: float) -> None:
        """Give each member of a finished encounter the id its evidence fits best."""
        by_id = {tr.id: tr for tr in self._tracks if tr.status is TrackStatus.CONFIRMED}
        members, before, after = [], [], []
        for m in sorted(enc.members):
            tr = by_id.get(m)
            ev = tr.trail.evidence(since_s=enc.close_s) if tr is not None else None
            if tr is not None and ev is not None and m in enc.before:
                members.append(tr)
                before.append(enc.before[m])
                after.append(ev)
        if len(members) < 2:
            return
        self.stats.encounters_decided += 1
        choice = decide(identity_costs(before, after), self.config.encounter_margin)
        if not choice.swapped:
            return
        ids = [tr.id for tr in members]
        calibrations = [tr.calibration for tr in members]
        surfaces = [tr.surface for tr in members]
        for i, j in enumerate(choice.assignment):  # id of row i to the track of column j
            tr = members[j]
            tr.id, tr.calibration, tr.scale_version = ids[i], calibrations[i], ()
            tr.surface = surfaces[i]
            self._rescale(tr)
        self.stats.ids_exchanged += 1
        log.info("ids %s re-assigned to %s at %.3f s after their encounter (cost %.1f -> %.1f)",
                 ids, [ids[i] for i in np.argsort(choice.assignment)], t, choice.kept_cost,
                 choice.cost)  # fmt: skip

    def _lost_entry(self, tr: Track, t: float) -> LostTrack:
        """The gallery entry of a confirmed body deleted at ``t``."""
        ev = tr.trail.evidence()
        xy = ev.xy_m if ev is not None else (tr.trail.xy_m[-1] if len(tr.trail.t_s) else
                                             np.zeros(2))  # fmt: skip
        v = ev.v_mps if ev is not None else np.zeros(2)
        return LostTrack(
            tr.id, signature_of(tr.calibration, self._signature_names, tr.trail.descriptor),
            np.array([xy[0], xy[1], 0.0]), np.array([v[0], v[1], 0.0]), t,
            min(tr.last_seen_s, t), tr.last_devices,
        )  # fmt: skip

    def _reidentify(self, tr: Track, alive: list[Track], t: float) -> Track | None:
        """Give a newly confirmed body the id of the one lost or coasting body it matches
        (module :mod:`cometh.fusion.identity`); returns the coasting body it replaces."""
        cfg = self.config
        # Every confirmed body not seen this tick competes (so that a re-birth of a body
        # that is still being lost cannot take a gallery id); only one unseen for
        # reid_coast_s can hand its id over, a match to a more recent one waits.
        coasting = {o.id: o for o in alive if o is not tr and o.status is TrackStatus.CONFIRMED
                    and o.unseen_for(t) > 0 and len(o.trail.t_s)}  # fmt: skip
        if not len(self._identity.gallery) and not coasting:
            tr.reid_until_s = -np.inf
            return None
        row = self._tracks.index(tr)
        xy = tr.trail.xy_m[-1] if len(tr.trail.t_s) else (
            self._centroids()[row] if row < len(self._poses) else np.full(2, np.nan))  # fmt: skip
        if not np.isfinite(xy).all():
            tr.reid_until_s = -np.inf
            return None
        sig = signature_of(tr.calibration, self._signature_names, tr.trail.descriptor)
        # Shape alone tells similar people apart poorly: without appearance, a lost body
        # must fit more tightly, and is not given to a body born beside a tracked one
        # (more likely that one's person, re-born after a confusion, than a return).
        g = self._identity.gallery
        shape_gate = g.shape_gate if sig.descriptor is not None else cfg.reid_shape_gate
        pool = Gallery(g.window_s, g.walk_speed_mps, g.position_slack_m, shape_gate,
                       g.ambiguity_ratio, cfg.reid_descriptor_gate, g.score_floor)  # fmt: skip
        crowded = sig.descriptor is None and any(
            o is not tr and o.status is TrackStatus.CONFIRMED and o.id not in coasting
            and len(o.trail.t_s) and np.hypot(*(o.trail.xy_m[-1] - xy)) < cfg.reid_crowd_m
            for o in alive
        )  # fmt: skip
        if not crowded:
            for e in g.entries:
                pool.add(e)
        for o in coasting.values():
            pool.add(self._lost_entry(o, t))
        found = pool.match(sig, np.array([xy[0], xy[1], 0.0]), t)
        log.debug("body %d at %.3f s: re-identification %s %s", tr.id, t, found.reason,
                  found.candidates)  # fmt: skip
        if found.id is None:
            if found.reason not in ("ambiguous", "shape"):  # more samples may settle these
                tr.reid_until_s = tr.hold_until_s = -np.inf
            elif tr.hold_until_s == -np.inf and tr.hits <= cfg.confirm_hits + 1:
                tr.hold_until_s = t + cfg.reid_hold_s  # not output while it may still be
            return None  # someone who came back
        old = coasting.get(found.id)
        if old is not None and old.unseen_for(t) < cfg.reid_coast_s:
            return None  # it may still be that body's own detections: decide later
        with np.errstate(all="ignore"):
            spread = float(np.nanmedian(sig.sd_m / sig.lengths_m)) if np.isfinite(
                sig.sd_m).any() else np.inf  # fmt: skip
        others = len(g) > 1 or any(
            o is not tr and o.status is TrackStatus.CONFIRMED for o in alive
        )  # someone else it could be
        if old is None and sig.descriptor is None and others and not spread <= cfg.reid_precision:
            return None  # its own proportions are too few samples yet: try again later
        tr.reid_until_s = tr.hold_until_s = -np.inf
        if old is not None:  # the coasting body was this person: it hands over
            calibration = old.calibration
            self.stats.bodies_handed_over += 1
            self.stats.bodies_deleted += 1
        else:
            _, calibration = self._identity.take(found.id)
            self.stats.bodies_reidentified += 1
        log.info("body %d at %.3f s is body %d again (%s)", tr.id, t, found.id,
                 "coasting" if old is not None else "lost")  # fmt: skip
        tr.id, tr.calibration, tr.scale_version = (
            found.id,
            calibration.with_layout(self._layout_int),
            (),
        )
        self._rescale(tr)
        return old
