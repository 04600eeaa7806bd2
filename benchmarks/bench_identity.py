"""Identity benchmark: id switches by kind, IDF1, AssA, HOTA and MPJPE on hard scenes.

Run: ``.venv/bin/python benchmarks/bench_identity.py [--seconds 30] [--seeds 0 1 2]
[--kinds encounters absences twins] [--cameras 3 5] [--config JSON] [--fuser-src DIR]
[--scenes DIR] [--json FILE] [--sim-set JSON]``.

Scene kinds (simulated with this checkout's simulator, ``--seconds`` long):

- ``encounters``: 7 people with close encounters (passing, crossing, walking side by
  side: the population fields where the ``crowd`` preset differs from ``panoptic``,
  ``encounter_prob`` 0.5 and ``min_separation_m`` 0.25 m), nobody entering or leaving;
  the error models of ``panoptic``, ``crowd`` (the preset itself, but nobody entering or
  leaving) and ``harsh``; 3 and 5 cameras.
- ``absences``: the ``absences`` preset, people stepping out by the door and coming back
  or going where no camera sees (and entering late or leaving early, as in
  ``panoptic``); 1, 3 and 7 people; 1, 2, 3 and 5 cameras.
- ``twins``: the ``encounters`` scene on ``panoptic`` noise with one near-identical pair
  (``population.twin_pairs`` 1: truth people 0 and 1); 3 and 5 cameras; also prints, per
  seed, the wrong transfers between the two twins.

``--cameras`` replaces every kind's camera counts. Each scene is fused by
``benchmarks/fuse_with.py`` (one subprocess whose ``PYTHONPATH`` is ``--fuser-src``,
default this checkout's ``src``; ``git worktree add /tmp/base <commit>`` and
``--fuser-src /tmp/base/src`` measure an older fuser on the same scenes) with the
``FusionConfig`` overrides of ``--config``, and scored here by ``cometh.eval.evaluate``
against the truth, beside the average of views associated by the simulator's true labels
(``cometh.eval.reference.average_of_views``: an id oracle). Every column is the mean over
seeds of the per-scene figure: IDF1, AssA, HOTA (standard) in percent; IDSW (CLEAR, at
similarity 0.5), IDSW per truth person-minute, wrong transfers and new ids
(``cometh.eval.transfers``; returns = IDSW − transfers − new ids); MPJPE in cm.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from cometh.eval import EvaluationResult, evaluate
from cometh.eval.reference import average_of_views, read_labels
from cometh.io import read_measurements, read_tracks
from cometh.sim import load_config, preset, simulate
from fuse_with import ROOT, fuse_scenes

KINDS = ("encounters", "absences", "twins")
COLUMNS = ("IDF1", "AssA", "HOTA", "IDSW", "IDSW/p-min", "transfers", "new ids", "MPJPE cm")
METHODS = ("COMETH", "views (id oracle)")


def close_overrides() -> dict[str, Any]:
    """Population fields of close encounters, nobody entering or leaving: those of the
    ``crowd`` preset where it differs from ``panoptic``."""
    crowd, base = preset("crowd").population, preset("panoptic").population
    over = {f"population.{f.name}": getattr(crowd, f.name) for f in fields(crowd)
            if getattr(crowd, f.name) != getattr(base, f.name)}  # fmt: skip
    return {**over, "population.enter_prob": 0.0, "population.leave_prob": 0.0}


@dataclass(frozen=True)
class Cell:
    """One row group of the table: a scene kind, its variant and a camera count."""

    kind: str
    variant: str  # e.g. "harsh" or "3 people"
    preset: str
    people: int
    cameras: int
    overrides: tuple[tuple[str, Any], ...]

    def scene_name(self, seconds: float, seed: int) -> str:
        v = self.variant.replace(" ", "")
        return f"{self.kind}_{v}_{self.cameras}cam_{seconds:g}s_seed{seed}"


def cells(kinds: list[str], cameras: list[int] | None) -> list[Cell]:
    """The grid of scenes of ``kinds``; ``cameras`` replaces each kind's camera counts."""
    out = []
    close = tuple(close_overrides().items())
    for kind in kinds:
        if kind == "encounters":
            for name in ("panoptic", "crowd", "harsh"):
                out += [Cell(kind, name, name, 7, c, close) for c in cameras or [3, 5]]
        elif kind == "absences":
            for n in (1, 3, 7):
                out += [Cell(kind, f"{n} people", kind, n, c, ()) for c in cameras or [1, 2, 3, 5]]
        elif kind == "twins":
            twins = (*close, ("population.twin_pairs", 1))
            out += [Cell(kind, "panoptic", "panoptic", 7, c, twins) for c in cameras or [3, 5]]
        else:
            raise SystemExit(f"unknown scene kind {kind!r}; kinds: {', '.join(KINDS)}")
    return out


def twin_exchanges(r: EvaluationResult) -> int:
    """Wrong transfers between truth people 0 and 1 (the simulator's first twin pair)."""
    e = r.id_events
    ends = [{int(e.gt_labels[x.from_gt]), int(e.gt_labels[x.to_gt])} for x in e.transfers]
    return sum(1 for pair in ends if pair == {0, 1})


