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

from cometh.errors import CometError, ConfigError
from cometh.fusion.association import assign, association_cost, group_detections
from cometh.fusion.config import FusionConfig
from cometh.fusion.geometry import in_view, initial_configuration
from cometh.fusion.ik import solve_ik
from cometh.fusion.kalman import initial_state, predict, update
from cometh.fusion.outliers import BoneSet, remove_outliers_batch
from cometh.fusion.preprocess import Observation, message_problem, preprocess_message
from cometh.fusion.swap import correct_swaps, swap_permutations
from cometh.fusion.sync import MeasurementQueue, SyncStats
from cometh.fusion.track import Track, TrackStatus
from cometh.io import Body, Frame, Message, Rig, coerce_rig, parse_message
from cometh.layouts import Layout, get_layout
from cometh.model import BodyModel, HeightEstimator, Kinematics, LandmarkSet, estimate_height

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
            for tr in self._tracks:  # observation times follow the new index space
                tr.observed_s = np.concatenate([tr.observed_s, np.full(len(new), -np.inf)])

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
        obs = []
        for m in ready:
            dev = self.rig.get(m.device) if self.rig is not None else None
            pre = preprocess_message(m, dev, cfg, self._maps[m.layout], len(self._names))
            self.stats.detections_dropped += pre.dropped
            obs.extend(pre.observations)
        # Predict every body to t; the kinematics there also start each IK fit.
        kins: list[Kinematics] = []
        for tr in self._tracks:
            dt = max(t - tr.t_s, 1e-6)
            kf = predict(tr.kf, dt, cfg.kf_process_noise * dt / _REF_DT)
            q_pred = tr.body.integrate(tr.q, kf.x[:, 0])
            x = kf.x.copy()
            x[:, 0] = 0.0
            tr.kf, tr.q, tr.t_s = type(kf)(x, kf.P), q_pred, t
            kins.append(tr.body.fk(q_pred, self._lset, jacobians=True))
        preds = [k.positions_m for k in kins]
        assigned: dict[int, list[Observation]] = {}
        leftovers: list[Observation] = []
        perms = swap_permutations(self._names)
        full = perms.get("full")
        for device in sorted({o.device for o in obs}):
            dev_obs = [o for o in obs if o.device == device]
            det = np.stack([o.keypoints_m for o in dev_obs])
            if preds:
                pred = np.stack(preds)
                cost = association_cost(det, pred)
                if full is not None:  # a whole-skeleton swap must not break association
                    cost = np.minimum(cost, association_cost(det[:, full], pred))
                res = assign(cost, cfg.gate_m)
                for b, j in res.pairs:
                    assigned.setdefault(b, []).append(dev_obs[j])
                leftovers.extend(dev_obs[j] for j in res.unassigned_detections)
            else:
                leftovers.extend(dev_obs)
        self._corroborate(assigned, {m.device for m in ready}, preds)
        for b, tr in enumerate(self._tracks):
            if b in assigned:
                try:
                    self._update_track(tr, assigned[b], kins[b], t)
                except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
                    log.warning("body %d: update failed (%s); coasting", tr.id, exc)
        if leftovers and preds:  # a leftover on an existing body is not a new person
            cost = association_cost(np.stack([o.keypoints_m for o in leftovers]), np.stack(preds))
            near = np.asarray((cost <= cfg.birth_exclusion_m).any(axis=0), dtype=bool)
            leftovers = [o for o, n in zip(leftovers, near.tolist(), strict=True) if not n]
        try:
            self._create_tracks(leftovers, t)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
            log.warning("new bodies at %.3f s not created (%s)", t, exc)
        self._life_cycle(t)
        self._last_frame = self._output(t)
        return self._last_frame

    def _corroborate(
        self,
        assigned: dict[int, list[Observation]],
        devices: set[str],
        preds: list[NDArray[np.float64]],
    ) -> None:
        """Evidence for tentative bodies: a device that sent a message and whose view holds
        the body either saw it (support) or did not (a contradiction, as for a ghost that
        only one camera reports)."""
        if self.rig is None:
            return
        for b, tr in enumerate(self._tracks):
            if tr.status is not TrackStatus.TENTATIVE:
                continue
            saw = {o.device for o in assigned.get(b, [])}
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

    def _clean(
        self, tr: Track, x: NDArray[np.float64], pred: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Swap correction and outlier removal of one body's detections (D, N, 3)."""
        cfg = self.config
        confirmed = tr.status is TrackStatus.CONFIRMED
        if confirmed:
            sw = correct_swaps(x, pred, self._names, cfg.swap_margin)
            self.stats.swaps_corrected += sum(s != "none" for s in sw.swaps)
            x = sw.keypoints_m
        res = remove_outliers_batch(
            x, self._bones.scaled(tr.body.height_m),
            rel=cfg.bone_tolerance, abs_m=cfg.bone_tolerance_m,
            predicted_m=pred if confirmed else None,
            gate_m=cfg.keypoint_gate_m if confirmed else None,
        )  # fmt: skip
        self.stats.keypoints_removed += int(res.removed.sum())
        return res.keypoints_m

    def _update_track(self, tr: Track, dets: list[Observation], kin: Kinematics, t: float) -> None:
        cfg = self.config
        pred = kin.positions_m
        x = self._clean(tr, np.stack([o.keypoints_m for o in dets]), pred)
        w = np.stack([o.weights for o in dets])
        ok = np.isfinite(x).all(axis=2) & (w > 0)
        w = np.where(ok, w, 0.0)
        wsum = w.sum(axis=0)
        xsum = np.einsum("dn,dnc->nc", w, np.where(ok[:, :, None], x, 0.0))
        if tr.hits < 60 or tr.hits % 5 == 0:  # the window fills fast, then refreshes slowly
            for d in range(len(x)):
                tr.heights.add(x[d])
        self.stats.detections_used += len(dets)
        seen = wsum > 0
        if not seen.any():
            return
        targets = np.where(seen[:, None], xsum / np.maximum(wsum, 1e-300)[:, None], 0.0)
        dt = max(t - tr.last_seen_s, 1e-3)  # real time since the last fit
        tr.hits += 1
        tr.last_seen_s = t
        tr.observed_s[seen] = t
        scale_before = tr.scale_version
        if tr.hits <= 5 or tr.hits % 30 == 0:
            self._rescale(tr)
        ik = solve_ik(
            tr.body, tr.q, self._lset, targets, wsum, dt_s=dt,
            damping=cfg.damping, prior=cfg.ik_prior, gamma=cfg.gamma,
            velocity_scale=cfg.velocity_limit_scale,
            max_iterations=cfg.ik_max_iterations, tolerance_m=cfg.ik_tolerance_m, warm=tr.active,
            start_kinematics=kin if tr.scale_version == scale_before else None,
            model_stop=cfg.ik_model_stop,
        )  # fmt: skip
        tr.active = ik.active
        z = tr.body.difference(tr.q, ik.q)
        r: float | NDArray[np.float64] = cfg.kf_measurement_noise
        if cfg.kf_adaptive and ik.information is not None:
            r = cfg.kf_measurement_noise / np.maximum(ik.information, 1e-6)
        kf = update(tr.kf, z, r)
        q = tr.body.integrate(tr.q, kf.x[:, 0])
        q[7:] = np.clip(q[7:], tr.body.lower_rad[6:], tr.body.upper_rad[6:])
        x_state = kf.x.copy()
        x_state[:, 0] = 0.0
        tr.q, tr.kf = q, type(kf)(x_state, kf.P)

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
        tr.body.set_height(est.height_m)
        tr.body.set_segment_scales(scales)

    # ------------------------------------------------------------ births, deaths
    def _create_tracks(self, leftovers: list[Observation], t: float) -> None:
        cfg = self.config
        if not leftovers:
            return
        groups = group_detections(
            [o.keypoints_m for o in leftovers], [o.device for o in leftovers], cfg.new_body_gate_m
        )
        for g in groups:
            members = [leftovers[i] for i in g]
            w = np.stack([o.weights for o in members])
            x = np.stack(
                [np.where(np.isfinite(o.keypoints_m), o.keypoints_m, 0.0) for o in members]
            )
            wsum = w.sum(axis=0)
            seen = wsum > 0
            if seen.sum() < max(cfg.min_keypoints, 1):
                continue
            mean = np.full((len(self._names), 3), np.nan)
            mean[seen] = (x * w[:, :, None]).sum(axis=0)[seen] / wsum[seen, None]
            est = estimate_height(mean, self._layout_int, clip=cfg.scale_clip)
            body = BodyModel(est.height_m if est.valid else cfg.default_height_m)
            q0 = initial_configuration(body, mean, self._names)
            ik = solve_ik(
                body, q0, self._lset, np.where(seen[:, None], mean, 0.0), wsum, dt_s=None,
                damping=cfg.damping, gamma=cfg.gamma,
                max_iterations=cfg.ik_max_iterations, tolerance_m=cfg.ik_tolerance_m,
            )  # fmt: skip
            heights = HeightEstimator(
                self._layout_int, window=cfg.height_window, clip=cfg.scale_clip
            )
            heights.add(mean)
            observed = np.where(seen, t, -np.inf)
            tr = Track(
                id=self._next_id, body=body, q=ik.q, kf=initial_state(np.zeros(body.nv)),
                heights=heights, t_s=t, born_s=t, last_seen_s=t, observed_s=observed,
            )  # fmt: skip
            if cfg.confirm_hits <= 1:
                tr.status = TrackStatus.CONFIRMED
            self._next_id += 1
            self._tracks.append(tr)
            self.stats.bodies_created += 1
            log.debug("body %d born at %.3f from %d detection(s)", tr.id, t, len(members))

    def _life_cycle(self, t: float) -> None:
        cfg = self.config
        keep = []
        for tr in self._tracks:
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
            keep.append(tr)
        # Two bodies on one person: keep the elder (confirmed first, then older).
        keep.sort(key=lambda tr: (tr.status is not TrackStatus.CONFIRMED, tr.born_s, tr.id))
        poses = [tr.body.landmarks(tr.q, self._lset) for tr in keep]
        alive: list[int] = []
        stack = np.stack(poses) if poses else np.zeros((0, len(self._names), 3))
        for i in range(len(keep)):
            dup = False
            if alive:
                diff = stack[alive] - stack[i]
                mean = np.sqrt(np.einsum("akc,akc->ak", diff, diff)).mean(axis=1)
                dup = bool((mean < cfg.duplicate_merge_m).any())
            if dup:
                self.stats.bodies_deleted += 1
                log.debug("body %d merged into an elder duplicate", keep[i].id)
            else:
                alive.append(i)
        self._tracks = sorted((keep[i] for i in alive), key=lambda tr: tr.id)
        self._poses = {keep[i].id: poses[i] for i in alive}

    def _output(self, t: float) -> Frame:
        cfg = self.config
        bodies = []
        for tr in self._tracks:
            if tr.status is TrackStatus.TENTATIVE and not cfg.output_tentative:
                continue
            pose = self._poses[tr.id]
            age = t - tr.observed_s[self._out_idx]
            conf = np.clip(np.exp(-np.maximum(age, 0.0) / 0.5), 0.0, 1.0)
            bodies.append(
                Body(
                    id=tr.id,
                    keypoints_m=pose[self._out_idx],
                    joint_angles=tr.body.joint_angles(tr.q),
                    height=tr.body.height_m,
                    confidence=np.round(conf, 4),
                )
            )
        return Frame(t, self.out_layout.name, bodies)
