"""Side-by-side scoring of COMETH and the average-of-views reference on a scene directory.

Used by ``cometh demo``, the accuracy benchmark and the accuracy regression tests, so the
three report the same numbers the same way.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cometh.eval.api import EvaluationResult, evaluate
from cometh.eval.reference import average_of_views, read_labels
from cometh.fusion import Aggregator, FusionConfig
from cometh.io import Frame, read_measurements, read_tracks

__all__ = ["Comparison", "compare_on_scene", "completeness", "fuse_scene"]


@dataclass(frozen=True)
class Comparison:
    """COMETH and the reference on one scene.

    Attributes:
        cometh, average: every metric of each.
        cometh_complete, average_complete: mean fraction of keypoints each output body
            gives (1.0: every body always has all keypoints).
        latencies_s: COMETH's per-tick step latency.
        frames: COMETH's output frames.
    """

    cometh: EvaluationResult
    average: EvaluationResult
    cometh_complete: float
    average_complete: float
    latencies_s: np.ndarray
    frames: list[Frame]


def completeness(frames: list[Frame]) -> float:
    """Mean over output bodies of the fraction of finite keypoints."""
    kp = [b.keypoints_m for f in frames for b in f.bodies]
    if not kp:
        return 0.0
    return float(np.mean([np.isfinite(k).all(axis=1).mean() for k in kp]))


class _Collect:
    def __init__(self) -> None:
        self.frames: list[Frame] = []

    def write(self, frame: Frame) -> None:
        self.frames.append(frame)


def fuse_scene(
    scene_dir: str | Path,
    config: FusionConfig | Mapping[str, Any] | None = None,
    rate_hz: float = 30.0,
    show_progress: bool = False,
) -> tuple[list[Frame], np.ndarray]:
    """Fuse ``scene_dir/measurements.jsonl`` with its rig; frames and step latencies (s)."""
    from cometh.cli.fuse import run_fuse  # the CLI's tick driver, one implementation

    d = Path(scene_dir)
    messages = list(read_measurements(d / "measurements.jsonl"))
    agg = Aggregator(rig=d / "rig.json", config=config)
    sink = _Collect()
    lat = run_fuse(messages, agg, rate_hz, out=sink, show_progress=show_progress)
    return sink.frames, np.asarray(lat)


def compare_on_scene(
    scene_dir: str | Path,
    config: FusionConfig | Mapping[str, Any] | None = None,
    show_progress: bool = False,
) -> Comparison:
    """Fuse a simulated scene and score COMETH and the average of views against its truth."""
    d = Path(scene_dir)
    truth = list(read_tracks(d / "groundtruth.jsonl"))
    frames, lat = fuse_scene(d, config, show_progress=show_progress)
    messages = list(read_measurements(d / "measurements.jsonl"))
    avg = average_of_views(messages, read_labels(d / "labels.jsonl"), [f.timestamp for f in truth])
    return Comparison(
        evaluate(frames, truth), evaluate(avg, truth), completeness(frames), completeness(avg),
        lat, frames,
    )  # fmt: skip
