"""Body calibration on independent people: per-joint MPJPE and bias, proportion errors.

Run: ``.venv/bin/python benchmarks/bench_calibration.py [--kinds h36m independent]
[--cameras 1 3 5] [--seeds 0 1 2] [--seconds 20] [--fuser-src DIR] [--json FILE]``.

Scenes (``panoptic`` error model, simulated with this checkout's simulator):

- ``h36m``: the Human3.6M S9 clip of ../shared/data, one person with the clip's own
  skeleton (skipped with a message when the file is absent);
- ``independent``: 3 people whose proportions and keypoint placements are drawn from
  anthropometric tables, independently of the body model (``population.body =
  "anthropometric"``);
- ``model``: 3 people built from the body model itself (the simulator's former people).

The ``h36m`` scenes are fused with the ``h36m`` keypoint convention in and out
(:data:`KIND_CONFIG`: the clip's hip joints sit outside the model's, docs/model.md), as a
user fusing an estimator trained on Human3.6M would; ``--joint-centres`` fuses them as
joint centres, as before. ``--config`` overrides both.

Each scene is fused by ``cometh.eval.compare.fuse_scene`` in a subprocess whose
``PYTHONPATH`` is ``--fuser-src`` (default: this checkout's ``src``), so the same scenes
can be fused by an older commit (``git worktree add /tmp/base <commit>``, then
``--fuser-src /tmp/base/src``) and scored here. The reference is the average of each
person's views (associated by the truth labels). Scores (``cometh.sim.bias``): per joint
the MPJPE and the mean bias in the person's frame (forward, outward, up), left and right
pooled; the median over people and time of the fused minus true hip width, shoulder
width, trunk (mid-shoulder to mid-hip, and each side) and limb lengths; and the two
criteria of issue 15: lower-body minus upper-body MPJPE against the views' own
difference, and each joint's vertical bias against the views'.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from cometh.eval.reference import average_of_views, read_labels
from cometh.io import Message, read_measurements, read_tracks
from cometh.sim import load_config, simulate
from cometh.sim.bias import MatchedPairs, joint_errors, match_frames, proportion_errors

ROOT = Path(__file__).resolve().parents[1]
H36M = ROOT.parent / "shared/data/motion/h36m_s9_directions.csv"
UPPER = ("shoulder", "elbow", "wrist")
LOWER = ("hip", "knee", "ankle")
OUTLIER_EFFECTS = "bfng"
"""Simulator keypoint effects (cometh.sim.detector.EFFECTS) that are outliers of depth or
identity: background depth, flying pixel, snapped onto another person, ghost."""
KIND_CONFIG: dict[str, dict[str, Any]] = {
    "h36m": {"keypoint_convention": "h36m", "output_convention": "h36m"},
}
_FUSE = (
    "import sys, json\n"
    "from cometh.eval.compare import fuse_scene\n"
    "from cometh.io import write_tracks\n"
    "cfg = json.loads(sys.argv[3]) or None\n"
    "frames, _ = fuse_scene(sys.argv[1], cfg)\n"
    "write_tracks(sys.argv[2], frames)\n"
)


def scene_overrides(kind: str, cameras: int, seconds: float) -> dict[str, Any]:
    """The simulator overrides of a scene kind."""
    over: dict[str, Any] = {"cameras": cameras, "seconds": seconds}
    if kind == "h36m":
        over.update({"people": 1, "motion.files": [str(H36M)]})
    elif kind == "independent":
        over.update({"people": 3, "population.body": "anthropometric"})
    elif kind == "model":
        over.update({"people": 3})
    else:
        raise SystemExit(f"unknown scene kind {kind!r}; kinds: h36m, independent, model")
    return over


def fuse(scene: Path, out: Path, fuser_src: Path, config: dict[str, Any]) -> None:
    """Fuse ``scene`` into ``out`` with the fuser found in ``fuser_src``."""
    env = dict(os.environ, PYTHONPATH=str(fuser_src))
    subprocess.run([sys.executable, "-c", _FUSE, str(scene), str(out), json.dumps(config)],
                   check=True, env=env)  # fmt: skip


def without_outliers(messages: list[Message], labels_path: Path) -> list[Message]:
    """``messages`` with the keypoints the simulator labels as depth or identity outliers
    (effects :data:`OUTLIER_EFFECTS`) removed: an oracle's cleaning of the views."""
    out = []
    with open(labels_path, encoding="utf-8") as fh:
        lines = [json.loads(line) for line in fh if line.strip()]
    for m, lab in zip(messages, lines, strict=True):
        dets = []
        for det, eff in zip(m.detections, lab["effects"], strict=True):
            bad = np.array([c in OUTLIER_EFFECTS for c in eff], dtype=bool)
            dets.append(replace(det, keypoints_m=np.where(bad[:, None], np.nan, det.keypoints_m)))
        out.append(replace(m, detections=dets))
    return out