def figures(r: EvaluationResult) -> dict[str, float]:
    """The table's figures of one evaluation (fractions in [0, 1], MPJPE in metres)."""
    e = r.id_events
    return {
        "idf1": r.identity.idf1,
        "assa": r.hota.assa,
        "hota": r.hota.hota,
        "idsw": float(r.clear.idsw),
        "idsw_per_min": e.per_minute(e.id_changes),
        "wrong_transfers": float(e.wrong_transfers),
        "new_ids": float(e.new_ids),
        "returns": float(e.returns),
        "mpjpe_m": r.pose.mpjpe_m,
        "twin_exchanges": float(twin_exchanges(r)),
    }


def score(scene: Path, tracks: Path) -> tuple[EvaluationResult, EvaluationResult]:
    """COMETH's tracks and the id-oracle average of views, scored against the truth."""
    truth = list(read_tracks(scene / "groundtruth.jsonl"))
    messages = list(read_measurements(scene / "measurements.jsonl"))
    views = average_of_views(messages, read_labels(scene / "labels.jsonl"),
                             [f.timestamp for f in truth])  # fmt: skip
    return evaluate(list(read_tracks(tracks)), truth), evaluate(views, truth)


def row(cell: Cell, method: str, runs: list[dict[str, float]]) -> str:
    m = {k: float(np.mean([r[k] for r in runs])) for k in runs[0]}
    vals = [f"{100 * m['idf1']:.1f}", f"{100 * m['assa']:.1f}", f"{100 * m['hota']:.1f}",
            f"{m['idsw']:.1f}", f"{m['idsw_per_min']:.3f}", f"{m['wrong_transfers']:.1f}",
            f"{m['new_ids']:.1f}", f"{100 * m['mpjpe_m']:.2f}"]  # fmt: skip
    return (
        f"| {cell.kind} | {cell.variant} | {cell.cameras} | {method} | " + " | ".join(vals) + " |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--kinds", nargs="+", choices=KINDS, help="default: all")
    ap.add_argument("--cameras", type=int, nargs="+", help="camera counts (all kinds)")
    ap.add_argument("--config", default="{}", help="FusionConfig fields as a JSON object")
    ap.add_argument("--fuser-src", type=Path, default=ROOT / "src")
    ap.add_argument("--scenes", type=Path, help="keep scenes here and reuse existing ones")
    ap.add_argument("--json", type=Path, help="write every per-scene figure to this file")
    ap.add_argument("--sim-set", default="{}",
                    help='simulator overrides for every scene as a JSON object, e.g. '
                         '\'{"device.descriptor_dim": 16}\' (appearance descriptors)')  # fmt: skip
    args = ap.parse_args()
    config = json.loads(args.config)
    sim_set = json.loads(args.sim_set)
    grid = cells(list(args.kinds or KINDS), args.cameras)
    t0 = time.perf_counter()
    results: dict[Cell, dict[str, list[dict[str, float]]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        base = args.scenes or Path(tmp)
        jobs = [(c, s, base / c.scene_name(args.seconds, s)) for c in grid for s in args.seeds]
        for k, (c, seed, scene) in enumerate(jobs, 1):
            if not (scene / "groundtruth.jsonl").exists():
                over = {"people": c.people, "cameras": c.cameras, "seconds": args.seconds}
                over = {**over, **dict(c.overrides), **sim_set}
                simulate(load_config(None, c.preset, over), seed, scene)
            print(f"  scene {k}/{len(jobs)} {scene.name} ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)  # fmt: skip
        tracks = {scene: Path(tmp) / f"{scene.name}_tracks.jsonl" for _, _, scene in jobs}
        fuse_scenes(list(tracks.items()), args.fuser_src, config)
        for k, (c, _, scene) in enumerate(jobs, 1):
            cell = results.setdefault(c, {m: [] for m in METHODS})
            for m, r in zip(METHODS, score(scene, tracks[scene]), strict=True):
                cell[m].append(figures(r))
            print(f"  scored {k}/{len(jobs)} {scene.name} ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)  # fmt: skip
    print(
        f"fuser {args.fuser_src}, config {config}, simulator {sim_set}; seeds {args.seeds}, "
        f"{args.seconds:g} s scenes; means over seeds; {time.perf_counter() - t0:.0f} s\n"
    )
    print("| kind | scene | cameras | method | " + " | ".join(COLUMNS) + " |")
    print("|---" * (4 + len(COLUMNS)) + "|")
    for c, methods in results.items():
        for m, runs in methods.items():
            print(row(c, m, runs))
    twins = [(c, runs) for c, methods in results.items() if c.kind == "twins"
             for runs in [methods["COMETH"]]]  # fmt: skip
    for c, runs in twins:
        n = [int(r["twin_exchanges"]) for r in runs]
        print(
            f"\ntwins, {c.cameras} cameras: wrong transfers between the twins per seed {n}; "
            f"ids exchanged in {sum(v > 0 for v in n)} of {len(n)} seeds"
        )
    if args.json:
        cells_out = [{"kind": c.kind, "variant": c.variant, "cameras": c.cameras,
                      "preset": c.preset, "overrides": dict(c.overrides), "methods": methods}
                     for c, methods in results.items()]  # fmt: skip
        meta = {"fuser_src": str(args.fuser_src), "config": config, "seeds": args.seeds,
                "sim_set": sim_set}  # fmt: skip
        out = {**meta, "seconds": args.seconds, "cells": cells_out}
        args.json.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
