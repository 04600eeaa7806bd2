"""Benchmark of the simulator: time to generate scenes, written to a temporary directory.

Goal (simulator issue): a 60 s, 7-person, 5-camera scene in under 30 s on the
development machine (2 cores). Also times the default scene (20 s, 3 people, 5 cameras)
that the fuser demo runs.

    python benchmarks/bench_sim.py            # both scenes, once each
    python benchmarks/bench_sim.py --repeat 3 # median of 3 runs
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

from cometh.sim.config import SimConfig
from cometh.sim.overrides import apply_overrides
from cometh.sim.scene import build_scene, write_scene

GOAL_S = 30.0


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def time_scene(seconds: float, people: int, cameras: int, seed: int) -> tuple[float, float, int]:
    """(build s, write s, messages) of one scene."""
    cfg = apply_overrides(SimConfig(), {"seconds": seconds, "people": people, "cameras": cameras})
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        scene = build_scene(cfg, seed)
        t1 = time.perf_counter()
        summary = write_scene(scene, tmp)
        t2 = time.perf_counter()
    return t1 - t0, t2 - t1, summary.messages


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, {cpu_model()}, Python {platform.python_version()}")
    ok = True
    for label, (s, p, c) in (
        ("default scene 20 s, 3 people, 5 cameras", (20.0, 3, 5)),
        ("goal scene 60 s, 7 people, 5 cameras", (60.0, 7, 5)),
    ):
        runs = [time_scene(s, p, c, args.seed + r) for r in range(args.repeat)]
        total = statistics.median(b + w for b, w, _ in runs)
        build = statistics.median(b for b, _, _ in runs)
        write = statistics.median(w for _, w, _ in runs)
        print(
            f"{label}: {total:.2f} s (build {build:.2f} s, write {write:.2f} s, "
            f"{runs[0][2]} messages; median of {args.repeat})"
        )
        if p == 7:
            ok = total < GOAL_S
            print(f"goal < {GOAL_S:.0f} s: {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
