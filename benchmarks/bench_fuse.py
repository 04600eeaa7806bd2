"""Aggregator.step latency with 7 people and 5 cameras, and its stability over a long stream.

Run: ``.venv/bin/python benchmarks/bench_fuse.py [--minutes 10]`` (the recorded
figures used ``--minutes 60``).

1. A 60 s simulated scene (7 people, 5 cameras, ``panoptic`` errors) is fused on one core
   (the process is pinned to CPU 0); per-tick ``Aggregator.step`` latency is reported as
   wall-clock and thread CPU time, p50 / p90 / p99, with the number of incoming
   measurements per tick.
2. The same scene is replayed back to back, shifted in time, for ``--minutes`` of stream;
   per replayed minute the p50 / p99 step latency and the process's resident memory are
   printed, so a drift in either shows.
"""

from __future__ import annotations

import argparse
import copy
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from cometh.fusion import Aggregator
from cometh.io import read_measurements
from cometh.sim import load_config, simulate


def rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def drive(
    agg: Aggregator, messages: list, t0: float, t1: float, offset: float
) -> tuple[list, list, list]:  # type: ignore[type-arg]
    """Feed messages (shifted by offset) and tick at k/30 in [t0, t1); latencies."""
    wall, cpu, counts = [], [], []
    i = 0
    for k in range(int(np.ceil(t0 * 30)), int(np.floor(t1 * 30))):
        t = k / 30
        n = 0
        while i < len(messages) and messages[i].timestamp + offset <= t + 0.25:
            m = copy.copy(messages[i])
            m.timestamp = messages[i].timestamp + offset
            agg.add(m)
            i += 1
            n += 1
        w0, c0 = time.perf_counter(), time.thread_time()
        agg.step(t)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.thread_time() - c0)
        counts.append(n)
    return wall, cpu, counts


def pct(x: list, qs: tuple[int, ...] = (50, 90, 99)) -> str:  # type: ignore[type-arg]
    a = np.asarray(x) * 1e3
    return " / ".join(f"{np.percentile(a, q):.2f}" for q in qs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=float, default=10.0, help="length of the replayed stream")
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {0})
    with tempfile.TemporaryDirectory() as d:
        cfg = load_config(None, "panoptic", {"people": 7, "cameras": 5, "seconds": 60.0})
        simulate(cfg, args.seed, d)
        messages = list(read_measurements(Path(d) / "measurements.jsonl"))
        rig = Path(d) / "rig.json"
        print(f"machine: {platform.machine()}, {os.cpu_count()} cores, pinned to CPU 0; "
              f"python {platform.python_version()}")  # fmt: skip
        agg = Aggregator(rig=rig)
        t_end = max(m.timestamp for m in messages)
        wall, cpu, counts = drive(agg, messages, 0.0, t_end, 0.0)
        skip = 30  # the first second: bodies being born
        print(
            f"60 s scene, 7 people, 5 cameras: {len(wall)} ticks, "
            f"{np.mean(counts):.1f} messages and "
            f"{agg.stats.detections_used / max(agg.stats.ticks, 1):.1f} detections used per tick"
        )
        print(f"  step wall  p50 / p90 / p99 ms: {pct(wall[skip:])}")
        print(f"  step CPU   p50 / p90 / p99 ms: {pct(cpu[skip:])}")
        print("\nlong stream: the scene replayed back to back")
        print("minute  wall p50 / p99 ms  cpu p50 / p99 ms  RSS MB  bodies")
        agg = Aggregator(rig=rig)
        lap = 61.0
        for minute in range(int(args.minutes)):
            w, c, _ = drive(agg, messages, minute * lap, minute * lap + t_end, minute * lap)
            print(f"{minute + 1:6d}  {pct(w, (50, 99)):>17}  {pct(c, (50, 99)):>15}  "
                  f"{rss_mb():6.1f}  {len(agg.tracks)}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
