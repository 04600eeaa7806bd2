"""Typed results of the benchmark: one :class:`JobResult` per fuser run, and the
aggregates the report shows (table 2, table 3, figure 5 latency bins, the verdict).

Scores are fractions in [0, 1] (the report shows percentages); HOTA figures are the mean
over α of the standard definition (Luiten et al. 2021) unless named ``paper_*`` (the
COMETH paper's variant, not comparable). Means are plain means over the runs of a cell.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "JobResult",
    "LatencyBin",
    "Table2Row",
    "Table3Row",
    "Trajectory",
    "Verdict",
    "latency_bins",
    "table2",
    "table3",
    "verdict",
]


@dataclass(frozen=True)
class Trajectory:
    """Top-down path of one identity: times (s) and world x, y (m) of its body centroid."""

    id: int
    t: list[float]
    x: list[float]
    y: list[float]


@dataclass(frozen=True)
class JobResult:
    """Every number of one run of ``method`` on ``cameras`` devices of one scene.

    Attributes:
        hota, deta, assa, loca: standard HOTA figures (means over α).
        paper_hota, paper_deta, paper_assa, paper_loca: the paper's variant.
        mpjpe_m: mean keypoint error of the α = 0.5 matches, m. idsw: identity switches.
        ticks: output frames. fuse_s: wall time of the fuser run, s.
        measurements: (ticks,) detections added before each step.
        latencies_ms: (ticks,) duration of each ``step``, ms.
        tracks, truth: trajectories (figure 4 scene only, else empty).
        error: why the run failed (then every score is NaN).
    """

    method: str
    scene: str
    people: int
    seed: int
    cameras: int
    devices: str
    seconds: float
    hota: float = math.nan
    deta: float = math.nan
    assa: float = math.nan
    loca: float = math.nan
    paper_hota: float = math.nan
    paper_deta: float = math.nan
    paper_assa: float = math.nan
    paper_loca: float = math.nan
    mpjpe_m: float = math.nan
    idsw: int = 0
    ticks: int = 0
    fuse_s: float = 0.0
    measurements: list[int] = field(default_factory=list)
    latencies_ms: list[float] = field(default_factory=list)
    tracks: list[Trajectory] = field(default_factory=list)
    truth: list[Trajectory] = field(default_factory=list)
    error: str | None = None


SCORES: tuple[str, ...] = (
    "loca", "deta", "assa", "hota", "paper_loca", "paper_deta", "paper_assa", "paper_hota",
    "mpjpe_m",
)  # fmt: skip
"""The per-run scores averaged into the tables."""


@dataclass(frozen=True)
class Table2Row:
    """Table 2: one method at one camera count, means over people, seeds and subsets."""

    method: str
    cameras: int
    runs: int
    scores: dict[str, float]


@dataclass(frozen=True)
class Table3Row:
    """Table 3: one method at one (people, cameras) cell, means over seeds and subsets."""

    method: str
    people: int
    cameras: int
    runs: int
    scores: dict[str, float]


@dataclass(frozen=True)
class LatencyBin:
    """Figure 5: step latency of ``method`` over the ticks that received
    ``measurements`` detections (mean and 99th percentile, ms)."""

    method: str
    measurements: int
    ticks: int
    mean_ms: float
    p99_ms: float


@dataclass(frozen=True)
class Verdict:
    """Whether COMETH's standard HOTA beats every other tracking method at every camera
    count ≥ 2, and one note per cell where it does not."""

    ahead: bool
    notes: list[str]


def _mean(vals: Sequence[float]) -> float:
    v = [x for x in vals if not math.isnan(x)]
    return float(np.mean(v)) if v else math.nan


def _ok(results: Sequence[JobResult]) -> list[JobResult]:
    return [r for r in results if r.error is None]


def table2(results: Sequence[JobResult]) -> list[Table2Row]:
    """Rows of table 2 in (method order of appearance, cameras) order."""
    cells: dict[tuple[str, int], list[JobResult]] = defaultdict(list)
    for r in _ok(results):
        cells[(r.method, r.cameras)].append(r)
    order = list(dict.fromkeys(r.method for r in results))
    return [
        Table2Row(m, c, len(rs), {s: _mean([getattr(r, s) for r in rs]) for s in SCORES})
        for (m, c), rs in sorted(cells.items(), key=lambda kv: (order.index(kv[0][0]), kv[0][1]))
    ]


def table3(results: Sequence[JobResult]) -> list[Table3Row]:
    """Rows of table 3 in (people, method, cameras) order."""
    cells: dict[tuple[str, int, int], list[JobResult]] = defaultdict(list)
    for r in _ok(results):
        cells[(r.method, r.people, r.cameras)].append(r)
    order = list(dict.fromkeys(r.method for r in results))
    keys = sorted(cells, key=lambda k: (k[1], order.index(k[0]), k[2]))
    return [
        Table3Row(m, p, c, len(cells[(m, p, c)]),
                  {s: _mean([getattr(r, s) for r in cells[(m, p, c)]]) for s in SCORES})
        for m, p, c in keys
    ]  # fmt: skip


def latency_bins(results: Sequence[JobResult], min_ticks: int = 5) -> list[LatencyBin]:
    """Figure 5: per method, latency binned by the number of incoming detections of a
    tick (bins with fewer than ``min_ticks`` ticks are left out)."""
    by: dict[tuple[str, int], list[float]] = defaultdict(list)
    for r in _ok(results):
        for n, ms in zip(r.measurements, r.latencies_ms, strict=True):
            by[(r.method, n)].append(ms)
    order = list(dict.fromkeys(r.method for r in results))
    out = []
    for (m, n), v in sorted(by.items(), key=lambda kv: (order.index(kv[0][0]), kv[0][1])):
        if len(v) >= min_ticks:
            a = np.asarray(v)
            out.append(LatencyBin(m, n, len(v), float(a.mean()), float(np.percentile(a, 99))))
    return out


def verdict(rows: Sequence[Table2Row], score: str = "hota") -> Verdict:
    """Compare COMETH with every other method except ``raw`` (no identities) on ``score``
    at each camera count ≥ 2; each note of a cell where COMETH is not ahead gives the
    DetA, AssA and LocA of both, which says whether detection or association lost."""
    by = {(r.method, r.cameras): r.scores for r in rows}
    notes = []
    cams = sorted({r.cameras for r in rows if r.cameras >= 2})
    others = sorted({r.method for r in rows} - {"cometh", "raw"})
    nan = dict.fromkeys(SCORES, math.nan)
    for c in cams:
        ours = by.get(("cometh", c), nan)
        for m in others:
            if (m, c) not in by:  # not run at this count: nothing to compare
                continue
            theirs = by[(m, c)]
            a, b = ours[score], theirs[score]
            if math.isnan(a) or math.isnan(b) or a <= b:
                parts = ", ".join(
                    f"{k} {ours[k]:.3f} vs {theirs[k]:.3f}" for k in ("deta", "assa", "loca")
                )
                notes.append(f"{c} cameras: COMETH {score} {a:.3f} is not above {m} {b:.3f} "
                             f"({parts})")  # fmt: skip
    return Verdict(not notes and bool(cams) and "cometh" in {r.method for r in rows}, notes)
