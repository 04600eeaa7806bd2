"""``tracks.jsonl`` (fused output) and ``groundtruth.jsonl``: one line per time step.

Line schema (shared by both files)::

    {"timestamp": float, "layout": str,
     "bodies": [{"id": int, "keypoints": [[x, y, z] | null, ...],
                 "joint_angles": {dof: rad}, "height": m, "confidence": [float, ...]}]}

``joint_angles``, ``height`` and ``confidence`` are optional; further fields are kept
in :attr:`Body.extra` and written back unchanged.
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
    as_float,
    as_layout,
    as_list,
    as_points,
    as_unit_floats,
    get,
    iter_jsonl,
    points_to_json,
)

__all__ = ["Body", "Frame", "TrackWriter", "parse_frame", "read_tracks", "write_tracks"]

_KNOWN = {"id", "keypoints", "joint_angles", "height", "confidence"}


@dataclass
class Body:
    """One person at one time step.

    Attributes:
        id: persistent identity (never reused within a stream).
        keypoints_m: (K, 3) world positions in metres; NaN rows are missing.
        joint_angles: joint angle in radians by DOF name, or ``None``.
        height: stature in metres, or ``None``.
        confidence: (K,) per-keypoint confidence in [0, 1], or ``None``.
        extra: any further fields, kept verbatim.
    """

    id: int
    keypoints_m: NDArray[np.float64]
    joint_angles: dict[str, float] | None = None
    height: float | None = None
    confidence: NDArray[np.float64] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_obj(self) -> dict[str, Any]:
        obj: dict[str, Any] = {"id": int(self.id), "keypoints": points_to_json(self.keypoints_m)}
        if self.joint_angles is not None:
            obj["joint_angles"] = {k: float(v) for k, v in self.joint_angles.items()}
        if self.height is not None:
            obj["height"] = float(self.height)
        if self.confidence is not None:
            obj["confidence"] = [float(c) for c in self.confidence]
        obj.update(self.extra)
        return obj


@dataclass
class Frame:
    """Every body at one time step (seconds), in one layout."""

    timestamp: float
    layout: str
    bodies: list[Body] = field(default_factory=list)

    def to_obj(self) -> dict[str, Any]:
        return {
            "timestamp": float(self.timestamp),
            "layout": self.layout,
            "bodies": [b.to_obj() for b in self.bodies],
        }


def parse_frame(obj: Any, ctx: Ctx | None = None) -> Frame:
    """Validate one decoded line and build a :class:`Frame`.

    Raises:
        FormatError: naming the source, line and field of the first problem.
    """
    ctx = ctx or Ctx("<frame>", None)
    timestamp = as_float(get(obj, "timestamp", ctx), ctx, "timestamp")
    layout = as_layout(get(obj, "layout", ctx), ctx, "layout")
    bodies: list[Body] = []
    seen: set[int] = set()
    for j, b in enumerate(as_list(get(obj, "bodies", ctx), ctx, "bodies")):
        f = f"bodies[{j}]"
        bid = get(b, "id", ctx, f + ".")
        if isinstance(bid, bool) or not isinstance(bid, int):
            raise ctx.error(f + ".id", f"expected an integer id, got {bid!r}")
        if bid in seen:
            raise ctx.error(f + ".id", f"duplicate body id {bid} in one time step")
        seen.add(bid)
        kp = as_points(get(b, "keypoints", ctx, f + "."), len(layout), ctx, f + ".keypoints")
        angles = None
        raw = b.get("joint_angles")
        if raw is not None:
            if not isinstance(raw, dict):
                raise ctx.error(f + ".joint_angles", "expected an object of DOF name -> rad")
            angles = {str(k): as_float(v, ctx, f"{f}.joint_angles.{k}") for k, v in raw.items()}
        height = None
        if b.get("height") is not None:
            height = as_float(b["height"], ctx, f + ".height")
            if height <= 0:
                raise ctx.error(f + ".height", "height must be positive")
        conf = None
        if b.get("confidence") is not None:
            conf = as_unit_floats(b["confidence"], len(layout), ctx, f + ".confidence")
        extra = {k: v for k, v in b.items() if k not in _KNOWN}
        bodies.append(Body(bid, kp, angles, height, conf, extra))
    return Frame(timestamp, layout.name, bodies)


def read_tracks(path: str | Path | IO[str], on_error: OnError = "raise") -> Iterator[Frame]:
    """Stream the frames of a ``tracks.jsonl`` or ``groundtruth.jsonl`` file."""
    return iter_jsonl(path, parse_frame, on_error)


class TrackWriter(JsonlWriter):
    """Streaming writer of ``tracks.jsonl`` / ``groundtruth.jsonl``."""

    def __init__(self, path: str | Path) -> None:
        super().__init__(path, Frame.to_obj)


def write_tracks(path: str | Path, frames: Iterable[Frame]) -> None:
    """Write frames to ``path`` in the given order."""
    with TrackWriter(path) as w:
        for fr in frames:
            w.write(fr)
