"""The COMETH aggregator (paper section 3): the one stateful object of the fuser.

``Aggregator.add`` validates and queues device messages in any order; ``Aggregator.step``
fuses what is synchronised at a tick and is the only method that changes the tracks:

1. synchronise (window Δ) and pre-process (range, confidence, minimum keypoints);
2. predict every body to the tick (Kalman, real dt) and compute its forward kinematics;
3. associate each device's detections to bodies (Hungarian on κ₂, gated); leftover
   detections of several devices that agree form one new body;
4. per body: undo left/right swaps, remove outlier keypoints (bones against the body's
   calibrated lengths), fit the multi-source QP IK, correct the Kalman filter with the
   fit; the body's calibration (stature and proportions, :mod:`cometh.model.calibration`)
   takes the cleaned detections, measured along the fitted pose;
5. life cycle (confirm, coast, delete, merge duplicates) and output by forward kinematics.

A tick is atomic: if anything in it fails unexpectedly, the aggregator is restored to
where it was before the tick, the error is logged and counted (``stats.tick_errors``) and
the previous bodies are returned at the new time (``strict`` re-raises instead). A body
whose QP has no solution keeps its prediction (``stats.failed_fits``).

Threads: one thread calls ``add`` and ``step``; other threads hand messages over with
``submit`` (:mod:`cometh.fusion.intake`).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cometh.errors import ConfigError
from cometh.fusion.appearance import blend
from cometh.fusion.association import close_gates
from cometh.fusion.config import FusionConfig, coerce_config
from cometh.fusion.gallery import Gallery
from cometh.fusion.geometry import in_view
from cometh.fusion.identity import IdentityKeeper
from cometh.fusion.identity_steps import IdentitySteps
from cometh.fusion.ik import solve_ik_batch
from cometh.fusion.intake import Intake, IntakeStats, decade
from cometh.fusion.kernels import (
    assign_by_group,
    ca_predict,
    correct_states,
    kappa2_cost,
    quantile_cost,
)
from cometh.fusion.kernels.limits import clip_to_limits
from cometh.fusion.kernels.surface import surface_shift, surface_sums
from cometh.fusion.life_cycle import LifeCycleSteps
from cometh.fusion.merge import merge_detections, undo_swaps
from cometh.fusion.occlusion import occluder_segments, reveal_hidden
from cometh.fusion.outliers import BoneSet
from cometh.fusion.preprocess import Observations, preprocess_messages
from cometh.fusion.snapshot import TickSnapshot
from cometh.fusion.swap import swap_matrix, swap_permutations
from cometh.fusion.track import BodyStates, Track, TrackStatus
from cometh.fusion.warmup import warm_up
from cometh.io import Body, Frame, Message, Rig, coerce_rig
from cometh.layouts import Layout, get_layout
from cometh.model import BodyModel, LandmarkSet
from cometh.model.batch import KinematicsBatch, fk_batch, integrate_batch
from cometh.model.conventions import convention_landmark, convention_names, with_conventions
from cometh.model.definition import load_definition
from cometh.model.proportions import pair_unit_lengths

__all__ = ["Aggregator", "AggregatorStats"]

log = logging.getLogger("cometh.fusion")
_REF_DT = 1.0 / 30.0
# Upright enough for trunk and shoulder-width calibration samples: the spine's flexion and
# bending sums and each scapula's elevation (rad; 17, 9 and 9 deg).
_UPRIGHT_FLEXION_RAD, _UPRIGHT_BENDING_RAD, _UPRIGHT_SCAPULA_RAD = 0.3, 0.15, 0.15
# A keypoint whose detections spread farther than this from their mean says nothing about
# the body's depth below the skin that tick (fusion.surface).
_SURFACE_REACH_M = 0.25


@dataclass
class AggregatorStats(IntakeStats):
    """Counters of everything the aggregator accepted, rejected or did: those of
    :class:`~cometh.fusion.intake.IntakeStats` (messages and ticks, drops by reason and
    device) and

    Attributes:
        detections_used: detections assigned to a body and fitted.
        detections_dropped: detections with fewer than ``min_keypoints`` usable keypoints.
        keypoints_removed: keypoints removed as outliers (bone and gate tests).
        swaps_corrected: left/right swaps undone.
        readings_unhidden: readings of keypoints the predicted bodies hide from their
            camera moved from the occluder's depth to the body's (fusion.occlusion).
        bodies_created, bodies_deleted: life cycle.
        failed_fits: body fits without a solution (the body kept its prediction), new
            bodies included.
        qp_fallbacks: body fits whose QP the active-set solver handed to DAQP.
        layout_changes: devices that switched keypoint layout mid-stream.
        tick_errors: ticks whose update failed unexpectedly and was discarded.
        descriptors_rejected: appearance descriptors ignored (another width than the
            stream's first, zero or not finite).
        encounters_decided: close encounters whose ids were re-checked afterwards, and
            ids_exchanged: ids exchanged back by those checks (swaps undone).
        bodies_reidentified: new bodies that took the id of a lost one (gallery) and
            bodies_handed_over: of a coasting one (which was deleted).
    """

    detections_used: int = 0
    detections_dropped: int = 0
    keypoints_removed: int = 0
    swaps_corrected: int = 0
    bodies_created: int = 0
    bodies_deleted: int = 0
    failed_fits: int = 0
    qp_fallbacks: int = 0
    layout_changes: int = 0
    tick_errors: int = 0
    descriptors_rejected: int = 0
    encounters_decided: int = 0
    ids_exchanged: int = 0
    bodies_reidentified: int = 0
    bodies_handed_over: int = 0
    readings_unhidden: int = 0


class Aggregator(IdentitySteps, LifeCycleSteps):
    """Fuse device messages into tracked bodies.

    Args:
        rig: path to ``rig.json``, its parsed dict, a :class:`Rig`, or ``None`` (then any
            device id is accepted and no range filter or distance weighting is applied).
        config: a :class:`FusionConfig`, a dict of its fields, or ``None`` for defaults.

    Raises:
        ConfigError: a bad config (listing the valid fields); FormatError: a bad rig.
    """

    def __init__(
        self,
        rig: Rig | str | Path | Mapping[str, Any] | None = None,
        config: FusionConfig | Mapping[str, Any] | None = None,
    ) -> None:
        self.config = coerce_config(FusionConfig, config)
        cfg = self.config
        self.rig = coerce_rig(rig)
        self.out_layout: Layout = get_layout(cfg.layout)
        self.stats = AggregatorStats()
        self._intake = Intake(
            self.rig, self.stats, log, window_s=cfg.sync_window_s, queue_size=cfg.queue_size,
            max_clock_jump_s=cfg.max_clock_jump_s, max_coordinate_m=cfg.max_coordinate_m,
            inbox_size=cfg.inbox_size,
        )  # fmt: skip
        self._strict = cfg.strict or os.environ.get("COMETH_STRICT", "") == "1"
        self._tracks: list[Track] = []
        self._next_id = 1
        # Pairs of body ids one device last saw apart (each got a detection of one
        # message), and when: two people in contact are not merged as a duplicate.
        self._apart: dict[frozenset[int], float] = {}
        self._descriptor_dim: int | None = None  # appearance width of the stream
        self._device_geometry: dict[str, tuple[NDArray[np.float64], float]] = {}
        self._site_scales = np.ones(0)  # the tick's pre-association depth scales
        self._hip_cols: tuple[NDArray[np.intp], int] | None = None  # pelvis-centre columns
        self._identity = IdentityKeeper(
            Gallery(window_s=cfg.reid_window_s, walk_speed_mps=cfg.reid_walk_speed_mps)
        )
        self._last_frame = Frame(float("nan"), self.out_layout.name, [])
        # Keypoint conventions: the output's, the default, and every device's of the rig;
        # the model carries a landmark "<name>@<convention>" for each offset keypoint.
        self._out_conv = cfg.output_convention or cfg.keypoint_convention
        devices = self.rig.devices if self.rig is not None else ()
        self._device_conv = {
            d.id: d.keypoint_convention for d in devices if d.keypoint_convention is not None
        }
        for d_id, conv in self._device_conv.items():
            if conv not in convention_names():
                raise ConfigError(f"device {d_id!r}: unknown keypoint_convention {conv!r}; "
                                  f"valid: {', '.join(convention_names())}")  # fmt: skip
        conventions = [cfg.keypoint_convention, self._out_conv, *self._device_conv.values()]
        self._template = BodyModel(
            self.config.default_height_m, with_conventions(load_definition(), conventions)
        )
        # The spine and shoulder-girdle angles of q that say whether a body is upright (its
        # trunk and shoulder-width samples are kept only then: model.calibration).
        spine = ("lumbar_flexion", "thorax_flexion", "lumbar_bending", "thorax_bending",
                 "scapula_elevation_l", "scapula_elevation_r")  # fmt: skip
        qi = [self._template.dof_index(n) + 1 for n in spine]
        self._flex, self._bend, self._shrug = qi[0:2], qi[2:4], qi[4:6]
        self._names: tuple[str, ...] = ()
        self._maps: dict[tuple[str, str], NDArray[np.intp]] = {}
        self._device_layouts: dict[str, str] = {}
        self._extend_names(self.out_layout, self._out_conv)
        self._states = BodyStates.empty(self._template, len(self._names))
        self._poses = np.zeros((0, len(self._names), 3))  # landmarks of each track's row
        self._signature_names = tuple(p.name for p in self._template.definition.proportions)
        if self.config.warm_up:
            warm_up(self.config, self._template)

    # ------------------------------------------------------------------ internals
    def _convention_of(self, device: str) -> str:
        return self._device_conv.get(device, self.config.keypoint_convention)

    @staticmethod
    def _landmarks_of(layout: str, convention: str) -> list[str]:
        """The model landmarks of ``layout``'s keypoints in ``convention``."""
        return [convention_landmark(n, convention) for n in get_layout(layout).keypoints]

    def _extend_names(self, layout: Layout, convention: str) -> None:
        """Add the landmarks of ``layout`` in ``convention`` to the internal ones (with the
        joint-centre landmark of every convention landmark, for the calibration)."""
        key = (layout.name, convention)
        wanted = self._landmarks_of(layout.name, convention)
        wanted += [n.split("@", 1)[0] for n in wanted if "@" in n]
        new = [n for n in dict.fromkeys(wanted) if n not in self._names]
        if new or key not in self._maps:
            self._names = self._names + tuple(new)
            self._lset: LandmarkSet = self._template.landmark_set(list(self._names))
            self._layout_int = Layout("_internal", self._names, ())
            idx = {n: i for i, n in enumerate(self._names)}
            for lay, conv in [*self._maps, key]:
                self._maps[(lay, conv)] = np.array([idx[n] for n in self._landmarks_of(lay, conv)])
            self._out_idx = self._maps[(self.out_layout.name, self._out_conv)]
            # Convention landmarks and their joint-centre landmarks (calibration samples).
            conv_rows = [i for i, n in enumerate(self._names) if "@" in n]
            self._conv_cols = np.array(conv_rows, dtype=np.intp)
            self._conv_base = np.array(
                [idx[self._names[i].split("@", 1)[0]] for i in conv_rows], dtype=np.intp
            )
            # The model's rigid bones between internal landmarks (the pairs of its rigid
            # proportions), lengths per metre of stature at the definition's geometry;
            # a body's own are its stature x its proportion's factor x these.
            units = pair_unit_lengths(self._template.definition)
            rigid = [
                (p.name, a, b)
                for p in self._template.definition.proportions
                if p.rigid
                for a, b in p.pairs
                if a in idx and b in idx
            ]
            self._bones = BoneSet.build(
                [(idx[a], idx[b], units[(a, b)]) for _, a, b in rigid], len(self._names)
            )
            self._bone_props = tuple(name for name, _, _ in rigid)
            # Depth below the skin of each internal landmark at the default stature, for
            # the surface-to-centre correction of the devices that ask for it.
            radius = self._template.definition.surface_radius
            self._radius_m = self.config.default_height_m * np.array(
                [radius.get(n.split("@", 1)[0], 0.0) for n in self._names]
            )
            # Capsules of the predicted bodies that can hide a keypoint from a camera (the
            # rigid bones and the sides of the trunk, fusion.occlusion).
            self._occluders = occluder_segments(self._names, self._bones)
            if hasattr(self, "_states"):  # observation times follow the new index space
                self._states.add_keypoints(len(new))
                for tr in self._tracks:  # and so do the calibrations and bone lengths
                    tr.calibration = tr.calibration.with_layout(self._layout_int)
                    if tr.surface is not None:
                        tr.surface = tr.surface.grown(len(self._names))
                    tr.bone_lengths_m = self._bone_lengths(tr.body)

    def _bone_lengths(self, body: BodyModel) -> NDArray[np.float64]:
        """``body``'s lengths (m) of the rigid bones of :attr:`_bones`."""
        f = body.proportions
        scale = np.array([f.get(name, 1.0) for name in self._bone_props])
        return np.asarray(body.height_m * scale * self._bones.length_m, dtype=float)

    @property
    def tracks(self) -> list[Track]:
        """The current tracks (read-only use)."""
        return list(self._tracks)

    # --------------------------------------------------------------------- input
    def add(self, message: Message | Mapping[str, Any]) -> bool:
        """Validate and queue one device message (any arrival order); owner thread only.

        Returns False for a message that cannot be used — malformed, of a wrong shape, an
        unknown device, a clock jump, out of range, too old or a duplicate — counted by
        reason in ``stats.drops`` and logged (:mod:`cometh.fusion.intake`). NaN/Infinity
        keypoints are read as missing and the rest of the message is used.
        """
        msg = self._intake.accept(message)
        if msg is None:
            return False
        conv = self._convention_of(msg.device)
        if (msg.layout, conv) not in self._maps:
            self._extend_names(get_layout(msg.layout), conv)
        before = self._device_layouts.setdefault(msg.device, msg.layout)
        if before != msg.layout:
            self._device_layouts[msg.device] = msg.layout
            self.stats.layout_changes += 1
            log.warning("device %r switched layout from %s to %s at %.3f s; tracks go on",
                        msg.device, before, msg.layout, msg.timestamp)  # fmt: skip
        return self._intake.push(msg)

    def submit(self, message: Message | Mapping[str, Any]) -> bool:
        """Hand a message over from any thread (it is validated and queued by the next
        ``step``, in arrival order); False when the inbox is full (counted)."""
        return self._intake.submit(message)

    # ---------------------------------------------------------------------- step
    def step(self, t: float) -> Frame:
        """Fuse what is synchronised at time ``t`` (s) and return the bodies at ``t``;
        owner thread only. Submitted messages are added first.

        A tick that is not finite, not after the previous one, or a clock jump (more than
        ``max_clock_jump_s`` after the previous tick, or the messages for a first tick)
        changes nothing and returns the previous frame (counted in
        ``stats.ticks_rejected``, logged).
        """
        for message in self._intake.drain():
            self.add(message)
        ready = self._intake.begin_tick(t)
        if ready is None:
            return self._last_frame
        t = float(t)
        snapshot = TickSnapshot.take(self)
        try:
            self._last_frame = self._tick(t, ready)
        except Exception as exc:
            if self._strict:
                raise
            snapshot.restore(self)
            self.stats.tick_errors += 1
            if decade(self.stats.tick_errors):
                log.error("tick at %.3f s failed and was discarded (%d so far): %r",
                          t, self.stats.tick_errors, exc, exc_info=True)  # fmt: skip
            self._last_frame = self._output(t)
        return self._last_frame

    def _tick(self, t: float, ready: list[Message]) -> Frame:
        cfg = self.config
        n_int = len(self._names)
        devs = [self.rig.get(m.device) if self.rig is not None else None for m in ready]
        maps = [self._maps[(m.layout, self._convention_of(m.device))] for m in ready]
        # The site's learnt depths (the median over confirmed bodies, fusion.surface) before
        # association, so that detections meet the bodies' predictions at the same depth.
        self._site_scales = self._learnt_site_scales()
        obs = preprocess_messages(ready, devs, cfg, maps, n_int, self._radius_m * self._site_scales,
                                  self._descriptor_dim)  # fmt: skip
        if self._descriptor_dim is None and obs.descriptor_dim:
            self._descriptor_dim = obs.descriptor_dim  # the stream's width: the first seen
        if obs.descriptor_rejects:
            self.stats.descriptors_rejected += obs.descriptor_rejects
            if decade(self.stats.descriptors_rejected):
                log.warning("%d appearance descriptors ignored so far (a width other than the "
                            "stream's %s, zero or not finite)", self.stats.descriptors_rejected,
                            self._descriptor_dim)  # fmt: skip
        self.stats.detections_dropped += obs.dropped
        for tr in self._tracks:  # new statures take effect before the prediction
            if (tr.hits <= 5 or (tr.hits + tr.id) % 30 == 0) and tr.rescaled_at != tr.hits:
                tr.rescaled_at = tr.hits  # an unseen body's window has not changed since
                self._rescale(tr)
        kin = self._predict(t)
        cost = near = np.zeros((len(self._tracks), len(obs.devices)))
        ambiguous: set[int] = set()
        assigned: dict[int, list[int]] = {}
        leftovers: list[int] = []
        if self._tracks and obs.devices:
            # κ₂ keypoint distance, the minimum with the whole-skeleton swap (which must
            # not break association): association_cost, compiled. The gate (and the birth
            # exclusion) test it, as in the paper; with the quantile statistic the gate
            # also tests the quantile (a detection with two keypoints near a body but most
            # far from it, such as a person hidden behind it, is not that body's), if set
            # more tightly near another body (close_gates), and the Hungarian ranks the
            # pairs let through by the quantile.
            full = swap_permutations(self._names).get("full")
            perm = np.zeros(0, dtype=np.int64) if full is None else full.astype(np.int64)
            near = kappa2_cost(obs.keypoints_m, kin.positions_m, perm)
            cost, gate = near, cfg.gate_m
            if cfg.association_cost == "quantile":
                rank = quantile_cost(obs.keypoints_m, kin.positions_m, perm,
                                     cfg.association_quantile)  # fmt: skip
                cost = np.where(near <= cfg.gate_m, rank, np.inf)  # gate_m on both
            pick = cost
            if cfg.association_cost == "quantile" and cfg.close_gate_ratio > 0:
                gates = close_gates(self._centroids(kin.positions_m), cfg.gate_m,
                                    cfg.close_gate_ratio, cfg.close_gate_floor_m)  # fmt: skip
                pick = np.where(cost <= gates[:, None], cost, np.inf)
            # Each device's detections to the bodies (Hungarian, gated): assign() per device.
            devices = {d: i for i, d in enumerate(sorted(set(obs.devices)))}
            group = np.array([devices[d] for d in obs.devices], dtype=np.int64)
            body_of = assign_by_group(pick, group, len(devices), gate).tolist()
            for j, b in enumerate(body_of):
                if b < 0:
                    leftovers.append(j)
                else:
                    assigned.setdefault(b, []).append(j)
            self._seen_apart(body_of, group, t, kin.positions_m)
            ambiguous = self._ambiguous(cost, body_of)
        else:
            leftovers = list(range(len(obs.devices)))
        self._corroborate(assigned, obs, {m.device for m in ready}, kin.positions_m)
        pending: list[tuple[Track, NDArray[np.float64], NDArray[np.float64]]] = []
        if assigned:
            pending = self._update_batch(sorted(assigned), assigned, obs, kin, t, ambiguous)
        if leftovers and self._tracks:  # a leftover on an existing body is not a new person
            nearest = np.min(near[:, leftovers], axis=0).tolist()
            leftovers = [
                j for j, c in zip(leftovers, nearest, strict=True) if not c <= cfg.birth_exclusion_m
            ]
        self._create_tracks(obs, leftovers, t)
        self._life_cycle(t)
        self._identities(t)
        frame = self._output(t)
        if pending:  # last: the calibration samples of the bodies fitted, measured along
            row = {id(tr): i for i, tr in enumerate(self._tracks)}  # their fitted pose
            for tr, cleaned, views in pending:
                i = row.get(id(tr))
                if i is None:
                    continue
                ref = self._poses[i]
                if self._conv_cols.size:  # a convention keypoint, moved by the fitted body's
                    base = cleaned[:, self._conv_base]  # offset, measures its joint centre
                    moved = cleaned[:, self._conv_cols] + (ref[self._conv_base]
                                                           - ref[self._conv_cols])  # fmt: skip
                    cleaned[:, self._conv_base] = np.where(np.isfinite(base), base, moved)
                q = self._states.q[i]
                upright = (
                    abs(q[self._flex].sum()) <= _UPRIGHT_FLEXION_RAD
                    and abs(q[self._bend].sum()) <= _UPRIGHT_BENDING_RAD
                    and bool(np.all(np.abs(q[self._shrug]) <= _UPRIGHT_SCAPULA_RAD))
                )
                tr.calibration.add_many(cleaned, ref, views, upright=upright)
        return frame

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
        self._clip_to_limits(st)
        for tr in tracks:
            tr.t_s = t
        return fk_batch(models, st.q, self._lset, jacobians=True, placements_m=st.placed_m)

    def _clip_to_limits(self, st: BodyStates) -> None:
        """Joint angles back into their limits after a prediction (a coasting body would
        otherwise drift out on its rates), with the rates and accelerations that point
        out of the range zeroed."""
        clip_to_limits(st.q, st.kf_x, self._template.lower_rad, self._template.upper_rad)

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
                if b not in assigned:
                    self._missed(b, tr, devices, preds)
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

    def _update_batch(
        self,
        order: list[int],
        assigned: dict[int, list[int]],
        obs: Observations,
        kin: KinematicsBatch,
        t: float,
        ambiguous: set[int],
    ) -> list[tuple[Track, NDArray[np.float64], NDArray[np.float64]]]:
        """Clean, fit and filter every body that got detections, as one batch; returns
        each body's detections (swaps undone, gated, before the bone test) and the centres
        of their cameras (NaN: unknown), for its calibration. A body whose fit has no
        solution keeps its prediction."""
        cfg = self.config
        tracks = [self._tracks[b] for b in order]
        rows = [j for b in order for j in assigned[b]]
        owner = np.repeat(np.arange(len(order)), [len(assigned[b]) for b in order])
        pred = kin.positions_m[order]
        confirmed = np.array([tr.status is TrackStatus.CONFIRMED for tr in tracks])
        lengths = np.array([tr.bone_lengths_m for tr in tracks]).reshape(len(tracks), -1)
        run = self._states.rejected[order]  # ticks each keypoint was detected but gated
        geometry = [self._geometry(obs.devices[j]) for j in rows]
        centres = np.array([c for c, _ in geometry]).reshape(len(rows), 3)
        keypoints = obs.keypoints_m[rows]
        # Each body's own depth below the skin (fusion.surface): the preprocessing moved
        # the keypoints of surface-reading devices by the site's learnt depths.
        applied = None
        scale = np.array([a for _, a in geometry])
        if cfg.surface_prior_sd > 0 and scale.any() and self._radius_m.any():
            applied = np.array([tr.surface.scales if tr.surface is not None
                                else self._site_scales for tr in tracks])  # fmt: skip
            shifted = np.empty_like(keypoints)
            surface_shift(keypoints, centres, scale, self._radius_m,
                          applied - self._site_scales + 1.0, owner, np.empty_like(keypoints),
                          shifted)  # fmt: skip
            keypoints = shifted
        fresh = run < cfg.keypoint_gate_patience
        hidden, unswapped = None, 0
        if cfg.occlusion_margin_m > 0 and scale.any() and len(self._occluders[0]):
            # The swap test on the readings moved out of their occluders; a swapped row's
            # readings are then moved again, each against its own keypoint's prediction.
            args = (centres, scale > 0, order, owner, kin, fresh)
            moved, hidden = self._unhide(keypoints, *args)
            moved, swap = undo_swaps(moved, owner, pred, confirmed, self._names, cfg, fresh)
            again = np.flatnonzero(swap >= 0)
            if again.size:
                perm = swap_matrix(self._names)[swap[again]]  # (S, N) of each swapped row
                raw = keypoints.copy()
                raw[again] = np.take_along_axis(keypoints[again], perm[..., None], axis=1)
                redo, hid = self._unhide(raw, *args)
                moved[again], hidden[again] = redo[again], hid[again]
            keypoints, unswapped = moved, int(again.size)
            self.stats.readings_unhidden += int(hidden.sum())
        merged = merge_detections(
            keypoints, obs.weights[rows], owner, pred, confirmed, lengths,
            self._names, self._bones, cfg, fresh, swaps_undone=hidden is not None,
        )  # fmt: skip
        detected = np.zeros(run.shape, dtype=bool)
        np.logical_or.at(detected, owner, np.isfinite(obs.keypoints_m[rows]).all(axis=2))
        self._states.rejected[order] = np.where(
            merged.weights > 0, 0, np.where(detected, run + 1, run)
        )
        seen = merged.weights > 0
        fit = np.flatnonzero(seen.any(axis=1))
        sel = [order[i] for i in fit.tolist()]
        st = self._states
        # Every body, in order (the usual tick): views instead of fancy-indexed copies.
        fitted: slice | list[int] = slice(None) if sel == list(range(len(st.q))) else sel
        good = fit
        if fit.size:
            models = [tracks[i].body for i in fit.tolist()]
            dt = np.array([max(t - tracks[i].last_seen_s, 1e-3) for i in fit.tolist()])  # since fit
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
            ok = ~ik.failed
            self.stats.qp_fallbacks += int(ik.fallback.sum())
            if not ok.all():
                self._fits_failed([tracks[i] for i in fit[~ok].tolist()], t)
                good = fit[ok]
                sel = [order[i] for i in good.tolist()]
                fitted = sel
            lim, tree = models[0], models[0].tree
            q, kx, kP, active = st.q.copy(), st.kf_x.copy(), st.kf_P.copy(), st.active.copy()
            correct_states(
                q, kx, kP, active, np.array(sel, dtype=np.int64), ik.q[ok], ik.active[ok],
                ik.information[ok], cfg.kf_measurement_noise, cfg.kf_adaptive, lim.lower_rad,
                lim.upper_rad, tree.free, tree.idx_q, tree.idx_v,
            )  # fmt: skip  # kalman.update of q_fit ⊖ q, then q ← clip(q ⊕ x₀)
            st.q, st.kf_x, st.kf_P, st.active = q, kx, kP, active
            st.observed_s[fitted] = np.where(seen[good], t, st.observed_s[fitted])
        self.stats.swaps_corrected += merged.swaps + unswapped
        self.stats.keypoints_removed += merged.removed
        self.stats.detections_used += len(rows)
        # Bone lengths of the fused detections: identity evidence (none when ambiguous).
        bones = self._bones
        tg, w = merged.targets_m, merged.weights
        lengths = np.where(
            (w[:, bones.a] > 0) & (w[:, bones.b] > 0),
            np.linalg.norm(tg[:, bones.a] - tg[:, bones.b], axis=-1), np.nan,
        )  # fmt: skip
        for i in good.tolist():
            tr = tracks[i]
            tr.hits += 1
            tr.last_seen_s = t
            tr.missed_in_view_s = np.inf
            tr.tick_lengths_m = None if order[i] in ambiguous else lengths[i]
            tr.last_devices = frozenset(obs.devices[j] for j in assigned[order[i]])
            if obs.descriptor_dim and order[i] not in ambiguous:
                d = obs.descriptors[assigned[order[i]]]
                d = d[np.isfinite(d).all(axis=1)]
                if len(d):
                    old = tr.trail.descriptor
                    mean = blend(np.full(d.shape[1], np.nan) if old is None or
                                 old.shape != d.shape[1:] else old, d.mean(axis=0),
                                 cfg.descriptor_weight)  # fmt: skip
                    tr.trail = replace(tr.trail, descriptor=mean)
        keep = [i for i, tr in enumerate(tracks) if tr.hits % 3 == 1 and order[i] not in ambiguous]
        if not keep:  # calibration samples every third fit: evenly over the stream
            return []
        # A moved reading's depth is the prediction's: no evidence of the depth below the
        # skin (its image-plane position still measures the proportions).
        cleaned, gated = merged.cleaned_m, merged.gated_m
        if hidden is not None and hidden.any():
            cleaned = np.where(hidden[..., None], np.nan, cleaned)
        if applied is not None:  # the depth statistics of all kept bodies at once
            mine = np.isin(owner, keep)
            seen_m = cleaned[mine]  # swaps undone: their rays anew
            row_of = np.searchsorted(keep, owner[mine])
            g, unit = np.empty_like(seen_m), np.ones((len(keep), len(self._names)))
            surface_shift(seen_m, centres[mine], scale[mine], self._radius_m, unit, row_of, g,
                          np.empty_like(seen_m))  # fmt: skip
            num, den = np.empty_like(unit), np.empty_like(unit)
            w = obs.weights[rows][mine] * cfg.surface_noise_m**2  # 1 / σ_d² in units of 1 / σ²
            surface_sums(seen_m, g, w, applied[keep], row_of, _SURFACE_REACH_M, num, den)
            for k, i in enumerate(keep):
                surface = tracks[i].surface
                if surface is not None and den[k].any():
                    surface.add(num[k], den[k])
        return [(tracks[i], gated[owner == i], centres[owner == i]) for i in keep]

    def _unhide(
        self,
        keypoints: NDArray[np.float64],
        centres: NDArray[np.float64],
        reads_depth: NDArray[np.bool_],
        order: list[int],
        owner: NDArray[np.intp],
        kin: KinematicsBatch,
        fresh: NDArray[np.bool_],
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """The tick's assigned detections with the readings of keypoints their body's
        prediction hides from the camera moved to the predicted depth (fusion.occlusion),
        and the mask of those moved. Only confirmed bodies hide or are un-hidden."""
        tracks = self._tracks
        confirmed = np.array([tr.status is TrackStatus.CONFIRMED for tr in tracks])
        site = self._site_scales
        scales = np.array([site if tr.surface is None else tr.surface.scales for tr in tracks])
        height = np.array([tr.body.height_m for tr in tracks]) / self.config.default_height_m
        radius = self._radius_m * height[:, None] * scales
        body_of = np.asarray(order, dtype=np.int64)[owner]
        usable = fresh[owner] & confirmed[body_of][:, None]
        return reveal_hidden(keypoints, centres, reads_depth, body_of, usable, kin.positions_m,
                             confirmed, self._occluders, radius,
                             self.config.occlusion_margin_m)  # fmt: skip

    def _learnt_site_scales(self) -> NDArray[np.float64]:
        """(N,) the median over confirmed bodies of their learnt depth scales (1: none)."""
        n = len(self._names)
        if not self.config.surface_prior_sd > 0:
            return np.ones(n)
        learnt = [tr.surface.scales for tr in self._tracks
                  if tr.surface is not None and tr.status is TrackStatus.CONFIRMED
                  and tr.surface.denominator_m2.any()]  # fmt: skip
        if not learnt:
            return np.ones(n)
        ranked, m = np.sort(np.array(learnt), axis=0), len(learnt) // 2  # np.median: ~0.15 ms
        return ranked[m] if len(learnt) % 2 else 0.5 * (ranked[m - 1] + ranked[m])

    def _geometry(self, device: str) -> tuple[NDArray[np.float64], float]:
        """The camera centre of ``device`` (m; NaN: unknown) and its surface-correction
        scale (0: none), from the rig (fixed for the aggregator's life)."""
        got = self._device_geometry.get(device)
        if got is None:
            dev = self.rig.get(device) if self.rig is not None else None
            scale = 0.0 if dev is None else float(dev.surface_correction)
            scale *= self.config.surface_correction_scale
            got = self._device_geometry[device] = (self._centre(device), scale)
        return got

    def _centre(self, device: str) -> NDArray[np.float64]:
        """The camera centre of ``device`` (m), NaN when the rig does not give it."""
        dev = self.rig.get(device) if self.rig is not None else None
        return dev.position_m if dev is not None else np.full(3, np.nan)

    def _fits_failed(self, tracks: list[Track], t: float) -> None:
        for tr in tracks:
            self.stats.failed_fits += 1
            if decade(self.stats.failed_fits):
                log.warning("body %d at %.3f s: its IK has no solution; it keeps its "
                            "prediction (%d failed fits so far)", tr.id, t,
                            self.stats.failed_fits)  # fmt: skip

    def _rescale(self, tr: Track) -> None:
        """Rescale the body to its calibration (stature and proportions) when it moved."""
        est = tr.calibration.estimate()
        if not est.valid:
            return
        key = (round(est.height_m, 3), *(round(v, 3) for v in est.factors.values()))
        if key == tr.scale_version:
            return
        tr.scale_version = key
        tr.body.set_geometry(est.height_m, {}, est.factors)
        tr.bone_lengths_m = self._bone_lengths(tr.body)
        self._states.placed_m[self._tracks.index(tr)] = tr.body.placements_m

    def _output(self, t: float) -> Frame:
        cfg = self.config
        out = [
            i
            for i, tr in enumerate(self._tracks)
            if (tr.status is TrackStatus.CONFIRMED and tr.hold_until_s < t
                and t - tr.missed_in_view_s < cfg.hide_missed_s)
            or cfg.output_tentative
        ]  # fmt: skip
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
