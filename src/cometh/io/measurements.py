"""``measurements.jsonl``: one line per device message (see docs/formats.md).

Line schema::

    {"device": str, "timestamp": float, "layout": str,
     "detections": [{"keypoints": [[x, y, z] | null, ...], "confidence": [float, ...],
                     "descriptor": [float, ...]}]}

World frame, z up, metres, seconds. ``confidence`` and ``descriptor`` are optional; an
empty ``detections`` list means the device saw nobody. A keypoint whose coordinates or
confidence are ``NaN``/``Infinity`` is read as missing (NaN row, confidence 0) and
counted in ``ctx.nonfinite``; unknown fields are ignored.

``descriptor`` is an appearance vector of the detected person (a colour histogram, a
re-identification embedding): 1 to :data:`MAX_DESCRIPTOR_DIM` finite numbers, kept as
sent (the fuser normalises it). Unlike a keypoint, a descriptor cannot be partly
missing, so a non-finite entry, a wrong type, an empty or too long list is a
:class:`~cometh.errors.FormatError` naming the field, like any other bad field.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from cometh.io._jsonl import (
    Ctx,
    JsonlWriter,
    OnError,
    ReadStats,
    as_float,
    as_layout,
    as_list,
    as_points,
    as_str,
    as_unit_floats,
    get,
    iter_jsonl,
    keypoints_to_json,
)

__all__ = [
    "MAX_DESCRIPTOR_DIM",
    "Detection",
    "MeasurementWriter",
    "Message",
    "parse_message",
    "read_measurements",
    "write_measurements",
]

MAX_DESCRIPTOR_DIM = 1024
"""Longest accepted ``descriptor`` (entries)."""


@dataclass
class Detection:
    """One skeleton seen by a device.

    Attributes:
        keypoints_m: (K, 3) world positions in metres; NaN rows are missing keypoints.
        confidence: (K,) scores in [0, 1], or ``None`` when the device sends none.
        descriptor: (D,) appearance vector, 1 <= D <= :data:`MAX_DESCRIPTOR_DIM`, finite,
            any scale (the fuser L2-normalises it), or ``None`` when the device sends none.
    """

    keypoints_m: NDArray[np.float64]
    confidence: NDArray[np.float64] | None = None
    descriptor: NDArray[np.float64] | None = None

    def to_obj(self) -> dict[str, Any]:
        """The JSON object; a non-finite keypoint or confidence is written ``null`` / 0.

        Raises:
            ValueError: a descriptor that is not a non-empty 1-D array of at most
                :data:`MAX_DESCRIPTOR_DIM` finite numbers (it cannot be written in part).
        """
        kps, conf = keypoints_to_json(self.keypoints_m, self.confidence)
        obj: dict[str, Any] = {"keypoints": kps}
        if conf is not None:
            obj["confidence"] = conf
        if self.descriptor is not None:
            obj["descriptor"] = _descriptor_to_json(self.descriptor)
        return obj


def _descriptor_to_json(descriptor: NDArray[np.floating]) -> list[float]:
    """A descriptor as written: a list of floats.

    Raises:
        ValueError: not a 1-D array of 1 to :data:`MAX_DESCRIPTOR_DIM` finite numbers.
    """
    d = np.asarray(descriptor, dtype=float)
    if d.ndim != 1 or not 1 <= d.size <= MAX_DESCRIPTOR_DIM:
        raise ValueError(
            f"a descriptor must be 1-D with 1 to {MAX_DESCRIPTOR_DIM} entries, got shape {d.shape}"
        )
    if not np.isfinite(d).all():
        raise ValueError("a descriptor must hold finite numbers only")
    return [float(x) for x in d]


def _as_descriptor(v: Any, ctx: Ctx, field: str) -> NDArray[np.float64]:
    """1 to :data:`MAX_DESCRIPTOR_DIM` finite numbers -> (D,) array.

    Raises:
        FormatError: naming ``field`` (and the index of a bad entry).
    """
    lst = as_list(v, ctx, field)
    if not 1 <= len(lst) <= MAX_DESCRIPTOR_DIM:
        raise ctx.error(field, f"expected 1 to {MAX_DESCRIPTOR_DIM} numbers, got {len(lst)}")
    return np.array([as_float(c, ctx, f"{field}[{i}]") for i, c in enumerate(lst)])


@dataclass
class Message:
    """One device message: every skeleton a device saw at one capture time.

    Attributes:
        device: device id, as in ``rig.json``.
        timestamp: capture time in seconds (the device's clock).
        layout: keypoint layout name of every detection.
        detections: the skeletons; empty when the device saw nobody.
    """

    device: str
    timestamp: float
    layout: str
    detections: list[Detection] = field(default_factory=list)

    def to_obj(self) -> dict[str, Any]:
        return {
            "device": self.device,
            "timestamp": float(self.timestamp),
            "layout": self.layout,
            "detections": [d.to_obj() for d in self.detections],
        }


def parse_message(obj: Any, ctx: Ctx | None = None) -> Message:
    """Validate one decoded line and build a :class:`Message`.

    Keypoints whose coordinates or confidence are not finite (``NaN``/``Infinity`` in
    the file, or float nan/inf in a dict) become missing: NaN row, confidence 0. Their
    number is added to ``ctx.nonfinite`` once the message is accepted.

    Raises:
        FormatError: naming the source, line and field of the first problem.
    """
    ctx = ctx or Ctx("<message>", None)
    device = as_str(get(obj, "device", ctx), ctx, "device")
    timestamp = as_float(get(obj, "timestamp", ctx), ctx, "timestamp")
    layout = as_layout(get(obj, "layout", ctx), ctx, "layout")
    dets = []
    nonfinite = 0
    for j, d in enumerate(as_list(get(obj, "detections", ctx), ctx, "detections")):
        f = f"detections[{j}]"
        kp, bad = as_points(get(d, "keypoints", ctx, f + "."), len(layout), ctx, f + ".keypoints")
        conf_raw = get(d, "confidence", ctx, f + ".", required=False)
        conf = None
        if conf_raw is not None:
            conf, bad_conf = as_unit_floats(conf_raw, len(layout), ctx, f + ".confidence")
            bad |= bad_conf
            kp[bad] = np.nan
            conf[bad] = 0.0
        desc_raw = get(d, "descriptor", ctx, f + ".", required=False)
        desc = None if desc_raw is None else _as_descriptor(desc_raw, ctx, f + ".descriptor")
        nonfinite += int(bad.sum())
        dets.append(Detection(kp, conf, desc))
    ctx.nonfinite += nonfinite
    return Message(device, timestamp, layout.name, dets)


def read_measurements(
    path: str | Path | IO[str] | IO[bytes],
    on_error: OnError = "raise",
    *,
    stats: ReadStats | None = None,
) -> Iterator[Message]:
    """Stream the messages of a ``measurements.jsonl`` file, in file (arrival) order.

    Args:
        path: file path or open stream.
        on_error: ``"raise"`` stops at the first bad line with a
            :class:`~cometh.errors.FormatError`; ``"skip"`` logs and skips it.
        stats: a :class:`~cometh.io.ReadStats` to count lines, skips and non-finite
            keypoints in.
    """
    return iter_jsonl(path, parse_message, on_error, stats=stats)


class MeasurementWriter(JsonlWriter):
    """Writer of ``measurements.jsonl`` (``with MeasurementWriter(p) as w: ...``): atomic
    by default, ``atomic=False`` streams and flushes line by line (see
    :class:`~cometh.io._jsonl.JsonlWriter`)."""

    def __init__(self, path: str | Path, *, atomic: bool = True) -> None:
        super().__init__(path, Message.to_obj, atomic=atomic)


def write_measurements(path: str | Path, messages: Iterable[Message]) -> None:
    """Write messages to ``path`` in the given order (atomically)."""
    with MeasurementWriter(path) as w:
        for m in messages:
            w.write(m)
