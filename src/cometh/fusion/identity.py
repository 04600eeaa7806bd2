"""Identities that hold: the aggregator's bookkeeping of who is who.

Three mechanisms on top of the per-tick association (:mod:`cometh.fusion.association`):

- **evidence**: every confirmed body keeps its last ``evidence_window`` samples of
  position (pelvis centre, horizontal), bone lengths measured on its fused detections
  and appearance (:class:`Trail`, on the track); detections that fit two nearby bodies
  about equally well add none;
- **encounters**: bodies whose pelvis centres come within ``encounter_m`` open an
  :class:`~cometh.fusion.encounters.Encounter`; once they have been apart for
  ``encounter_settle_s``, the evidence from before and after decides which track carries
  which id, undoing a swap made while they were close;
- **re-identification**: a confirmed body deleted after ``coast_timeout_s`` unseen leaves
  its signature (calibrated proportions with their uncertainty, last position, time,
  devices) in a :class:`~cometh.fusion.gallery.Gallery` for ``reid_window_s``; a new body
  that, when it is confirmed, matches exactly one entry — or one confirmed body that has
  been coasting unseen for ``reid_coast_s`` — takes that id.

:class:`IdentityKeeper` holds the encounters and the gallery; the aggregator calls it in
its ``step`` and snapshots it (:meth:`IdentityKeeper.copy`) with the rest of a tick.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from cometh.fusion.encounters import MAX_GROUP, Encounter, Evidence, summarise
from cometh.fusion.gallery import Gallery, LostTrack, Signature
from cometh.model.calibration import BodyCalibrator

__all__ = ["IdentityKeeper", "Trail", "signature_of"]

_MAD_TO_SD = 1.4826
_MIN_REL_SD = 0.03  # a proportion's relative spread is never taken below this


@dataclass(frozen=True)
class Trail:
    """A body's last samples of identity evidence: ``samples`` (W, 3 + P), each row the
    time (s), the horizontal pelvis position (m) and P bone lengths (m, NaN: not
    measured), oldest first; and the running unit appearance ``descriptor`` (D,) or
    ``None``. The array is replaced, never changed in place, so a shallow copy of a track
    is a snapshot."""

    samples: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    descriptor: NDArray[np.float64] | None = None

    @property
    def t_s(self) -> NDArray[np.float64]:
        return self.samples[:, 0]

    @property
    def xy_m(self) -> NDArray[np.float64]:
        return self.samples[:, 1:3]

    @property
    def lengths_m(self) -> NDArray[np.float64]:
        return self.samples[:, 3:]

    def append(
        self, t_s: float, xy_m: NDArray[np.float64], lengths_m: NDArray[np.float64], window: int
    ) -> Trail:
        """The trail with one more sample, the oldest beyond ``window`` dropped."""
        old = self.samples
        row = np.empty((1, 3 + lengths_m.shape[0]))
        row[0, 0], row[0, 1:3], row[0, 3:] = t_s, xy_m, lengths_m
        if old.shape[1] != row.shape[1]:  # a new layout: earlier lengths are unknown
            widened = np.full((old.shape[0], row.shape[1]), np.nan)
            widened[:, :3] = old[:, :3]
            old = widened
        keep = old[-(window - 1) :] if window > 1 else old[:0]
        return Trail(np.concatenate([keep, row]), self.descriptor)

    def evidence(self, since_s: float = -np.inf, until_s: float = np.inf) -> Evidence | None:
        return summarise(self.t_s, self.xy_m, self.lengths_m, self.descriptor, since_s, until_s)


def signature_of(
    calibration: BodyCalibrator, names: tuple[str, ...], descriptor: NDArray[np.float64] | None
) -> Signature:
    """A body's shape signature: per proportion of ``names``, the median of its
    calibration samples (stature-equivalents ``r = L / u``, m) and the standard error
    ``max(1.4826·MAD, 0.03·r) / √(n/3)`` (about one independent sample in three), NaN
    for proportions not measured."""
    held = set(calibration.proportions)
    med = np.full(len(names), np.nan)
    se = np.full(len(names), np.nan)
    for i, name in enumerate(names):
        if name not in held:
            continue
        r = calibration.samples(name)
        r = r[np.isfinite(r)]
        if len(r) < 2:
            continue
        m = float(np.median(r))
        spread = max(_MAD_TO_SD * float(np.median(np.abs(r - m))), _MIN_REL_SD * m)
        med[i], se[i] = m, spread / np.sqrt(max(len(r) / 3.0, 1.0))
    return Signature(med, se, descriptor)


@dataclass
class IdentityKeeper:
    """The encounters in progress and the gallery of lost bodies (module docstring)."""

    gallery: Gallery
    encounters: list[Encounter] = field(default_factory=list)
    calibrations: dict[int, BodyCalibrator] = field(default_factory=dict)
    """The calibration of each body in the gallery (it goes with the id it gives back)."""
    tainted: frozenset[frozenset[int]] = frozenset()
    """Pairs whose encounter outlasted its limit: no new encounter opens between them
    (its "before" would be taken while they are still close) until they separate."""

    def copy(self) -> IdentityKeeper:
        """A snapshot (the gallery's entries are immutable; the containers are copied)."""
        g = self.gallery
        twin = Gallery(g.window_s, g.walk_speed_mps, g.position_slack_m, g.shape_gate,
                       g.ambiguity_ratio, g.descriptor_gate, g.score_floor)  # fmt: skip
        for e in g.entries:
            twin.add(e)
        return IdentityKeeper(twin, list(self.encounters), dict(self.calibrations), self.tainted)

    def track_encounters(
        self,
        t_s: float,
        ids: list[int],
        xy_m: NDArray[np.float64],
        trails: dict[int, Trail],
        encounter_m: float,
        release_m: float,
    ) -> list[int]:
        """Open, grow and extend the encounters of the confirmed bodies ``ids`` at
        horizontal positions ``xy_m`` (B, 2); returns the ids close to another now."""
        n = len(ids)
        if n >= 2:
            d = np.linalg.norm(xy_m[:, None] - xy_m[None], axis=-1)
        else:
            d = np.zeros((n, n))
        close_now: set[int] = set()
        near_now: set[int] = set()
        upper = np.triu(np.ones((n, n), dtype=bool), 1)
        near_pairs = set()
        for a, b in np.argwhere(upper & (d < release_m)).tolist():
            near_now |= {ids[a], ids[b]}
            pair = frozenset((ids[a], ids[b]))
            near_pairs.add(pair)
            if d[a, b] < encounter_m and pair not in self.tainted:
                close_now |= {ids[a], ids[b]}
                self._join(t_s, ids[a], ids[b], trails)
        if self.tainted:  # pairs that separated may open encounters again
            self.tainted = frozenset(p for p in self.tainted if p in near_pairs)
        alive = set(ids)
        out = []
        for enc in self.encounters:
            members = enc.members & alive
            still = bool(members & near_now) and _any_pair_near(members, ids, d, release_m)
            out.append(replace(enc, members=members, close_s=t_s if still else enc.close_s))
        self.encounters = [e for e in out if len(e.members) >= 2]
        return sorted(close_now)

    def _join(self, t_s: float, a: int, b: int, trails: dict[int, Trail]) -> None:
        """Put bodies ``a`` and ``b`` in one encounter (merging the ones they are in)."""
        hit = [e for e in self.encounters if a in e.members or b in e.members]
        if len(hit) == 1 and {a, b} <= hit[0].members:
            return
        members = frozenset({a, b}.union(*(e.members for e in hit)))
        if len(members) > MAX_GROUP:  # too many to decide jointly: keep the groups apart
            return
        before: dict[int, Evidence] = {}
        for e in hit:
            before.update(e.before)
        start = min([t_s, *(e.start_s for e in hit)])
        for m in members - before.keys():
            ev = trails[m].evidence(until_s=t_s) if m in trails else None
            if ev is not None:
                before[m] = ev
        self.encounters = [e for e in self.encounters if e not in hit]
        self.encounters.append(Encounter(members, start, t_s, before))

    def due(self, t_s: float, settle_s: float, max_s: float) -> list[Encounter]:
        """Remove and return the encounters to decide now: apart for ``settle_s``, or
        lasting longer than ``max_s``."""
        ready = [e for e in self.encounters
                 if t_s - e.close_s >= settle_s or t_s - e.start_s >= max_s]  # fmt: skip
        self.encounters = [e for e in self.encounters if e not in ready]
        for e in ready:
            if t_s - e.close_s < settle_s:  # cut off while still close
                m = sorted(e.members)
                self.tainted = self.tainted | {frozenset((a, b)) for a in m for b in m if a < b}
        return ready

    def lose(self, entry: LostTrack, calibration: BodyCalibrator) -> None:
        """Keep a deleted body's signature and calibration (replacing an older entry of
        its id); it leaves its encounters."""
        if any(e.id == entry.id for e in self.gallery.entries):
            self.gallery.take(entry.id)
        self.gallery.add(entry)
        self.calibrations[entry.id] = calibration
        self.encounters = [replace(e, members=e.members - {entry.id}) for e in self.encounters]

    def take(self, id: int) -> tuple[LostTrack, BodyCalibrator]:
        """Remove a gallery entry (its id is in use again) with its calibration."""
        return self.gallery.take(id), self.calibrations.pop(id)

    def expire(self, t_s: float) -> None:
        """Forget the gallery entries older than its window."""
        if len(self.gallery):
            for i in self.gallery.expire(t_s):
                self.calibrations.pop(i, None)


def _any_pair_near(
    members: frozenset[int], ids: list[int], d: NDArray[np.float64], release_m: float
) -> bool:
    rows = [i for i, x in enumerate(ids) if x in members]
    return any(d[a, b] < release_m for a in rows for b in rows if a < b)
