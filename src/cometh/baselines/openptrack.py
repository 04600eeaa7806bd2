"""An OpenPTrack-style skeleton tracker, written from its published description
(Carraro et al. 2019, "Real-time marker-less multi-person 3D pose estimation in RGB-depth
camera networks"; Malaguti et al. 2019, the OpenPTrack skeleton tracker).

Every device message is processed on its own, as it comes (sorted by timestamp within
the Δ window of a tick), against the current tracks:

1. predict every track to the message's timestamp: one unscented Kalman filter per
   keypoint, constant-velocity state ``[p, v]`` (6,), white-acceleration noise;
2. associate the message's detections to the tracks by Hungarian assignment on the
   squared Mahalanobis distance of the body centroids,
   ``d² = (c_det − c_pred)ᵀ (Σ_pred + σ_c² I)⁻¹ (c_det − c_pred)`` where the centroid and
   its covariance ``Σ_pred = Σ_k P_k[pos] / |k|²`` are taken over the keypoints the
   detection has; pairs with ``d²`` above a χ²(3) gate are never assigned;
3. update each associated track's keypoint filters with the detected keypoints;
   a detection left over starts a track;
4. a track is *validated* (output) after ``validation_detections`` detections and is
   deleted when unseen for ``timeout_s``.

There is no cross-device fusion step: views of one person from several devices update
the same filters one after the other when the gate lets them, and start new tracks
when calibration error or pose noise puts them outside it.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cometh.baselines.base import QueuedFuser, RigLike, config_from_any
from cometh.baselines.ukf import (
    SigmaWeights,
    UkfState,
    cv_process_noise,
    cv_transition,
    sigma_weights,
    ukf_predict,
    ukf_update,
)
from cometh.fusion.association import assign
from cometh.io import Body, Frame

__all__ = ["OpenPTrackConfig", "OpenPTrackFuser", "centroid_mahalanobis"]

log = logging.getLogger("cometh.baselines")
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class OpenPTrackConfig:
    """Constants of :class:`OpenPTrackFuser`.

    Attributes:
        layout: output (and working) keypoint layout.
        window_s: synchronisation window Δ (s), as COMETH's.
        min_keypoints: detections with fewer keypoints are dropped.
        measurement_noise_m: σ of a detected keypoint (R = σ² I), m.
        accel_sd: σ of the white acceleration of a keypoint, m/s².
        initial_velocity_sd: σ of a new keypoint's velocity, m/s.
        missing_position_sd: σ of a new track's keypoint the detection lacks (it starts
            at the detection's centroid), m.
        centroid_noise_m: σ_c added to the centroid covariance of the gate, m.
        gate_chi2: gate on d² (11.34: χ²(3) at 99 %).
        validation_detections: detections before a track is output (N).
        timeout_s: a track unseen this long is deleted.
    """

    layout: str = "body12"
    window_s: float = 0.07
    min_keypoints: int = 4
    measurement_noise_m: float = 0.05
    accel_sd: float = 4.0
    initial_velocity_sd: float = 1.0
    missing_position_sd: float = 0.5
    centroid_noise_m: float = 0.1
    gate_chi2: float = 11.34
    validation_detections: int = 3
    timeout_s: float = 1.0

    @classmethod
    def from_any(cls, config: OpenPTrackConfig | Mapping[str, Any] | None) -> OpenPTrackConfig:
        """The config itself, one built from a dict of fields, or the defaults."""
        return config_from_any(cls, config)


@dataclass
class _Track:
    id: int
    state: UkfState  # x (K, 6), P (K, 6, 6)
    t_s: float
    last_seen_s: float
    hits: int = 1


def centroid_mahalanobis(
    detections_m: FloatArray, means_m: FloatArray, covs_m2: FloatArray, noise_m: float
) -> FloatArray:
    """Squared Mahalanobis distance (B, D) between detection and track centroids.

    Args:
        detections_m: (D, K, 3) detected keypoints (NaN: missing).
        means_m: (B, K, 3) predicted keypoint positions of the tracks.
        covs_m2: (B, K, 3, 3) their position covariances.
        noise_m: σ_c, isotropic noise added to the centroid covariance.

    Over the keypoints ``k`` detection j has: ``Δ = mean_k(det_jk) − mean_k(mean_bk)``,
    ``Σ = Σ_k P_bk / |k|² + σ_c² I``, ``d² = Δᵀ Σ⁻¹ Δ`` (inf when j has no keypoint).
    """
    det = np.asarray(detections_m, dtype=float)
    nb, nd = means_m.shape[0], det.shape[0]
    out = np.full((nb, nd), np.inf)
    for j in range(nd):
        ok = np.asarray(np.isfinite(det[j]).all(axis=1), dtype=bool)
        n = int(ok.sum())
        if n == 0 or nb == 0:
            continue
        delta = det[j, ok].mean(axis=0)[None, :] - means_m[:, ok].mean(axis=1)  # (B, 3)
        cov = covs_m2[:, ok].sum(axis=1) / n**2 + noise_m**2 * np.eye(3)  # (B, 3, 3)
        sol = np.linalg.solve(cov, delta[:, :, None])[:, :, 0]
        out[:, j] = np.einsum("bc,bc->b", delta, sol)
    return out


def _positions(s: FloatArray) -> FloatArray:
    return s[..., :3]


class OpenPTrackFuser(QueuedFuser):
    """UKF-per-keypoint, centroid-Hungarian tracker (see the module docstring).

    Args:
        rig: the devices, or ``None``.
        config: an :class:`OpenPTrackConfig`, a dict of its fields, or ``None``.
    """

    def __init__(
        self, rig: RigLike = None, config: OpenPTrackConfig | Mapping[str, Any] | None = None
    ) -> None:
        self.config = OpenPTrackConfig.from_any(config)
        c = self.config
        super().__init__(rig, c.window_s, c.layout, c.min_keypoints)
        self._w: SigmaWeights = sigma_weights(6)
        self._R = np.eye(3) * c.measurement_noise_m**2
        self._tracks: list[_Track] = []
        self._next_id = 1

    def _predict_all(self, tracks: list[_Track], t: float) -> list[UkfState]:
        """Every track's state predicted to ``t`` in one batched UKF call (a track already
        at or after ``t`` is returned as it is)."""
        if not tracks:
            return []
        dt = np.array([max(t - tr.t_s, 0.0) for tr in tracks])  # (T,)
        F = cv_transition(dt)  # (T, 6, 6)
        Q = cv_process_noise(dt, self.config.accel_sd)[:, None]  # (T, 1, 6, 6)
        x = np.stack([tr.state.x for tr in tracks])  # (T, K, 6)
        P = np.stack([tr.state.P for tr in tracks])  # (T, K, 6, 6)
        pred = ukf_predict(
            UkfState(x, P), lambda sp: np.einsum("tij,tksj->tksi", F, sp), Q, self._w
        )
        return [
            tr.state if d <= 0 else UkfState(pred.x[i], pred.P[i])
            for i, (tr, d) in enumerate(zip(tracks, dt, strict=True))
        ]

    def _new_track(self, det: FloatArray, t: float) -> None:
        c = self.config
        k = det.shape[0]
        ok = np.asarray(np.isfinite(det).all(axis=1), dtype=bool)
        x = np.zeros((k, 6))
        x[:, :3] = np.where(ok[:, None], det, det[ok].mean(axis=0))
        pos_sd = np.where(ok, c.measurement_noise_m, c.missing_position_sd)
        P = np.zeros((k, 6, 6))
        P[:, :3, :3] = np.eye(3) * (pos_sd**2)[:, None, None]
        P[:, 3:, 3:] = np.eye(3) * c.initial_velocity_sd**2
        self._tracks.append(_Track(self._next_id, UkfState(x, P), t, t))
        self._next_id += 1
        self.stats.tracks_created += 1

    def _process(self, det: FloatArray, t: float) -> None:
        """Associate and update the tracks with one message's detections (D, K, 3)."""
        c = self.config
        for tr, st in zip(self._tracks, self._predict_all(self._tracks, t), strict=True):
            tr.state, tr.t_s = st, max(t, tr.t_s)
        if not len(det):
            return
        if self._tracks:
            means = np.stack([tr.state.x[:, :3] for tr in self._tracks])
            covs = np.stack([tr.state.P[:, :3, :3] for tr in self._tracks])
            res = assign(centroid_mahalanobis(det, means, covs, c.centroid_noise_m), c.gate_chi2)
            for b, j in res.pairs:
                self._update(self._tracks[b], det[j], t)
            left = res.unassigned_detections
        else:
            left = list(range(len(det)))
        for j in left:
            self._new_track(det[j], t)

    def _update(self, tr: _Track, z: FloatArray, t: float) -> None:
        ok = np.asarray(np.isfinite(z).all(axis=1), dtype=bool)
        zf = np.where(ok[:, None], z, tr.state.x[:, :3])
        up = ukf_update(tr.state, zf, _positions, self._R, self._w).state
        tr.state = UkfState(
            np.where(ok[:, None], up.x, tr.state.x), np.where(ok[:, None, None], up.P, tr.state.P)
        )
        tr.hits += 1
        tr.last_seen_s = max(tr.last_seen_s, t)

    def step(self, t: float) -> Frame:
        """Process the messages synchronised at ``t`` one by one; the validated tracks at t."""
        ready = self._begin_tick(t)
        if ready is None:
            return self._last_frame
        for msg in ready:
            self._process(self.detections(msg), msg.timestamp)
        c = self.config
        keep = [tr for tr in self._tracks if t - tr.last_seen_s <= c.timeout_s]
        self.stats.tracks_deleted += len(self._tracks) - len(keep)
        self._tracks = keep
        shown = [tr for tr in self._tracks if tr.hits >= c.validation_detections]
        bodies = [
            Body(tr.id, np.array(st.x[:, :3]))
            for tr, st in zip(shown, self._predict_all(shown, t), strict=True)
        ]
        self._last_frame = Frame(t, self.layout.name, bodies)
        return self._last_frame
