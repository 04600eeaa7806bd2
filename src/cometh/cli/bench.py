"""``cometh bench``: the paper's comparisons (tables 2-3, figures 4-5) on simulated scenes.

Runs COMETH, the OpenPTrack- and BeFine-style baselines and the raw per-camera output
over camera counts, people and seeds, scores each run with both HOTA variants and MPJPE,
and writes ``DIR/report.html`` with CSV and JSON of every number. ``--quick`` is a small
grid (cameras 1, 2, 3, 5 x 2, 3, 7 people x one seed x 10 s) for a few minutes' run.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

from cometh.baselines import METHODS
from cometh.errors import ConfigError


def register(sub: Any) -> None:
    p = sub.add_parser("bench", help="compare COMETH with the baselines (HTML report)",
                       description=__doc__)  # fmt: skip
    p.add_argument("--quick", action="store_true", help="the small grid (under 3 minutes)")
    p.add_argument("--out", type=Path, default=Path("bench-report"), help="output folder")
    p.add_argument("--workers", type=int, help="worker processes (default: all cores)")
    p.add_argument("--ray", metavar="ADDRESS", help="run on the Ray cluster at ADDRESS")
    p.add_argument("--methods", nargs="+", choices=METHODS, help="methods (default: all)")
    p.add_argument("--seeds", type=int, help="number of seeds (overrides the grid's)")
    p.add_argument("--seconds", type=float, help="scene duration (overrides the grid's)")
    p.add_argument("--motion", nargs="+", metavar="CSV", help="mocap clip(s) for the scenes")
    p.set_defaults(func=_bench)


def _bench(args: argparse.Namespace) -> int:
    from cometh.bench import full_grid, quick_grid, run_grid, write_report

    grid = quick_grid() if args.quick else full_grid()
    changes: dict[str, Any] = {}
    if args.methods:
        changes["methods"] = tuple(args.methods)
    if args.seeds is not None:
        if args.seeds < 1:
            raise ConfigError(f"--seeds must be at least 1, got {args.seeds}")
        changes["seeds"] = tuple(range(args.seeds))
    if args.seconds is not None:
        if args.seconds <= 0:
            raise ConfigError(f"--seconds must be positive, got {args.seconds}")
        changes["seconds"] = args.seconds
    if args.motion:
        changes["motion_files"] = tuple(str(Path(m).resolve()) for m in args.motion)
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    grid = dataclasses.replace(grid, **changes)
    show = sys.stderr.isatty()
    start = time.monotonic()

    def progress(done: int, total: int, label: str) -> None:
        if show:
            filled = int(30 * done / max(total, 1))
            sys.stderr.write(f"\rbench [{'#' * filled}{' ' * (30 - filled)}] {done}/{total} "
                             f"{time.monotonic() - start:5.0f}s {label[:40]:<40}")  # fmt: skip
            sys.stderr.flush()

    results = run_grid(grid, args.out, args.workers, args.ray, progress)
    if show:
        sys.stderr.write("\n")
    files = write_report(results, grid, args.out, time.monotonic() - start)
    print(f"{len(results)} runs in {time.monotonic() - start:.0f} s -> {files.html}")
    v = files.verdict
    print("COMETH ahead on standard HOTA at every camera count >= 2" if v.ahead
          else "COMETH not ahead everywhere:\n  " + "\n  ".join(v.notes))  # fmt: skip
    return 0
