"""Pre-processing of device messages (paper 3.1): checks, filters and noise weights.

Detections become :class:`Observations` in the aggregator's internal landmark space:
keypoints beyond the device's range (``max_range_m`` × ``range_scale``), below the
minimum confidence or non-finite are dropped, detections with fewer than
``min_keypoints`` keypoints are dropped, and each keypoint gets the weight
``confidence / σ(d)²`` with ``σ(d) = σ₀ + k d²`` (d: distance to the camera), or 1 with
the paper's identity weighting.

**Surface-to-centre correction.** A device whose rig entry sets ``surface_correction``
(a scale s > 0) reads depth at its 2D keypoints, on the body surface, which lies
between the camera and the joint: each of its keypoints p is moved away from the camera
centre c by the landmark's depth below the skin r (the model's ``surface`` radii, a
fraction of stature, times ``default_height_m``), ``p ← p + s r (p − c) / ‖p − c‖``.

**Appearance descriptors.** A detection's optional ``descriptor`` (docs/formats.md) is
stacked into :attr:`Observations.descriptors`, L2-normalised
(:func:`cometh.fusion.appearance.normalise`), NaN for a detection without one. The width
D is ``descriptor_dim`` when the caller fixes it (e.g. the first width of the stream),
else the width of the first descriptor of a kept detection of the call, in message
order; 0 when no detection has one (``descriptor_dim=0`` ignores descriptors). A
descriptor of another width, or one that cannot be normalised (zero, non-finite, not
1-D), becomes a NaN row and is counted in :attr:`Observations.descriptor_rejects`; this
module logs it at debug level only, so the caller, which sees every tick, should warn
once per stream.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from cometh.errors import CometError
from cometh.fusion.appearance import normalise
from cometh.fusion.config import FusionConfig
from cometh.fusion.kernels import filter_detections
from cometh.io import Detection, Device, Message
from cometh.layouts import get_layout

__all__ = ["Observations", "message_problem", "preprocess_message", "preprocess_messages"]

log = logging.getLogger(__name__)


def _no_descriptors() -> NDArray[np.float64]:
    return np.zeros((0, 0))


@dataclass(frozen=True)
class Observations:
    """Pre-processed detections in the internal landmark space, stacked.

    Attributes:
        keypoints_m: (M, N, 3) internal landmarks, NaN where not observed.
        weights: (M, N) weights in 1/m², 0 where not observed.
        devices: (M,) the device id of each detection.
        dropped: detections dropped for too few usable keypoints.
        descriptors: (M, D) unit-length appearance descriptors, a NaN row for a detection
            without a usable one; D = 0 (the default, an (M, 0) array) when none has one.
        descriptor_rejects: detections whose descriptor was present but set to NaN (a
            width other than D, zero, non-finite or not 1-D).
    """

    keypoints_m: NDArray[np.float64]
    weights: NDArray[np.float64]
    devices: tuple[str, ...]
    dropped: int = 0
    descriptors: NDArray[np.float64] = field(default_factory=_no_descriptors)
    descriptor_rejects: int = 0

    def __post_init__(self) -> None:
        m = len(self.devices)
        d = self.descriptors
        if d.shape == (0, 0) and m > 0:  # the default: no descriptors
            object.__setattr__(self, "descriptors", np.zeros((m, 0)))
        elif d.ndim != 2 or d.shape[0] != m:
            raise ValueError(f"descriptors must be ({m}, D), got shape {d.shape}")

    @property
    def descriptor_dim(self) -> int:
        """D, the width of :attr:`descriptors` (0: no descriptors)."""
        return int(self.descriptors.shape[1])

    @classmethod
    def empty(cls, n_internal: int, descriptor_dim: int = 0) -> Observations:
        return cls(
            np.zeros((0, n_internal, 3)),
            np.zeros((0, n_internal)),
            (),
            descriptors=np.zeros((0, descriptor_dim)),
        )

    @classmethod
    def concatenate(cls, parts: list[Observations], n_internal: int) -> Observations:
        """The detections of several messages, in order.

        D is that of the first part with descriptors; rows of parts without descriptors
        are NaN, and so are those of parts of another width (added to
        ``descriptor_rejects`` when they held a descriptor).
        """
        parts = [p for p in parts if p.devices]
        if not parts:
            return cls.empty(n_internal)
        if len(parts) == 1:
            return parts[0]
        dim = next((p.descriptor_dim for p in parts if p.descriptor_dim), 0)
        rejects = sum(p.descriptor_rejects for p in parts)
        rows = []
        for p in parts:
            if p.descriptor_dim == dim:
                rows.append(p.descriptors)
            else:
                rows.append(np.full((len(p.devices), dim), np.nan))
                if p.descriptor_dim:
                    rejects += int((~np.isnan(p.descriptors).all(axis=1)).sum())
        return cls(
            np.concatenate([p.keypoints_m for p in parts]),
            np.concatenate([p.weights for p in parts]),
            tuple(d for p in parts for d in p.devices),
            sum(p.dropped for p in parts),
            np.concatenate(rows),
            rejects,
        )


def _stack_descriptors(
    dets: Sequence[Detection], descriptor_dim: int | None
) -> tuple[NDArray[np.float64], int]:
    """(n, D) normalised descriptors of ``dets`` (NaN rows: none or unusable) and the number
    of detections that had one but it was unusable (see the module docstring)."""
    vecs: list[NDArray[np.float64] | None] = []
    for det in dets:
        v = None
        if det.descriptor is not None:
            try:
                v = np.asarray(det.descriptor, dtype=float)
            except (TypeError, ValueError, OverflowError):
                v = np.zeros((0, 0))  # unusable
        vecs.append(v)
    dim = descriptor_dim
    if dim is None:
        dim = next((v.size for v in vecs if v is not None and v.ndim == 1 and v.size), 0)
    raw = np.full((len(dets), dim), np.nan)
    for j, v in enumerate(vecs):
        if v is not None and dim and v.shape == (dim,):
            raw[j] = v
    out = normalise(raw)
    given = np.array([v is not None for v in vecs], dtype=bool)
    rejected = given & np.isnan(out).any(axis=1) if dim else given
    return out, int(rejected.sum())


def preprocess_message(
    msg: Message,
    device: Device | None,
    config: FusionConfig,
    layout_index: NDArray[np.intp],
    n_internal: int,
    radius_m: NDArray[np.float64] | None = None,
) -> Observations:
    """Filter, correct and weight the detections of ``msg``.

    Args:
        device: the message's device from the rig, or ``None`` (no range, equal distances).
        layout_index: for each keypoint of the message's layout, its internal index.
        n_internal: number of internal landmarks.
        radius_m: (n_internal,) depth below the skin of each internal landmark (m), for
            devices with ``surface_correction``; ``None``: no correction.
    """
    return preprocess_messages([msg], [device], config, [layout_index], n_internal, radius_m)


def preprocess_messages(
    messages: Sequence[Message],
    devices: Sequence[Device | None],
    config: FusionConfig,
    layout_indices: Sequence[NDArray[np.intp]],
    n_internal: int,
    radius_m: NDArray[np.float64] | None = None,
    descriptor_dim: int | None = None,
) -> Observations:
    """:func:`preprocess_message` for several messages at once (their detections in
    order), by the compiled :func:`cometh.fusion.kernels.filter_detections`.

    Args:
        devices: each message's device from the rig, or ``None``.
        layout_indices: for each message, the internal index of each layout keypoint.
        radius_m: as for :func:`preprocess_message`.
        descriptor_dim: the width D of :attr:`Observations.descriptors`; ``None``: that
            of the first descriptor of a kept detection (0 if none has one).
    """
    if descriptor_dim is not None and descriptor_dim < 0:
        raise ValueError(f"descriptor_dim must be >= 0 or None, got {descriptor_dim}")
    cfg = config
    msgs = [(m, dev, li) for m, dev, li in zip(messages, devices, layout_indices, strict=True)
            if m.detections]  # fmt: skip
    if not msgs:
        return Observations.empty(n_internal, descriptor_dim or 0)
    n_m = len(msgs)
    counts = [len(m.detections) for m, _, _ in msgs]
    sizes = [len(li) for _, _, li in msgs]
    n_k = max(sizes)
    dets = [d for m, _, _ in msgs for d in m.detections]
    ones = np.ones(n_k)
    if min(sizes) == n_k:  # one layout size (the usual case): stack all at once
        kp = np.array([d.keypoints_m for d in dets], dtype=float)
        conf = np.array([ones if d.confidence is None else d.confidence for d in dets], float)
    else:
        kp = np.full((len(dets), n_k, 3), np.nan)
        conf = np.zeros((len(dets), n_k))
        for r, d in enumerate(dets):
            k = len(d.keypoints_m)
            kp[r, :k] = d.keypoints_m
            conf[r, :k] = ones[:k] if d.confidence is None else d.confidence
    index = np.zeros((n_m, n_k), dtype=np.int64)
    centre = np.zeros((n_m, 3))
    located = np.zeros(n_m, dtype=bool)
    limit = np.full(n_m, np.inf)
    surface = np.zeros(n_m)
    for i, (_, dev, li) in enumerate(msgs):
        index[i, : len(li)] = li
        if dev is not None:
            centre[i] = dev.position_m
            located[i] = True
            rng = dev.max_range_m if dev.max_range_m is not None else cfg.max_range_m
            limit[i] = rng * cfg.range_scale
            if radius_m is not None:
                surface[i] = dev.surface_correction * cfg.surface_correction_scale
    radius = np.zeros(n_internal) if radius_m is None else np.asarray(radius_m, dtype=float)
    n_d = len(dets)
    x = np.full((n_d, n_internal, 3), np.nan)
    w = np.zeros((n_d, n_internal))
    enough = np.empty(n_d, dtype=bool)
    n_ok = filter_detections(
        kp, conf, np.repeat(np.arange(n_m, dtype=np.int64), counts), centre, located, limit,
        index, np.array(sizes, dtype=np.int64), surface, radius, cfg.min_confidence,
        cfg.weighting == "identity", cfg.noise_sigma0_m, cfg.noise_k_per_m,
        cfg.min_keypoints, x, w, enough,
    )  # fmt: skip
    devices_of = [m.device for (m, _, _), c in zip(msgs, counts, strict=True) for _ in range(c)]
    if descriptor_dim is None and all(d.descriptor is None for d in dets):
        desc, n_rej = np.zeros((n_ok, 0)), 0  # the usual case
    else:
        kept = dets if n_ok == n_d else [d for d, u in zip(dets, enough.tolist(), strict=True) if u]
        desc, n_rej = _stack_descriptors(kept, descriptor_dim)
        if n_rej:
            log.debug("%d descriptors unusable (width other than %d, zero or non-finite)",
                      n_rej, desc.shape[1])  # fmt: skip
    if n_ok == n_d:
        return Observations(x, w, tuple(devices_of), 0, desc, n_rej)
    use = enough.tolist()
    return Observations(
        x[enough], w[enough], tuple(d for d, u in zip(devices_of, use, strict=True) if u),
        n_d - n_ok, desc, n_rej,
    )  # fmt: skip


def message_problem(msg: Message) -> str:
    """Why an in-memory :class:`Message` (not parsed from JSON) cannot be used, or ''."""
    try:
        n = len(get_layout(msg.layout))
    except CometError as exc:
        return str(exc)
    for j, det in enumerate(msg.detections):
        kp = np.asarray(det.keypoints_m)
        if kp.shape != (n, 3):
            return f"detection {j} has keypoints of shape {kp.shape}, layout needs ({n}, 3)"
        if np.isinf(kp).any():
            return f"detection {j} has infinite coordinates"
        if det.confidence is not None and np.asarray(det.confidence).shape != (n,):
            return f"detection {j} has {np.size(det.confidence)} confidences, layout needs {n}"
    return ""