def score(scene: Path, tracks: Path, skip_s: float) -> tuple[MatchedPairs, ...]:
    """Matched pairs of the fused tracks, of the average of views and of the average of
    the views without their labelled outliers."""
    truth = list(read_tracks(scene / "groundtruth.jsonl"))
    ticks = [f.timestamp for f in truth]
    fused = list(read_tracks(tracks))
    messages = list(read_measurements(scene / "measurements.jsonl"))
    labels = read_labels(scene / "labels.jsonl")
    views = average_of_views(messages, labels, ticks)
    clean = average_of_views(without_outliers(messages, scene / "labels.jsonl"), labels, ticks)
    return tuple(match_frames(x, truth, skip_s=skip_s) for x in (fused, views, clean))


def summarise(fused: MatchedPairs, views: MatchedPairs, clean: MatchedPairs) -> dict[str, Any]:
    """Per joint type: MPJPE and bias of the three; proportion errors of the fused bodies;
    the two criteria against the views, and against the views without outliers."""
    jf, jv = joint_errors(fused).by_joint_type(), joint_errors(views).by_joint_type()
    jc = joint_errors(clean).by_joint_type()
    pf, pv = proportion_errors(fused), proportion_errors(views)
    joints = {
        j: {"cometh_mpjpe_m": jf[j][0], "views_mpjpe_m": jv[j][0],
            "clean_views_mpjpe_m": jc[j][0],
            "cometh_bias_m": jf[j][1].tolist(), "views_bias_m": jv[j][1].tolist(),
            "clean_views_bias_m": jc[j][1].tolist()}
        for j in jf
    }  # fmt: skip
    props = {
        n: {"cometh_error_m": float(pf.median_error_m[i]),
            "views_error_m": float(pv.median_error_m[pv.names.index(n)]),
            "truth_m": float(pf.truth_median_m[i])}
        for i, n in enumerate(pf.names)
    }  # fmt: skip

    def mean_of(table: dict[str, tuple[float, Any]], names: tuple[str, ...]) -> float:
        return float(np.mean([table[n][0] for n in names if n in table]))

    gap_c = mean_of(jf, LOWER) - mean_of(jf, UPPER)
    gap_v = mean_of(jv, LOWER) - mean_of(jv, UPPER)
    gap_k = mean_of(jc, LOWER) - mean_of(jc, UPPER)
    return {
        "pairs": len(fused),
        "joints": joints,
        "proportions": props,
        "lower_minus_upper_m": {"cometh": gap_c, "views": gap_v, "met": gap_c <= gap_v,
                                "clean_views": gap_k, "met_clean": gap_c <= gap_k},
        "vertical_bias_met": {j: bool(abs(jf[j][1][2]) <= abs(jv[j][1][2])) for j in jf},
        "vertical_bias_met_clean": {j: bool(abs(jf[j][1][2]) <= abs(jc[j][1][2])) for j in jf},
    }  # fmt: skip


