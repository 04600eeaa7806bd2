"""The input side every baseline fuser shares: validation, device check, Δ-window queue.

A baseline is written as a subclass of :class:`QueuedFuser` that implements ``step``;
``add`` is the same for all of them and mirrors :meth:`cometh.Aggregator.add`: a message
(a :class:`~cometh.io.Message` or its dict) is parsed, checked against the rig and
queued in a :class:`~cometh.fusion.sync.MeasurementQueue`, and ``False`` with a logged
reason is returned for anything that cannot be used.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from cometh.errors import CometError, ConfigError
from cometh.fusion.sync import MeasurementQueue, SyncStats
from cometh.io import Frame, Message, Rig, coerce_rig, parse_message
from cometh.layouts import Layout, convert, get_layout

__all__ = ["FuserStats", "QueuedFuser", "RigLike", "centroid", "config_from_any", "resolve_rig"]

log = logging.getLogger("cometh.baselines")

RigLike = Rig | str | Path | Mapping[str, Any] | None
"""A rig as :class:`cometh.Aggregator` takes it: parsed, a path, its dict, or ``None``."""


C = TypeVar("C")


def config_from_any(cls: type[C], config: C | Mapping[str, Any] | None) -> C:
    """``config`` if it is a ``cls``, a ``cls`` built from a dict of its fields, or the
    defaults for ``None``; :class:`ConfigError` (listing the valid fields) otherwise."""
    if config is None:
        return cls()
    if isinstance(config, cls):
        return config
    if isinstance(config, Mapping):
        names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        bad = sorted(set(config) - names)
        if bad:
            raise ConfigError(f"unknown {cls.__name__} field(s) {bad}; valid: {sorted(names)}")
        return cls(**dict(config))
    raise ConfigError(f"config must be a {cls.__name__} or a dict, got {type(config).__name__}")


def resolve_rig(rig: RigLike) -> Rig | None:
    """Parse ``rig`` (see :data:`RigLike`) into a :class:`Rig` or ``None``."""
    return coerce_rig(rig)


@dataclass
class FuserStats:
    """Counters of a baseline fuser (messages in, detections used, tracks born/dead)."""

    messages: int = 0
    rejected: int = 0
    ticks: int = 0
    detections_used: int = 0
    tracks_created: int = 0
    tracks_deleted: int = 0
    sync: SyncStats = field(default_factory=SyncStats)


class QueuedFuser:
    """Base class: validated, Δ-synchronised input in one output layout.

    Args:
        rig: the devices (unknown device ids are rejected), or ``None`` to accept any.
        window_s: synchronisation window Δ (s): at tick t the latest message of each
            device stamped in ``(t − Δ, t]`` is used, older ones are dropped.
        layout: output layout; every detection is converted to it by keypoint name.
        min_keypoints: detections with fewer finite keypoints (in ``layout``) are dropped.
    """

    def __init__(self, rig: RigLike, window_s: float, layout: str, min_keypoints: int) -> None:
        self.rig = resolve_rig(rig)
        self.layout: Layout = get_layout(layout)
        self.min_keypoints = int(min_keypoints)
        self.stats = FuserStats()
        self._queue = MeasurementQueue(float(window_s))
        self.stats.sync = self._queue.stats
        self._window_s = float(window_s)
        self._t: float | None = None
        self._last_frame = Frame(float("nan"), self.layout.name, [])

    def add(self, message: Message | Mapping[str, Any]) -> bool:
        """Validate and queue one device message; False (logged) when it cannot be used."""
        self.stats.messages += 1
        try:
            msg = message if isinstance(message, Message) else parse_message(dict(message))
        except (CometError, TypeError, ValueError) as exc:
            return self._reject(f"malformed message: {exc}")
        if not math.isfinite(msg.timestamp):
            return self._reject("timestamp is not finite")
        if self.rig is not None and self.rig.get(msg.device) is None:
            return self._reject(f"unknown device {msg.device!r}")
        if self._t is not None and msg.timestamp <= self._t - self._window_s:
            self._queue.stats.late += 1
            self.stats.rejected += 1
            return False
        return self._queue.push(msg)

    def _reject(self, reason: str) -> bool:
        self.stats.rejected += 1
        log.warning("message rejected: %s", reason)
        return False

    def _begin_tick(self, t: float) -> list[Message] | None:
        """Advance to tick ``t``: the synchronised messages (timestamp order), or ``None``
        when the tick is not after the previous one (logged; the caller returns the
        previous frame)."""
        if not math.isfinite(t) or (self._t is not None and t <= self._t):
            log.warning("step(%r) ignored: not a finite time after the previous tick", t)
            return None
        self._t = t
        self.stats.ticks += 1
        return sorted(self._queue.pop_ready(t), key=lambda m: m.timestamp)

    def detections(self, msg: Message) -> NDArray[np.float64]:
        """The usable detections of ``msg`` as (D, K, 3) in the output layout (NaN: missing)."""
        k = len(self.layout)
        if not msg.detections:
            return np.zeros((0, k, 3))
        kp = np.stack([d.keypoints_m for d in msg.detections])
        kp = convert(kp, msg.layout, self.layout)
        ok = np.isfinite(kp).all(axis=2).sum(axis=1) >= max(self.min_keypoints, 1)
        self.stats.detections_used += int(ok.sum())
        return np.asarray(kp[ok], dtype=float)


def centroid(keypoints_m: NDArray[np.floating]) -> NDArray[np.float64]:
    """Mean of the finite rows of ``keypoints_m`` (..., K, 3) -> (..., 3); NaN if none."""
    kp = np.asarray(keypoints_m, dtype=float)
    ok = np.isfinite(kp).all(axis=-1)
    n = ok.sum(axis=-1)
    s = np.where(ok[..., None], kp, 0.0).sum(axis=-2)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n[..., None] > 0, s / np.maximum(n, 1)[..., None], np.nan)
