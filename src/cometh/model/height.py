"""Stature and per-segment scale estimation from measured bone lengths (paper 3.3.1).

Each measurable bone b (a pair of landmarks fixed on one segment chain, e.g. knee and
ankle) has a length proportional to stature, ``L_b = p_b H`` (Drillis & Contini, see the
model file). A measured length therefore gives a stature estimate ``H_b = L_b / p_b``.
Estimates outside the plausible range are rejected, then those farther than
``rel_tol`` from their median; the height is the mean of the rest. Per-segment scale
factors are ``s_b = L_b / (p_b H)``, clipped to ``1 ± clip`` (the paper's ±5 %).

:class:`HeightEstimator` keeps a bounded window of bone lengths per bone, so a running
estimate costs the same after an hour as after a second.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from cometh.errors import ModelError
from cometh.layouts import Layout, get_layout
from cometh.model.definition import ModelDefinition, load_definition

__all__ = [
    "HeightEstimate",
    "HeightEstimator",
    "bone_lengths",
    "estimate_height",
    "robust_length",
]


@dataclass(frozen=True)
class HeightEstimate:
    """Result of a height estimation.

    Attributes:
        height_m: estimated stature, or NaN when no bone was usable.
        per_bone_m: stature implied by each usable bone (name -> m), rejected ones included.
        used: names of the bones that entered the mean.
        segment_scales: per-segment scale relative to ``height_m``, clipped; segments of
            bones that were not measured are absent (the caller uses 1, i.e. s_AVG).
    """

    height_m: float
    per_bone_m: dict[str, float]
    used: tuple[str, ...]
    segment_scales: dict[str, float] = field(default_factory=dict)

    @property
    def valid(self) -> bool:
        return bool(np.isfinite(self.height_m))


@dataclass(frozen=True)
class _BoneIndex:
    """Every measurable landmark pair of a layout: endpoints (M,), bone of each (M,)."""

    names: tuple[str, ...]
    a: NDArray[np.intp]
    c: NDArray[np.intp]
    bone: NDArray[np.intp]

    @classmethod
    def build(cls, layout: Layout, definition: ModelDefinition) -> _BoneIndex:
        names, a, c, bone = [], [], [], []
        for b in definition.bones:
            pairs = [(x, y) for x, y in b.pairs if x in layout and y in layout]
            if not pairs:
                continue
            names.append(b.name)
            for x, y in pairs:
                a.append(layout.index(x))
                c.append(layout.index(y))
                bone.append(len(names) - 1)
        arr = [np.array(v, dtype=np.intp) for v in (a, c, bone)]
        return cls(tuple(names), arr[0], arr[1], arr[2])

    def lengths(self, kp: NDArray[np.float64]) -> NDArray[np.float64]:
        """(..., K, 3) keypoints -> (..., M) lengths, NaN where an end is missing."""
        d = kp[..., self.a, :] - kp[..., self.c, :]
        return np.sqrt(np.einsum("...i,...i->...", d, d))


def bone_lengths(
    keypoints_m: NDArray[np.floating],
    layout: str | Layout,
    definition: ModelDefinition | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Measured lengths (m) of the model's bones, per bone name, from keypoints.

    Args:
        keypoints_m: (K, 3) or (T, K, 3) keypoints of ``layout``; NaN rows are missing.

    Returns:
        bone name -> 1-D array of every finite measurement (both sides, all frames).
    """
    lay = get_layout(layout)
    kp = np.asarray(keypoints_m, dtype=float)
    if kp.ndim == 2:
        kp = kp[None]
    if kp.ndim != 3 or kp.shape[1:] != (len(lay), 3):
        raise ModelError(
            f"keypoints of shape {kp.shape} do not fit layout '{lay.name}' ({len(lay)}, 3)"
        )
    index = _BoneIndex.build(lay, definition or load_definition())
    d = index.lengths(kp)  # (T, M)
    out: dict[str, NDArray[np.float64]] = {}
    for i, name in enumerate(index.names):
        vals = d[:, index.bone == i].ravel()
        out[name] = vals[np.isfinite(vals)]
    return out


def robust_length(samples_m: NDArray[np.floating], noise_std_m: float = 0.0) -> float:
    """One bone length (m) from repeated measurements.

    Without a noise model this is the median. With keypoint noise of known per-axis
    standard deviation σ on each end, the squared measured length has expectation
    ``L² + 6σ²`` (three axes, two endpoints), so the bias is removed as
    ``L = sqrt(mean(d²) − 6σ²)`` over the measurements within 3.5 scaled MADs of the median.
    """
    v = np.asarray(samples_m, dtype=float)
    med = float(np.median(v))
    if noise_std_m <= 0.0:
        return med
    mad = 1.4826 * float(np.median(np.abs(v - med))) or 1e-9
    inl = v[np.abs(v - med) <= 3.5 * mad]
    return float(np.sqrt(max(float(np.mean(inl**2)) - 6.0 * noise_std_m**2, 0.25 * med**2)))


