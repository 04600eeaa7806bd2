"""``cometh evaluate``: score tracks against ground truth (HOTA, CLEAR, IDF1, id switches by
kind, MPJPE, PCK).

Both files may be in any registered layout; they are converted to ``--layout`` by
keypoint name. Frames pair by timestamp (nearest within ``--tolerance`` seconds); a truth
frame without an output frame counts all its people as missed. See docs/evaluation.md.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from cometh.cli._args import non_negative_float, positive_float
from cometh.cli._errors import NoUsableInput
from cometh.cli._paths import input_file
from cometh.cli._progress import progress
from cometh.eval import METRICS, EvaluationResult, evaluate
from cometh.io.tracks import read_tracks
from cometh.layouts import LAYOUTS

_TITLES = {
    "standard": "standard HOTA (Luiten et al. 2021, as TrackEval)",
    "paper": "the COMETH paper's HOTA variant (not comparable with standard HOTA)",
}


def register(sub: Any) -> None:
    p = sub.add_parser(
        "evaluate",
        help="score tracks against ground truth (HOTA, CLEAR, IDF1, MPJPE)",
        description=__doc__,
    )
    p.add_argument("tracks", type=Path, help="tracker output, tracks.jsonl")
    p.add_argument("--gt", type=Path, required=True, help="ground truth, groundtruth.jsonl")
    p.add_argument("--metric", default="standard", choices=METRICS, help="HOTA definition")
    p.add_argument(
        "--zero-distance",
        type=positive_float,
        default=1.0,
        metavar="M",
        help="mean keypoint error in m at which similarity reaches 0",
    )
    p.add_argument("--layout", default="body12", choices=sorted(LAYOUTS), help="layout to score in")
    p.add_argument(
        "--tolerance",
        type=non_negative_float,
        default=0.01,
        metavar="S",
        help="largest timestamp difference in s for frames to pair",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--per-joint", action="store_true", help="also give MPJPE per keypoint")
    p.add_argument("--per-alpha", action="store_true", help="table: also list every α")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``cometh evaluate``; returns the exit code."""
    tracks_path, truth_path = input_file(args.tracks), input_file(args.gt)
    tracks = list(progress(read_tracks(tracks_path), None, "reading tracks"))
    truth = list(progress(read_tracks(truth_path), None, "reading ground truth"))
    if not truth:
        raise NoUsableInput("no ground-truth frames to score against", truth_path)
    result = evaluate(
        tracks,
        truth,
        metric=args.metric,
        zero_distance=args.zero_distance,
        layout=args.layout,
        tolerance=args.tolerance,
    )
    if args.json:
        json.dump(result.to_dict(per_joint=args.per_joint), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(format_table(result, per_joint=args.per_joint, per_alpha=args.per_alpha))
    return 0


def _pct(x: float) -> str:
    """A fraction as percent, or a length in metres as centimetres; "-" for NaN."""
    return "-" if math.isnan(x) else f"{100.0 * x:.2f}"


def _rate(x: float) -> str:
    return "-" if math.isnan(x) else f"{x:.3f}"


def _minutes(x: float) -> str:
    return "unknown" if math.isnan(x) else f"{x:.2f}"


def _row(cells: list[str], width: int = 8) -> str:
    return "".join(c.rjust(width) for c in cells).rstrip() + "\n"


def format_table(result: EvaluationResult, *, per_joint: bool, per_alpha: bool) -> str:
    """The human-readable report: fractions in percent, distances in centimetres."""
    h, c, i, p, f = result.hota, result.clear, result.identity, result.pose, result.frames
    e = result.id_events
    lines = [
        f"{_TITLES[result.metric]}; layout {result.layout}, "
        f"zero distance {result.zero_distance_m:g} m, tolerance {result.tolerance_s:g} s\n",
        f"frames: {f.truth_frames} truth, {f.output_frames} output, {f.paired_frames} paired; "
        f"{f.truth_frames_unpaired} truth frames without output, "
        f"{f.output_frames_unpaired} output frames not scored\n",
        f"person-frames: {f.truth_bodies} truth, {f.output_bodies} output\n",
        "\n",
        _row(["HOTA", "DetA", "AssA", "LocA", "DetRe", "DetPr", "AssRe", "AssPr"]),
        _row(
            [_pct(v) for v in (h.hota, h.deta, h.assa, h.loca)]
            + [_pct(v) for v in (h.detre, h.detpr, h.assre, h.asspr)]
        ),
        f"mean over {h.alphas.size} α from {h.alphas[0]:.2f} to {h.alphas[-1]:.2f}; "
        f"HOTA(0) {_pct(h.hota_0)}, LocA(0) {_pct(h.loca_0)}, "
        f"HOTALocA(0) {_pct(h.hotaloca_0)}\n",
    ]
    if per_alpha:
        lines.append("\n")
        lines.append(_row(["α", "HOTA", "DetA", "AssA", "LocA", "TP", "FN", "FP"]))
        for k, a in enumerate(h.alphas):
            lines.append(
                _row(
                    [f"{a:.2f}"]
                    + [_pct(v[k]) for v in (h.hota_alpha, h.deta_alpha, h.assa_alpha)]
                    + [_pct(h.loca_alpha[k])]
                    + [str(int(v[k])) for v in (h.tp_alpha, h.fn_alpha, h.fp_alpha)]
                )
            )
    lines += [
        "\n",
        f"CLEAR and identity at similarity ≥ {c.threshold:g}:\n",
        _row(["MOTA", "MOTP", "MODA", "IDSW", "Frag", "TP", "FP", "FN", "MT", "PT", "ML"]),
        _row(
            [_pct(c.mota), _pct(c.motp), _pct(c.moda)]
            + [str(v) for v in (c.idsw, c.frag, c.tp, c.fp, c.fn, c.mt, c.pt, c.ml)]
        ),
        _row(["IDF1", "IDP", "IDR", "IDTP", "IDFP", "IDFN"]),
        _row([_pct(i.idf1), _pct(i.idp), _pct(i.idr), str(i.idtp), str(i.idfp), str(i.idfn)]),
        f"IDSW by kind, over {_minutes(e.person_minutes)} truth person-minutes:\n",
        _row(["transfer", "new", "return", "inherit", "shared", "IDSW/min", "xfer/min"], 10),
        _row(
            [str(v) for v in (e.wrong_transfers, e.new_ids, e.returns, e.inherited)]
            + [str(e.shared_output_ids)]
            + [_rate(e.per_minute(v)) for v in (e.id_changes, e.wrong_transfers)],
            10,
        ),
        "\n",
        f"pose over {p.num_pairs} matched person-frames (standard HOTA matches, α = 0.5):\n",
        _row(["MPJPE"] + [f"PCK@{100 * t:g}cm" for t in p.pck_thresholds_m], width=10),
        _row([_pct(p.mpjpe_m) + "cm"] + [_pct(v) for v in p.pck], width=10),
    ]
    if per_joint:
        lines.append("\n")
        width = max([8, *(len(n) for n in p.keypoint_names)]) + 2
        lines.append("keypoint".ljust(width) + "MPJPE (cm)\n")
        for name, v in zip(p.keypoint_names, p.mpjpe_per_keypoint_m, strict=True):
            lines.append(name.ljust(width) + _pct(float(v)).rjust(10) + "\n")
    return "".join(lines)
