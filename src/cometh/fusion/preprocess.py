"""Pre-processing of device messages (paper 3.1): checks, filters and noise weights.

A detection becomes an :class:`Observation` in the aggregator's internal landmark space:
keypoints beyond the device's range (``max_range_m`` × ``range_scale``), below the
minimum confidence or non-finite are dropped, detections with fewer than
``min_keypoints`` keypoints are dropped, and each keypoint gets the weight
``confidence / σ(d)²`` with ``σ(d) = σ₀ + k d²`` (d: distance to the camera), or 1 with
the paper's identity weighting.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cometh.errors import CometError
from cometh.fusion.config import FusionConfig
from cometh.io import Device, Message
from cometh.layouts import get_layout

__all__ = ["Observation", "Preprocessed", "message_problem", "preprocess_message"]


@dataclass
class Observation:
    """One pre-processed detection in the internal landmark space.

    Attributes:
        device: its device id.
        keypoints_m: (N, 3) internal landmarks, NaN where not observed.
        weights: (N,) weights in 1/m², 0 where not observed.
    """

    device: str
    keypoints_m: NDArray[np.float64]
    weights: NDArray[np.float64]


@dataclass(frozen=True)
class Preprocessed:
    """The usable detections of one message and how many were dropped."""

    observations: list[Observation]
    dropped: int


def preprocess_message(
    msg: Message,
    device: Device | None,
    config: FusionConfig,
    layout_index: NDArray[np.intp],
    n_internal: int,
) -> Preprocessed:
    """Filter and weight the detections of ``msg``.

    Args:
        device: the message's device from the rig, or ``None`` (no range, equal distances).
        layout_index: for each keypoint of the message's layout, its internal index.
        n_internal: number of internal landmarks.
    """
    cfg = config
    if not msg.detections:
        return Preprocessed([], 0)
    kp = np.stack([d.keypoints_m for d in msg.detections])  # (D, K, 3)
    conf = np.stack([
        d.confidence if d.confidence is not None else np.ones(kp.shape[1])
        for d in msg.detections
    ])  # fmt: skip
    ok = np.isfinite(kp).all(axis=2) & (conf >= cfg.min_confidence) & (conf > 0)
    dist = np.zeros(conf.shape)
    if device is not None:
        diff = kp - device.position_m
        dist = np.sqrt(np.einsum("dkc,dkc->dk", diff, diff))
        limit = device.max_range_m if device.max_range_m is not None else cfg.max_range_m
        ok &= dist <= limit * cfg.range_scale  # NaN compares False
    if cfg.weighting == "identity":
        weight = ok.astype(float)
    else:
        sigma = cfg.noise_sigma0_m + cfg.noise_k_per_m * np.where(ok, dist, 0.0) ** 2
        weight = np.where(ok, conf / sigma**2, 0.0)
    enough = ok.sum(axis=1) >= max(cfg.min_keypoints, 1)
    out = []
    for d in np.flatnonzero(enough):
        x = np.full((n_internal, 3), np.nan)
        w = np.zeros(n_internal)
        x[layout_index[ok[d]]] = kp[d, ok[d]]
        w[layout_index] = weight[d]
        out.append(Observation(msg.device, x, w))
    return Preprocessed(out, int((~enough).sum()))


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
