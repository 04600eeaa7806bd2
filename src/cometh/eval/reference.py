"""The reference every fuser is compared with: the plain average of each person's views.

With the simulator's truth labels (which detection is which person) the association is
perfect, and at each tick t each person's keypoints are the mean over devices of that
device's latest detection of the person stamped in ``(t − Δ, t]`` — the same
synchronisation window the fuser uses. No body model, no filtering: a keypoint nobody
saw at t is missing. Labels are for evaluation only; fusers never read them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from cometh.errors import FormatError
from cometh.io import Body, Frame, Message
from cometh.layouts import convert, get_layout

__all__ = ["MessageLabels", "average_of_views", "read_labels"]


@dataclass(frozen=True)
class MessageLabels:
    """The true person id of every detection of one message (-1: a ghost)."""

    device: str
    timestamp: float
    person_ids: tuple[int, ...]


def read_labels(path: str | Path) -> list[MessageLabels]:
    """Read ``labels.jsonl`` (one line per message, in the order of measurements.jsonl)."""
    out = []
    with open(path, encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
                out.append(
                    MessageLabels(str(obj["device"]), float(obj["timestamp"]),
                                  tuple(int(i) for i in obj["person_ids"]))
                )  # fmt: skip
            except (KeyError, TypeError, ValueError) as exc:
                raise FormatError(
                    f"bad label line: {exc!r}", source=str(path), line=lineno
                ) from None
    return out


def average_of_views(
    messages: Sequence[Message],
    labels: Sequence[MessageLabels],
    ticks_s: Iterable[float],
    *,
    window_s: float = 0.07,
    layout: str = "body12",
) -> list[Frame]:
    """Per tick, each labelled person's keypoints averaged over the devices that saw them.

    Args:
        messages: device messages (any order), ``labels`` aligned with them one to one.
        ticks_s: output times.
        window_s: Δ, as the fuser's synchronisation window.
        layout: output layout (detections are converted by keypoint name).
    """
    if len(messages) != len(labels):
        raise FormatError(f"{len(messages)} messages but {len(labels)} label lines")
    out_layout = get_layout(layout)
    # (timestamp, device, person id, keypoints) for every labelled detection
    items: list[tuple[float, str, int, NDArray[np.float64]]] = []
    for m, lab in zip(messages, labels, strict=True):
        if len(lab.person_ids) != len(m.detections):
            raise FormatError(
                f"message of {m.device} at {m.timestamp}: {len(m.detections)} detections "
                f"but {len(lab.person_ids)} labels"
            )
        for pid, det in zip(lab.person_ids, m.detections, strict=True):
            if pid >= 0:
                items.append(
                    (m.timestamp, m.device, pid, convert(det.keypoints_m, m.layout, out_layout))
                )
    items.sort(key=lambda it: it[0])
    times = np.array([it[0] for it in items])
    frames = []
    for t in ticks_s:
        lo, hi = np.searchsorted(times, [t - window_s, t], side="right")
        latest: dict[tuple[str, int], NDArray[np.float64]] = {}
        for ts, dev, pid, kp in items[lo:hi]:
            if ts > t - window_s:
                latest[(dev, pid)] = kp  # sorted by time: the latest wins
        people: dict[int, list[NDArray[np.float64]]] = {}
        for (_, pid), kp in latest.items():
            people.setdefault(pid, []).append(kp)
        bodies = []
        for pid in sorted(people):
            stack = np.stack(people[pid])
            ok = np.asarray(np.isfinite(stack).all(axis=2), dtype=bool)
            n = ok.sum(axis=0)
            mean = np.where(ok[:, :, None], stack, 0.0).sum(axis=0) / np.maximum(n, 1)[:, None]
            mean[n == 0] = math.nan
            if (n > 0).any():
                bodies.append(Body(pid, mean))
        frames.append(Frame(float(t), out_layout.name, bodies))
    return frames