def print_summary(title: str, s: dict[str, Any]) -> None:
    print(f"\n{title} ({s['pairs']} matched person-frames)")
    print("| joint | MPJPE cm: COMETH / views / clean views | COMETH bias fwd / out / up cm "
          "| views bias | clean views bias |")  # fmt: skip
    print("|---|---|---|---|---|")
    for j, r in s["joints"].items():
        bc, bv, bk = (" / ".join(f"{100 * v:+.1f}" for v in r[f"{w}_bias_m"])
                      for w in ("cometh", "views", "clean_views"))  # fmt: skip
        print(f"| {j} | {100 * r['cometh_mpjpe_m']:.2f} / {100 * r['views_mpjpe_m']:.2f} / "
              f"{100 * r['clean_views_mpjpe_m']:.2f} | {bc} | {bv} | {bk} |")  # fmt: skip
    print("| length | truth cm | COMETH error cm | views error cm |")
    print("|---|---|---|---|")
    for n, r in s["proportions"].items():
        print(f"| {n} | {100 * r['truth_m']:.1f} | {100 * r['cometh_error_m']:+.1f} "
              f"| {100 * r['views_error_m']:+.1f} |")  # fmt: skip
    g = s["lower_minus_upper_m"]
    for ref, key, tag in (("views", "views", ""), ("clean views", "clean_views", "_clean")):
        bad = [j for j, ok in s["vertical_bias_met" + tag].items() if not ok]
        print(
            f"against the {ref}: lower - upper MPJPE: COMETH {100 * g['cometh']:+.2f} cm, "
            f"{ref} {100 * g[key]:+.2f} cm -> {'met' if g['met' + tag] else 'NOT met'}; "
            f"vertical bias within theirs: {'met' if not bad else 'NOT met for ' + ', '.join(bad)}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kinds", nargs="+", default=["h36m", "independent"])
    ap.add_argument("--cameras", type=int, nargs="+", default=[1, 3, 5])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--skip-s", type=float, default=0.0, help="score from this time on")
    ap.add_argument("--fuser-src", type=Path, default=ROOT / "src")
    ap.add_argument("--config", default="{}", help="FusionConfig fields as a JSON object")
    ap.add_argument("--joint-centres", action="store_true",
                    help="fuse every kind as joint centres (no per-kind convention)")  # fmt: skip
    ap.add_argument("--scenes", type=Path, help="keep scenes here and reuse existing ones")
    ap.add_argument("--json", type=Path, help="write every figure to this file")
    args = ap.parse_args()
    config = json.loads(args.config)
    per_kind = {} if args.joint_centres else KIND_CONFIG
    results: dict[str, Any] = {"fuser_src": str(args.fuser_src), "config": config,
                               "kind_config": per_kind}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        base = args.scenes or Path(tmp)
        for kind in args.kinds:
            if kind == "h36m" and not H36M.exists():
                print(f"\nskipping h36m: {H36M} not found (it is only in the workspace)")
                continue
            for cams in args.cameras:
                parts: list[list[MatchedPairs]] = [[], [], []]
                for seed in args.seeds:
                    scene = base / f"{kind}_{cams}cam_{args.seconds:g}s_seed{seed}"
                    if not (scene / "groundtruth.jsonl").exists():
                        over = scene_overrides(kind, cams, args.seconds)
                        simulate(load_config(None, "panoptic", over), seed, scene)
                    tracks = Path(tmp) / f"{scene.name}_tracks.jsonl"
                    fuse(scene, tracks, args.fuser_src, {**per_kind.get(kind, {}), **config})
                    for part, pairs in zip(parts, score(scene, tracks, args.skip_s), strict=True):
                        part.append(pairs)
                s = summarise(*(MatchedPairs.concatenate(p) for p in parts))
                results[f"{kind}/{cams}"] = s
                print_summary(f"{kind}, {cams} camera(s), seeds {args.seeds}, "
                              f"{args.seconds:g} s", s)  # fmt: skip
                sys.stdout.flush()
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