def _combine(
    lengths: dict[str, float],
    definition: ModelDefinition,
    plausible_m: tuple[float, float],
    rel_tol: float,
    clip: float,
) -> HeightEstimate:
    props = {b.name: b for b in definition.bones}
    per_bone = {n: L / props[n].proportion for n, L in lengths.items() if np.isfinite(L)}
    ok = {n: h for n, h in per_bone.items() if plausible_m[0] <= h <= plausible_m[1]}
    if not ok:
        return HeightEstimate(float("nan"), per_bone, ())
    med = float(np.median(list(ok.values())))
    used = tuple(n for n, h in ok.items() if abs(h - med) <= rel_tol * med)
    if not used:  # two estimates far apart: keep the one nearer the median
        used = (min(ok, key=lambda n: abs(ok[n] - med)),)
    height = float(np.mean([ok[n] for n in used]))
    scales: dict[str, float] = {}
    for n in ok:  # every plausible bone scales its segments, clipped around s_AVG
        s = float(np.clip(ok[n] / height, 1.0 - clip, 1.0 + clip))
        for seg in props[n].segments:
            scales[seg] = s
    return HeightEstimate(height, per_bone, used, scales)


def estimate_height(
    keypoints_m: NDArray[np.floating],
    layout: str | Layout,
    *,
    definition: ModelDefinition | None = None,
    plausible_m: tuple[float, float] = (1.2, 2.3),
    rel_tol: float = 0.15,
    clip: float = 0.05,
    noise_std_m: float = 0.0,
) -> HeightEstimate:
    """Estimate stature from one skeleton (K, 3) or a sequence (T, K, 3).

    Each bone's length comes from its measurements by :func:`robust_length` (the median,
    or the noise-debiased mean of squares when ``noise_std_m``, the per-axis keypoint
    noise, is known), turned into a stature; implausible statures (outside
    ``plausible_m``) and those more than ``rel_tol`` (relative) from the median are
    rejected; the rest are averaged.
    """
    d = definition or load_definition()
    lengths = {
        n: robust_length(v, noise_std_m)
        for n, v in bone_lengths(keypoints_m, layout, d).items()
        if v.size
    }
    return _combine(lengths, d, plausible_m, rel_tol, clip)


class HeightEstimator:
    """Running stature estimate over the last ``window`` measurements of each bone.

    ``update`` adds one skeleton's bone lengths and returns the current estimate;
    memory and cost are bounded by ``window`` whatever the stream length.
    """

    def __init__(
        self,
        layout: str | Layout,
        *,
        window: int = 300,
        definition: ModelDefinition | None = None,
        plausible_m: tuple[float, float] = (1.2, 2.3),
        rel_tol: float = 0.15,
        clip: float = 0.05,
        noise_std_m: float = 0.0,
    ) -> None:
        if window < 1:
            raise ModelError(f"window must be at least 1, got {window}")
        self.layout = get_layout(layout)
        self.definition = definition or load_definition()
        self.plausible_m, self.rel_tol, self.clip = plausible_m, rel_tol, clip
        self.noise_std_m = noise_std_m
        self._hist: dict[str, deque[float]] = {
            b.name: deque(maxlen=window) for b in self.definition.bones
        }
        self._index = _BoneIndex.build(self.layout, self.definition)

    def add(self, keypoints_m: NDArray[np.floating]) -> None:
        """Add the bone lengths of one skeleton (K, 3) to the window."""
        kp = np.asarray(keypoints_m, dtype=float)
        if kp.shape != (len(self.layout), 3):
            raise ModelError(f"keypoints of shape {kp.shape} do not fit ({len(self.layout)}, 3)")
        d = self._index.lengths(kp)
        names = self._index.names
        for i in np.flatnonzero(np.isfinite(d)):
            self._hist[names[self._index.bone[i]]].append(float(d[i]))

    def update(self, keypoints_m: NDArray[np.floating]) -> HeightEstimate:
        """Add one skeleton (K, 3) and return the running estimate."""
        self.add(keypoints_m)
        return self.estimate()

    def estimate(self) -> HeightEstimate:
        """The estimate from the bone lengths in the window."""
        lengths = {
            n: robust_length(np.fromiter(h, float), self.noise_std_m)
            for n, h in self._hist.items()
            if h
        }
        return _combine(lengths, self.definition, self.plausible_m, self.rel_tol, self.clip)
