"""``cometh fuse``: fuse a recorded ``measurements.jsonl`` into ``tracks.jsonl``.

Ticks run at ``k / rate`` from the first message's time to the last one's (the grid of
the simulator's truth). Messages are fed in file (arrival) order: before the tick at t
every message stamped up to ``t + lookahead`` has been added, as a live aggregator would
have received it by then.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from cometh.baselines import METHODS, Fuser, make_fuser
from cometh.cli._progress import progress
from cometh.errors import ConfigError
from cometh.fusion import Aggregator, FusionConfig
from cometh.io import Frame, Message, TrackWriter, read_measurements
from cometh.layouts import LAYOUTS


class FrameSink(Protocol):
    """Anything frames can be written to (a :class:`~cometh.io.TrackWriter`, a list holder)."""

    def write(self, frame: Frame) -> None: ...


def register(sub: Any) -> None:
    p = sub.add_parser(
        "fuse", help="fuse device measurements into tracked bodies", description=__doc__
    )
    p.add_argument("measurements", type=Path, help="measurements.jsonl")
    p.add_argument("--rig", type=Path, help="rig.json (enables range filtering and weights)")
    p.add_argument("--rate", type=float, default=30.0, help="output rate in Hz (default 30)")
    p.add_argument("--layout", default="body12", choices=sorted(LAYOUTS), help="output layout")
    p.add_argument("--config", type=Path, help="JSON file of FusionConfig fields")
    p.add_argument("--out", type=Path, required=True, help="tracks.jsonl to write")
    p.add_argument("--stats", action="store_true", help="print latency percentiles and counts")
    p.add_argument("--lookahead", type=float, default=0.25, help="s of messages read ahead")
    p.add_argument("--method", default="cometh", choices=METHODS,
                   help="fuser: cometh (default) or a baseline (docs/baselines.md)")  # fmt: skip
    p.set_defaults(func=_fuse)


def run_fuse(
    messages: list[Message], agg: Fuser, rate_hz: float, lookahead_s: float = 0.25,
    out: FrameSink | None = None, show_progress: bool = False,
) -> list[float]:  # fmt: skip
    """Drive ``agg`` over ``messages`` (arrival order) at ``k / rate_hz``; returns the
    per-tick step latencies in seconds and writes each frame to ``out``."""
    if not messages:
        return []
    t0 = min(m.timestamp for m in messages)
    t1 = max(m.timestamp for m in messages)
    k0, k1 = math.ceil(t0 * rate_hz - 1e-9), math.floor(t1 * rate_hz + 1e-9)
    ticks = range(k0, k1 + 1)
    latencies = []
    i = 0
    # Arrival order is roughly timestamp order; feed until a message is beyond lookahead.
    frontier = np.maximum.accumulate(np.array([m.timestamp for m in messages]))
    for k in progress(ticks, len(ticks), "fuse", enabled=show_progress):
        t = k / rate_hz
        while i < len(messages) and frontier[i] <= t + lookahead_s:
            agg.add(messages[i])
            i += 1
        start = time.perf_counter()
        frame = agg.step(t)
        latencies.append(time.perf_counter() - start)
        if out is not None:
            out.write(frame)
    return latencies


def _fuse(args: argparse.Namespace) -> int:
    if args.rate <= 0:
        raise ConfigError(f"--rate must be positive, got {args.rate}")
    agg: Fuser
    if args.method == "cometh":
        config = FusionConfig.load(args.config) if args.config else FusionConfig()
        agg = make_fuser("cometh", args.rig, config, layout=args.layout)
    else:
        try:
            extra = json.loads(args.config.read_text(encoding="utf-8")) if args.config else None
        except (OSError, ValueError) as exc:
            raise ConfigError(f"cannot read config {args.config}: {exc}") from None
        agg = make_fuser(args.method, args.rig, extra, layout=args.layout)
    messages = list(read_measurements(args.measurements, on_error="skip"))
    with TrackWriter(args.out) as out:
        lat = run_fuse(messages, agg, args.rate, args.lookahead, out, show_progress=True)
    print(f"fused {len(messages)} messages into {len(lat)} frames -> {args.out}")
    if args.stats and lat and isinstance(agg, Aggregator):
        ms = np.array(lat) * 1e3
        s = agg.stats
        print(json.dumps({
            "ticks": len(lat),
            "latency_ms": {p: round(float(np.percentile(ms, q)), 3)
                           for p, q in (("p50", 50), ("p90", 90), ("p99", 99), ("max", 100))},
            "messages": s.messages, "rejected": s.rejected, "late": s.sync.late,
            "superseded": s.sync.superseded, "duplicate": s.sync.duplicate,
            "detections_used": s.detections_used, "detections_dropped": s.detections_dropped,
            "keypoints_removed": s.keypoints_removed, "swaps_corrected": s.swaps_corrected,
            "bodies_created": s.bodies_created, "bodies_deleted": s.bodies_deleted,
        }, indent=1))  # fmt: skip
    sys.stdout.flush()
    return 0
