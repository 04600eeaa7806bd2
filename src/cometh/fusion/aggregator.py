"""The COMETH aggregator (paper section 3): the one stateful object of the fuser.

``Aggregator.add`` validates and queues device messages in any order; ``Aggregator.step``
fuses what is synchronised at a tick and is the only method that changes the tracks:

1. synchronise (window Δ) and pre-process (range, confidence, minimum keypoints);
2. predict every body to the tick (Kalman, real dt) and compute its forward kinematics;
3. associate each device's detections to bodies (Hungarian on κ₂, gated); leftover
   detections of several devices that agree form one new body;
4. per body: undo left/right swaps, remove outlier keypoints, update stature and bone
   scales, fit the multi-source QP IK, correct the Kalman filter with the fit;
5. life cycle (confirm, coast, delete, merge duplicates) and output by forward kinematics.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cometh.errors import CometError, ConfigError, ModelError
from cometh.fusion.births import births
from cometh.fusion.config import FusionConfig
from cometh.fusion.geometry import in_view
from cometh.fusion.ik import solve_ik_batch
from cometh.fusion.kernels import (
    assign_by_group,
    ca_predict,
    correct_states,
    kappa2_cost,
    mean_distances,
)
from cometh.fusion.merge import merge_detections
from cometh.fusion.outliers import BoneSet
from cometh.fusion.preprocess import Observations, message_problem, preprocess_messages
from cometh.fusion.swap import swap_permutations
from cometh.fusion.sync import MeasurementQueue, SyncStats
from cometh.fusion.track import BodyStates, Track, TrackStatus
from cometh.fusion.warmup import warm_up
from cometh.io import Body, Frame, Message, Rig, coerce_rig, parse_message
from cometh.layouts import Layout, get_layout
from cometh.model import BodyModel, LandmarkSet
from cometh.model.batch import KinematicsBatch, fk_batch, integrate_batch

__all__ = ["Aggregator", "AggregatorStats"]

log = logging.getLogger("cometh.fusion")
_REF_DT = 1.0 / 30.0


@dataclass
class AggregatorStats:
    """Counters of everything the aggregator accepted, rejected or did."""

    messages: int = 0
    rejected: int = 0
    detections_used: int = 0
    detections_dropped: int = 0
    keypoints_removed: int = 0
    swaps_corrected: int = 0
    bodies_created: int = 0
    bodies_deleted: int = 0
    ticks: int = 0
    sync: SyncStats = field(default_factory=SyncStats)


class Aggregator:
    """Fuse device messages into tracked bodies.

    Args:
        rig: path to ``rig.json``, its parsed dict, a :class:`Rig`, or ``None`` (then any
            device id is accepted and no range filter or distance weighting is applied).
        config: a :class:`FusionConfig`, a dict of its fields, or ``None`` for defaults.
    """

    def __init__(
        self,
        rig: Rig | str | Path | Mapping[str, Any] | None = None,
        config: FusionConfig | Mapping[str, Any] | None = None,
    ) -> None:
        if config is None:
            self.config = FusionConfig()
        elif isinstance(config, FusionConfig):
            self.config = config
        elif isinstance(config, Mapping):
            self.config = FusionConfig.from_dict(dict(config))
        else:
            raise ConfigError(
                f"config must be a FusionConfig or a dict, got {type(config).__name__}"
            )
        self.rig = coerce_rig(rig)
        self.out_layout: Layout = get_layout(self.config.layout)
        self.stats = AggregatorStats()
        self._queue = MeasurementQueue(self.config.sync_window_s, self.config.queue_size)
        self.stats.sync = self._queue.stats
        self._tracks: list[Track] = []
        self._next_id = 1
        self._t: float | None = None
        self._last_frame = Frame(float("nan"), self.out_layout.name, [])
        self._template = BodyModel(self.config.default_height_m)
        self._names: tuple[str, ...] = ()
        self._maps: dict[str, NDArray[np.intp]] = {}
        self._unknown_devices: set[str] = set()
        self._extend_names(self.out_layout)
        self._states = BodyStates.empty(self._template, len(self._names))
        self._poses = np.zeros((0, len(self._names), 3))  # landmarks of each track's row
        if self.config.warm_up:
            warm_up(self.config, self._template)

    # ------------------------------------------------------------------ internals
    def _extend_names(self, layout: Layout) -> None:
        new = [n for n in layout.keypoints if n not in self._names]
        if new or layout.name not in self._maps:
            self._names = self._names + tuple(new)
            self._lset: LandmarkSet = self._template.landmark_set(list(self._names))
            self._layout_int = Layout("_internal", self._names, ())
            idx = {n: i for i, n in enumerate(self._names)}
            for name in [*self._maps, layout.name]:
                self._maps[name] = np.array([idx[n] for n in get_layout(name).keypoints])
            self._out_idx = self._maps[self.out_layout.name]
            # The model's rigid bones between internal landmarks, lengths per metre of
            # stature (scaled by each body's height when used).
            self._bones = BoneSet.build(
                [
                    (idx[a], idx[b], b_def.proportion)
                    for b_def in self._template.definition.bones
                    for a, b in b_def.pairs
                    if a in idx and b in idx
                ],
                len(self._names),
            )
            if hasattr(self, "_states"):  # observation times follow the new index space
                self._states.add_keypoints(len(new))

    @property
    def tracks(self) -> list[Track]:
        """The current tracks (read-only use)."""
        return list(self._tracks)

    # --------------------------------------------------------------------- input
    def add(self, message: Message | Mapping[str, Any]) -> bool:
        """Validate and queue one device message (any arrival order).

        Returns False, with a logged reason, for a message that cannot be used:
        malformed, unknown layout or device, a clock jump, or already too old.
        """
        self.stats.messages += 1
        try:
            msg = message if isinstance(message, Message) else parse_message(dict(message))
        except (CometError, TypeError, ValueError) as exc:
            return self._reject(f"malformed message: {exc}")
        if not isinstance(msg, Message) or not math.isfinite(msg.timestamp):
            return self._reject("not a message with a finite timestamp")
        problem = message_problem(msg)
        if problem:
            return self._reject(f"message of {msg.device!r} at {msg.timestamp}: {problem}")
        if self.rig is not None and self.rig.get(msg.device) is None:
            if msg.device not in self._unknown_devices:
                self._unknown_devices.add(msg.device)
                log.warning("unknown device %r (rig has %s): its messages are dropped",
                            msg.device, ", ".join(self.rig.ids()))  # fmt: skip
            self.stats.rejected += 1
            return False
        if self._t is not None:
            if abs(msg.timestamp - self._t) > self.config.max_clock_jump_s:
                return self._reject(
                    f"timestamp {msg.timestamp:.3f} of {msg.device} is a clock jump from "
                    f"the stream time {self._t:.3f}"
                )
            if msg.timestamp <= self._t - self.config.sync_window_s:
                self._queue.stats.late += 1
                self.stats.rejected += 1
                return False
        layout = get_layout(msg.layout)
        if layout.name not in self._maps:
            self._extend_names(layout)
        return self._queue.push(msg)

    def _reject(self, reason: str) -> bool:
        self.stats.rejected += 1
        log.warning("message rejected: %s", reason)
        return False

    # ---------------------------------------------------------------------- step
    def step(self, t: float) -> Frame:
        """Fuse what is synchronised at time ``t`` (s) and return the bodies at ``t``.

        A tick at or before the previous one changes nothing and returns the previous
        frame (logged).
        """
        if not math.isfinite(t):
            log.warning("step(%r) ignored: time must be finite", t)
            return self._last_frame
        if self._t is not None and t <= self._t:
            log.warning("step(%.3f) ignored: not after the previous tick %.3f", t, self._t)
            return self._last_frame
        self._t = t
        self.stats.ticks += 1
        cfg = self.config
        ready = self._queue.pop_ready(t)
        n_int = len(self._names)
        devs = [self.rig.get(m.device) if self.rig is not None else None for m in ready]
        maps = [self._maps[m.layout] for m in ready]
        obs = preprocess_messages(ready, devs, cfg, maps, n_int)
        self.stats.detections_dropped += obs.dropped
        for tr in self._tracks:  # new statures take effect before the prediction
            if (tr.hits <= 5 or tr.hits % 30 == 0) and tr.rescaled_at != tr.hits:
                tr.rescaled_at = tr.hits  # an unseen body's window has not changed since
                self._rescale(tr)
        kin = self._predict(t)
        cost = np.zeros((len(self._tracks), len(obs.devices)))
        assigned: dict[int, list[int]] = {}
        leftovers: list[int] = []
        if self._tracks and obs.devices:
            # κ₂ cost, the minimum with the whole-skeleton swap (which must not break
            # association): association_cost, compiled.
            full = swap_permutations(self._names).get("full")
            perm = np.zeros(0, dtype=np.int64) if full is None else full.astype(np.int64)
            cost = kappa2_cost(obs.keypoints_m, kin.positions_m, perm)
            # Each device's detections to the bodies (Hungarian, gated): assign() per device.
            devices = {d: i for i, d in enumerate(sorted(set(obs.devices)))}
            group = np.array([devices[d] for d in obs.devices], dtype=np.int64)
            body_of = assign_by_group(cost, group, len(devices), cfg.gate_m).tolist()
            for j, b in enumerate(body_of):
                if b < 0:
                    leftovers.append(j)
                else:
                    assigned.setdefault(b, []).append(j)
        else:
            leftovers = list(range(len(obs.devices)))
        self._corroborate(assigned, obs, {m.device for m in ready}, kin.positions_m)
        if assigned:
            self._update_bodies(assigned, obs, kin, t)
        if leftovers and self._tracks:  # a leftover on an existing body is not a new person
            nearest = np.min(cost[:, leftovers], axis=0).tolist()
            leftovers = [
                j for j, c in zip(leftovers, nearest, strict=True) if not c <= cfg.birth_exclusion_m
            ]
        try:
            self._create_tracks(obs, leftovers, t)
        except (np.linalg.LinAlgError, ValueError, ArithmeticError, ModelError) as exc:
            log.warning("new bodies at %.3f s not created (%s)", t, exc)
        self._life_cycle(t)
        self._last_frame = self._output(t)
        return self._last_frame

    def _predict(self, t: float) -> KinematicsBatch:
        """Predict every body to ``t`` (Kalman, real dt) and return its kinematics there."""
        cfg = self.config
        tracks = self._tracks
        models = [tr.body for tr in tracks]
        if not tracks:
            return fk_batch(models, self._states.q, self._lset, jacobians=True)
        st = self._states
        dt = np.array([max(t - tr.t_s, 1e-6) for tr in tracks])
        ca_predict(st.kf_x, st.kf_P, dt, cfg.kf_process_noise / _REF_DT * dt)  # kalman.predict
        st.q = integrate_batch(models, st.q, st.kf_x[:, :, 0])
        st.kf_x[:, :, 0] = 0.0
        for tr in tracks:
            tr.t_s = t
        return fk_batch(models, st.q, self._lset, jacobians=True, placements_m=st.placed_m)

    def _corroborate(
        self,
        assigned: dict[int, list[int]],
        obs: Observations,
        devices: set[str],
        preds: NDArray[np.float64],
    ) -> None:
        """Evidence for tentative bodies: a device that sent a message and whose view holds
        the body either saw it (support) or did not (a contradiction, as for a ghost that
        only one camera reports)."""
        if self.rig is None:
            return
        for b, tr in enumerate(self._tracks):
            if tr.status is not TrackStatus.TENTATIVE:
                continue
            saw = {obs.devices[j] for j in assigned.get(b, [])}
            tr.seen_by |= saw
            tr.support += len(saw)
            ok = np.isfinite(preds[b]).all(axis=1)
            if not ok.any():
                continue
            centre = preds[b][ok].mean(axis=0)
            for dev_id in devices - saw:
                dev = self.rig.get(dev_id)
                if dev is not None and in_view(dev, centre, self.config.range_scale):
                    tr.contradictions += 1

    def _update_bodies(
        self, assigned: dict[int, list[int]], obs: Observations, kin: KinematicsBatch, t: float
    ) -> None:
        """Clean, fit and filter every body that got detections, as one batch; if the batch
        fails, body by body, so one bad body cannot stop the others."""
        order = sorted(assigned)
        try:
            self._update_batch(order, assigned, obs, kin, t)
            return
        except (np.linalg.LinAlgError, ValueError, ArithmeticError, ModelError) as exc:
            log.warning("batched update at %.3f s failed (%s); updating body by body", t, exc)
        for b in order:
            try:
                self._update_batch([b], assigned, obs, kin, t)
            except (np.linalg.LinAlgError, ValueError, ArithmeticError, ModelError) as exc:
                log.warning("body %d: update failed (%s); coasting", self._tracks[b].id, exc)

    def _update_batch(
        self,
        order: list[int],
        assigned: dict[int, list[int]],
        obs: Observations,
        kin: KinematicsBatch,
        t: float,
    ) -> None:
        cfg = self.config
        tracks = [self._tracks[b] for b in order]
        rows = [j for b in order for j in assigned[b]]
        owner = np.repeat(np.arange(len(order)), [len(assigned[b]) for b in order])
        pred = kin.positions_m[order]
        confirmed = np.array([tr.status is TrackStatus.CONFIRMED for tr in tracks])
        merged = merge_detections(
            obs.keypoints_m[rows], obs.weights[rows], owner, pred, confirmed,
            np.array([tr.body.height_m for tr in tracks]), self._names, self._bones, cfg,
        )  # fmt: skip
        seen = merged.weights > 0
        fit = np.flatnonzero(seen.any(axis=1))
        fitted_tracks = [tracks[i] for i in fit.tolist()]
        sel = [order[i] for i in fit.tolist()]
        st = self._states
        # Every body, in order (the usual tick): views instead of fancy-indexed copies.
        fitted: slice | list[int] = slice(None) if sel == list(range(len(st.q))) else sel
        if fit.size:
            models = [tr.body for tr in fitted_tracks]
            dt = np.array([max(t - tr.last_seen_s, 1e-3) for tr in fitted_tracks])  # since fit
            assert kin.jacobians is not None
            ik = solve_ik_batch(
                models, st.q[fitted], self._lset, merged.targets_m[fit], merged.weights[fit],
                dt_s=dt, damping=cfg.damping, prior=cfg.ik_prior, gamma=cfg.gamma,
                velocity_scale=cfg.velocity_limit_scale, max_iterations=cfg.ik_max_iterations,
                tolerance_m=cfg.ik_tolerance_m, warm=st.active[fitted],
                start=KinematicsBatch(kin.positions_m[fitted], kin.jacobians[fitted]),
                model_stop=cfg.ik_model_stop, solver=cfg.qp_solver,
                placements_m=st.placed_m[fitted],
            )  # fmt: skip
            lim, tree = models[0], models[0].tree
            q, kx, kP, active = st.q.copy(), st.kf_x.copy(), st.kf_P.copy(), st.active.copy()
            correct_states(
                q, kx, kP, active, np.array(sel, dtype=np.int64), ik.q, ik.active,
                ik.information, cfg.kf_measurement_noise, cfg.kf_adaptive, lim.lower_rad,
                lim.upper_rad, tree.free, tree.idx_q, tree.idx_v,
            )  # fmt: skip  # kalman.update of q_fit ⊖ q, then q ← clip(q ⊕ x₀)
        # Nothing above changed the aggregator: a failure leaves it as it was (the caller
        # then retries body by body). From here on, the tick's results are committed.
        if fit.size:
            st.q, st.kf_x, st.kf_P, st.active = q, kx, kP, active
            st.observed_s[fitted] = np.where(seen[fit], t, st.observed_s[fitted])
        self.stats.swaps_corrected += merged.swaps
        self.stats.keypoints_removed += merged.removed
        self.stats.detections_used += len(rows)
        for i, tr in enumerate(tracks):
            if tr.hits < 60 or tr.hits % 5 == 0:  # the window fills fast, then refreshes slowly
                tr.heights.add_many(merged.cleaned_m[owner == i])
        for tr in fitted_tracks:
            tr.hits += 1
            tr.last_seen_s = t

    def _rescale(self, tr: Track) -> None:
        est = tr.heights.estimate()
        if not est.valid:
            return
        key = (round(est.height_m, 3), *(round(v, 3) for v in est.segment_scales.values()))
        if key == tr.scale_version:
            return
        tr.scale_version = key
        scales = {s: 1.0 for s in tr.body.segment_scales}
        scales.update(est.segment_scales)
        tr.body.set_geometry(est.height_m, scales)
        self._states.placed_m[self._tracks.index(tr)] = tr.body.placements_m

    # ------------------------------------------------------------ births, deaths
    def _create_tracks(self, obs: Observations, leftovers: list[int], t: float) -> None:
        """Register the bodies the leftover detections start (:func:`births`)."""
        for new in births(obs, leftovers, self._template, self._lset, self._layout_int,
                          self.config):  # fmt: skip
            observed = np.where(new.seen, t, -np.inf)
            self._states.append(new.q, new.kalman.x, new.kalman.P, observed, new.body.placements_m)
            tr = Track(id=self._next_id, body=new.body, heights=new.heights, t_s=t, born_s=t,
                       last_seen_s=t)  # fmt: skip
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
        for i, tr in enumerate(tracks):
            if (
                tr.status is TrackStatus.TENTATIVE
                and tr.hits >= cfg.confirm_hits
                and (len(tr.seen_by) >= 2 or tr.contradictions <= cfg.ghost_ratio * tr.support)
            ):
                tr.status = TrackStatus.CONFIRMED
            timeout = (
                cfg.coast_timeout_s
                if tr.status is TrackStatus.CONFIRMED
                else cfg.tentative_timeout_s
            )
            if tr.unseen_for(t) > timeout:
                self.stats.bodies_deleted += 1
                log.debug("body %d deleted at %.3f (unseen %.2f s)", tr.id, t, tr.unseen_for(t))
                continue
            keep.append(i)
        # Two bodies on one person: keep the elder (confirmed first, then older).
        keep.sort(key=lambda i: (tracks[i].status is not TrackStatus.CONFIRMED,
                                 tracks[i].born_s, tracks[i].id))  # fmt: skip
        st = self._states
        poses = fk_batch(
            [tracks[i].body for i in keep], st.q[keep], self._lset, placements_m=st.placed_m[keep]
        ).positions_m
        # Mean keypoint distance between every two bodies, then the elder-first sweep.
        close = (mean_distances(poses) < cfg.duplicate_merge_m).tolist()
        alive: list[int] = []
        for a in range(len(keep)):
            if any(close[b][a] for b in alive):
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

    def _output(self, t: float) -> Frame:
        cfg = self.config
        out = [
            i
            for i, tr in enumerate(self._tracks)
            if tr.status is TrackStatus.CONFIRMED or cfg.output_tentative
        ]
        if not out:
            return Frame(t, self.out_layout.name, [])
        idx = self._out_idx
        st = self._states
        poses = self._poses[out][:, idx]
        age = t - st.observed_s[out][:, idx]
        conf = np.round(np.clip(np.exp(-np.maximum(age, 0.0) / 0.5), 0.0, 1.0), 4)
        names = self._template.joint_dof_names
        angles = st.q[out, 7:].tolist()
        bodies = [
            Body(
                id=self._tracks[i].id,
                keypoints_m=poses[k],
                joint_angles=dict(zip(names, angles[k], strict=True)),
                height=self._tracks[i].body.height_m,
                confidence=conf[k],
            )
            for k, i in enumerate(out)
        ]
        return Frame(t, self.out_layout.name, bodies)
