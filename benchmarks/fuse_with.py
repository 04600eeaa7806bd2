"""Fuse simulated scenes with the fuser of any source tree (a shared helper of benchmarks).

``fuse_scenes(jobs, fuser_src, config)`` runs ONE Python subprocess whose ``PYTHONPATH``
is ``fuser_src`` (e.g. ``git worktree add /tmp/base <commit>``, then ``/tmp/base/src``)
and fuses every ``(scene_dir, tracks_out)`` of ``jobs`` with
``cometh.eval.compare.fuse_scene`` of that tree, so the same scenes can be fused by two
commits and scored by this one. One process for all scenes pays the import and the numba
compilation once. Progress goes to stderr.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

_FUSE = """
import json, sys, time
from cometh.eval.compare import fuse_scene
from cometh.io import write_tracks
jobs, cfg = json.loads(sys.argv[1]), json.loads(sys.argv[2]) or None
for k, (scene, out) in enumerate(jobs, 1):
    t0 = time.perf_counter()
    frames, _ = fuse_scene(scene, cfg)
    write_tracks(out, frames)
    print(f"  fused {k}/{len(jobs)} {scene} in {time.perf_counter() - t0:.1f} s",
          file=sys.stderr, flush=True)
"""


def fuse_scenes(
    jobs: Sequence[tuple[Path, Path]], fuser_src: Path = ROOT / "src", config: Any = None
) -> None:
    """Fuse each ``scene_dir/measurements.jsonl`` into ``tracks_out`` with ``fuser_src``'s
    fuser and the ``FusionConfig`` field overrides ``config`` (a dict, or None)."""
    if not jobs:
        return
    env = dict(os.environ, PYTHONPATH=str(fuser_src))
    payload = json.dumps([[str(s), str(o)] for s, o in jobs])
    subprocess.run([sys.executable, "-c", _FUSE, payload, json.dumps(config or {})],
                   check=True, env=env)  # fmt: skip
