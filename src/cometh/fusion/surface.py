"""Each person's depth below the skin, learnt from the disagreement of the views.

An RGB-D device that back-projects its 2D keypoints reads the body surface, which lies
between the camera and the joint. For a device whose rig entry sets
``surface_correction`` (scale ``a``), :mod:`cometh.fusion.preprocess` moves each keypoint
away from the camera centre ``c`` by a table depth below the skin ``r_k`` (the model's
``surface`` radii): ``p = o + a r_k û`` with ``û = (o − c) / ‖o − c‖``. How deep a joint
really lies below what a camera reads depends on the person (girth, clothing) and on the
device's estimator; the table is a population value. This module learns, per person, a
scale ``s`` of the table depths, overall and per keypoint.

**Model.** Write ``g_d = a_d r_k û_d`` (m) for the correction of detection d at unit
scale. A keypoint k seen in one tick by D ≥ 2 devices gives ``x = o_d + s g_d + ε_d``
with ``ε_d`` of per-axis variance ``σ² / w_d``; weighted least squares over the joint
``x`` and ``s`` gives ``x = ō + s ḡ`` (means weighted by ``w_d``) and

    s = −Σ_d w_d (o_d − ō)·(g_d − ḡ) / Σ_d w_d ‖g_d − ḡ‖²,

so :func:`surface_statistics` returns per keypoint the numerator and the denominator,
which add up over ticks (sufficient statistics: constant memory over the whole stream).
The denominator over σ² is the information about s (``surface_noise_m`` is σ; the
aggregator's ``w_d`` is the keypoint's fusion weight, confidence over its depth-noise
variance, times σ²). Seen from one viewpoint, ``g_d − ḡ = 0``: a joint's depth and its
height along one ray cannot be told apart, and nothing is learnt.

**Estimate** (:class:`SurfaceDepth`). With a normal prior ``N(1, σ_s²)`` on the person's
scale and ``N(ŝ, σ_k²)`` on each keypoint's around it,

    ŝ = (1/σ_s² + Σ_k n_k/σ²) / (1/σ_s² + Σ_k d_k/σ²),
    ŝ_k = (ŝ/σ_k² + n_k/σ²) / (1/σ_k² + d_k/σ²),

clipped to [0, ``MAX_SCALE``]: the table decides until the views disagree enough, then
the person's own data do. ``σ_s = 0`` turns learning off (ŝ_k = 1).

**In the aggregator.** Before association, detections are corrected by the site's scales
(per keypoint, the median over the confirmed bodies that have learnt any), so they meet
the bodies' predictions at the same depth; after association, by each body's own.

**Outliers.** A keypoint whose detections are not within ``reach_m`` of their mean (a
snap onto the background, a hidden joint read on its occluder) gives no sample in that
tick; the caller passes detections already cleaned of gated keypoints.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["MAX_SCALE", "SurfaceDepth", "SurfaceStatistics", "surface_statistics",
           "surface_vectors"]  # fmt: skip

FloatArray = NDArray[np.float64]

MAX_SCALE = 3.0
"""Upper bound of a learnt scale of the table depths."""


def surface_vectors(
    keypoints_m: FloatArray, centres_m: FloatArray, device_scale: FloatArray,
    radius_m: FloatArray,
) -> FloatArray:  # fmt: skip
    """The correction at unit scale ``g_d = a_d r_k (p − c_d) / ‖p − c_d‖`` (m).

    Args:
        keypoints_m: (D, N, 3) keypoints (NaN: not seen).
        centres_m: (D, 3) camera centre of each detection (NaN: unknown).
        device_scale: (D,) the device's ``surface_correction`` scale ``a_d`` (0: none).
        radius_m: (N,) table depth below the skin of each keypoint.

    Returns:
        (D, N, 3), 0 where the keypoint, the centre or the correction is missing.
    """
    ray = keypoints_m - centres_m[:, None, :]
    norm = np.linalg.norm(ray, axis=-1, keepdims=True)
    ok = np.isfinite(norm) & (norm > 0)
    unit = np.divide(ray, norm, out=np.zeros_like(ray), where=ok)
    size = np.asarray(device_scale, float)[:, None] * np.asarray(radius_m, float)[None, :]
    return np.where(ok, unit * size[..., None], 0.0)


@dataclass(frozen=True)
class SurfaceStatistics:
    """One tick's evidence about the depth below the skin of B people (module docstring).

    Attributes:
        numerator_m2: (B, N) ``−Σ_d (o_d − ō)·(g_d − ḡ)`` per person and keypoint (m²).
        denominator_m2: (B, N) ``Σ_d ‖g_d − ḡ‖²`` (m²).
    """

    numerator_m2: FloatArray
    denominator_m2: FloatArray


def surface_statistics(
    keypoints_m: FloatArray, vectors_m: FloatArray, weights: FloatArray, applied: FloatArray,
    owner: NDArray[np.intp], reach_m: float,
) -> SurfaceStatistics:  # fmt: skip
    """The statistics of one tick's detections of B people, all at once.

    Args:
        keypoints_m: (R, N, 3) the detections, corrected: ``p = o + applied g`` (NaN: not
            seen or gated).
        vectors_m: (R, N, 3) their ``g`` (:func:`surface_vectors`; 0: no correction).
        weights: (R, N) relative weights ``w_d`` (≥ 0; 0: not used), ``1 / σ_d²`` in units
            of ``1 / σ²``.
        applied: (B, N) each person's scale of ``g`` already in ``keypoints_m``.
        owner: (R,) the person 0..B−1 of each detection, non-decreasing, each person
            with at least one detection.
        reach_m: a keypoint with a detection farther than this from their mean gives
            nothing.
    """
    p = np.asarray(keypoints_m, dtype=float)
    g = np.asarray(vectors_m, dtype=float)
    own = np.asarray(owner, dtype=np.intp)
    if not len(own):
        empty = np.zeros((0, p.shape[1]))
        return SurfaceStatistics(empty, empty.copy())
    starts = np.flatnonzero(np.r_[True, own[1:] != own[:-1]])
    raw = p - np.asarray(applied, float)[own][..., None] * g
    w = np.asarray(weights, dtype=float)
    ok = np.isfinite(raw).all(axis=-1) & (np.abs(g).sum(axis=-1) > 0) & (w > 0)
    w = np.where(ok, w, 0.0)
    okf = ok[..., None]
    n = np.add.reduceat(ok.astype(np.int64), starts, axis=0)
    total = np.add.reduceat(w, starts, axis=0)
    total = np.where(total > 0, total, 1.0)[..., None]
    wraw, wg = np.where(okf, raw, 0.0) * w[..., None], np.where(okf, g, 0.0) * w[..., None]
    do = np.where(okf, raw - (np.add.reduceat(wraw, starts, axis=0) / total)[own], 0.0)
    dg = np.where(okf, g - (np.add.reduceat(wg, starts, axis=0) / total)[own], 0.0)
    far = np.logical_or.reduceat(np.linalg.norm(do, axis=-1) > reach_m, starts, axis=0)
    use = (n >= 2) & ~far
    num = -np.add.reduceat(w * np.einsum("rnc,rnc->rn", do, dg), starts, axis=0)
    den = np.add.reduceat(w * np.einsum("rnc,rnc->rn", dg, dg), starts, axis=0)
    return SurfaceStatistics(np.where(use, num, 0.0), np.where(use, den, 0.0))


@dataclass
class SurfaceDepth:
    """The running estimate of one person's scale of the table depths (module docstring).

    Args:
        n_keypoints: N.
        prior_sd: σ_s, the spread of people's scales (0: learning off).
        keypoint_sd: σ_k, of a keypoint's scale around the person's.
        noise_m: σ, per-axis noise of a keypoint.
    """

    n_keypoints: int
    prior_sd: float = 0.3
    keypoint_sd: float = 0.15
    noise_m: float = 0.04
    numerator_m2: FloatArray = field(init=False)
    denominator_m2: FloatArray = field(init=False)
    scales: FloatArray = field(init=False)
    """(N,) the current ŝ_k (1 before any evidence)."""

    def __post_init__(self) -> None:
        self.numerator_m2 = np.zeros(self.n_keypoints)
        self.denominator_m2 = np.zeros(self.n_keypoints)
        self.scales = np.ones(self.n_keypoints)
        self._totals = (0.0, 0.0)

    @property
    def scale(self) -> float:
        """ŝ, the person's scale."""
        if not self.prior_sd > 0:
            return 1.0
        s2 = self.noise_m**2
        a = 1.0 / self.prior_sd**2
        value = (a + self._totals[0] / s2) / (a + self._totals[1] / s2)
        return min(max(value, 0.0), MAX_SCALE)

    def add(self, numerator_m2: FloatArray, denominator_m2: FloatArray) -> None:
        """Add one tick's statistics of this person (a row of :class:`SurfaceStatistics`)
        and update :attr:`scales`."""
        if not self.prior_sd > 0:
            return
        self.numerator_m2 = self.numerator_m2 + numerator_m2
        self.denominator_m2 = self.denominator_m2 + denominator_m2
        self._totals = (float(self.numerator_m2.sum()), float(self.denominator_m2.sum()))
        scale, s2 = self.scale, self.noise_m**2
        if not self.keypoint_sd > 0:
            self.scales = np.full(self.n_keypoints, scale)
            return
        b = 1.0 / self.keypoint_sd**2
        k = (scale * b + self.numerator_m2 / s2) / (b + self.denominator_m2 / s2)
        self.scales = np.clip(k, 0.0, MAX_SCALE)

    def grown(self, n_keypoints: int) -> SurfaceDepth:
        """This estimate over ``n_keypoints`` ≥ N keypoints (the new ones, appended, without
        evidence yet)."""
        other = SurfaceDepth(n_keypoints, self.prior_sd, self.keypoint_sd, self.noise_m)
        n = self.n_keypoints
        other.numerator_m2[:n] = self.numerator_m2
        other.denominator_m2[:n] = self.denominator_m2
        other._totals = self._totals
        other.scales[:n] = self.scales
        other.scales[n:] = self.scale
        return other

    def copy(self) -> SurfaceDepth:
        """An independent estimate with the same evidence."""
        other = SurfaceDepth(self.n_keypoints, self.prior_sd, self.keypoint_sd, self.noise_m)
        other.numerator_m2 = self.numerator_m2.copy()
        other.denominator_m2 = self.denominator_m2.copy()
        other._totals = self._totals
        other.scales = self.scales.copy()
        return other
