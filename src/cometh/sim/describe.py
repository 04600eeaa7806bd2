"""Error statistics of a generated scene against its truth (``cometh simulate --describe``).

Per device, from the files of a scene directory:

- keypoint error: distance of every reported keypoint of a true detection to the true
  keypoint of the same name of the labelled person at the message's true capture time
  (truth interpolated linearly between its frames): median, 90th percentile, mean;
- outlier rate: fraction of those errors above a threshold (default 0.3 m);
- dropout: fraction of missing keypoints in true detections;
- miss rate: fraction of (message, person in view) pairs without a detection;
- swap rate: fraction of true detections with a left/right swap (labels);
- ghosts: false detections per message and as a fraction of all detections;
- timing: messages, skip rate (frames a busy device did not process) and drop rate
  (messages lost on the network, of those sent), both from ``scene.json``, rate
  (median interval of true capture times), capture jitter (SD of the capture times
  around the best frame grid), clock offset (median timestamp - true time), latency
  (arrival - true capture time: median and 90th percentile);
- effect rates: fraction of keypoints of true detections per effect code.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cometh.errors import FormatError
from cometh.io import load_rig, read_measurements, read_tracks
from cometh.io._jsonl import loads_strict

__all__ = ["CameraStats", "SceneDescription", "describe", "format_description"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CameraStats:
    """Statistics of one device (``"all"`` for the whole rig); lengths in m, times in s."""

    device: str
    messages: int
    captures: int | None
    skip_rate: float
    drop_rate: float
    rate_hz: float
    jitter_s: float
    clock_offset_s: float
    latency_median_s: float
    latency_p90_s: float
    detections: int
    ghosts: int
    ghosts_per_message: float
    ghost_fraction: float
    miss_rate: float
    dropout_rate: float
    error_median_m: float
    error_p90_m: float
    error_mean_m: float
    outlier_rate: float
    swap_rate: float
    effect_rates: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class SceneDescription:
    """The statistics of a scene directory."""

    directory: Path
    seed: int | None
    seconds: float | None
    layout: str
    truth_frames: int
    people: int
    outlier_threshold_m: float
    cameras: tuple[CameraStats, ...]
    overall: CameraStats


class _Truth:
    """Truth keypoints per person id on the truth time grid, interpolated at any time."""

    def __init__(self, path: Path) -> None:
        frames = list(read_tracks(path))
        if not frames:
            raise FormatError("no truth frames", source=str(path))
        self.layout = frames[0].layout
        self.times = np.array([f.timestamp for f in frames])
        ids = sorted({b.id for f in frames for b in f.bodies})
        K = len(frames[0].bodies[0].keypoints_m) if frames[0].bodies else 0
        if K == 0:
            K = max((len(b.keypoints_m) for f in frames for b in f.bodies), default=0)
        self.pos = {i: np.full((len(frames), K, 3), np.nan) for i in ids}
        for k, f in enumerate(frames):
            for b in f.bodies:
                self.pos[b.id][k] = b.keypoints_m

    def at(self, person: NDArray[np.intp], t: FloatArray) -> FloatArray:
        """(n, K, 3) truth of ``person`` (n,) at times ``t`` (n,); NaN where unknown."""
        any_pos = next(iter(self.pos.values()))
        out = np.full((t.size, any_pos.shape[1], 3), np.nan)
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 1)
        k1 = np.minimum(k + 1, len(self.times) - 1)
        span = np.where(k1 > k, self.times[k1] - self.times[k], 1.0)
        w = np.clip((t - self.times[k]) / span, 0.0, 1.0)[:, None, None]
        for pid, arr in self.pos.items():
            sel = person == pid
            if not sel.any():
                continue
            a, b = arr[k[sel]], arr[k1[sel]]
            mix = (1 - w[sel]) * a + w[sel] * b
            near = np.where(w[sel] < 0.5, a, b)
            out[sel] = np.where(np.isfinite(mix), mix, near)
        return out


def _stats(
    device: str,
    recs: list[dict[str, Any]],
    truth: _Truth,
    captures: int | None,
    skipped: int | None,
    nominal_rate: float | None,
    outlier_m: float,
) -> CameraStats:
    nan = float("nan")
    n_msg = len(recs)
    tt = np.array([r["true_time"] for r in recs])
    ts = np.array([r["timestamp"] for r in recs])
    arr = np.array([r["arrival_time"] for r in recs])
    rate = jitter = nan
    if n_msg > 2:
        st = np.sort(tt)
        rate = float(1.0 / np.median(np.diff(st)))
        grid_rate = nominal_rate or rate
        k = np.round((st - st[0]) * grid_rate)
        resid = st - st[0] - k / grid_rate
        jitter = float(np.std(resid - np.median(resid)))
    lat = arr - tt
    det_t, det_p, det_kp, n_ghost, n_true_det, swaps = [], [], [], 0, 0, 0
    in_view = missed = 0
    effects: Counter[str] = Counter()
    for r in recs:
        seen = set()
        for pid, kp, sw, eff in zip(
            r["person_ids"], r["keypoints"], r["swaps"], r["effects"], strict=True
        ):
            if pid < 0:
                n_ghost += 1
                continue
            seen.add(pid)
            n_true_det += 1
            swaps += bool(sw)
            effects.update(eff)
            det_t.append(r["true_time"])
            det_p.append(pid)
            det_kp.append(kp)
        in_view += len(r["in_view"])
        missed += len(set(r["in_view"]) - seen)
    err = np.zeros(0)
    dropout = nan
    if det_kp:
        kp = np.stack(det_kp)
        tru = truth.at(np.array(det_p, dtype=np.intp), np.array(det_t))
        reported = np.isfinite(kp[..., 0])
        dropout = float(1.0 - reported.mean())
        d = np.linalg.norm(kp - tru, axis=-1)
        err = d[reported & np.isfinite(d)]
    total_kp = sum(effects.values())
    n_det = n_true_det + n_ghost
    return CameraStats(
        device=device,
        messages=n_msg,
        captures=captures,
        skip_rate=skipped / captures if captures and skipped is not None else nan,
        drop_rate=float(1 - n_msg / (captures - (skipped or 0))) if captures else nan,
        rate_hz=rate,
        jitter_s=jitter,
        clock_offset_s=float(np.median(ts - tt)) if n_msg else nan,
        latency_median_s=float(np.median(lat)) if n_msg else nan,
        latency_p90_s=float(np.percentile(lat, 90)) if n_msg else nan,
        detections=n_true_det,
        ghosts=n_ghost,
        ghosts_per_message=n_ghost / n_msg if n_msg else nan,
        ghost_fraction=n_ghost / n_det if n_det else nan,
        miss_rate=missed / in_view if in_view else nan,
        dropout_rate=dropout,
        error_median_m=float(np.median(err)) if err.size else nan,
        error_p90_m=float(np.percentile(err, 90)) if err.size else nan,
        error_mean_m=float(err.mean()) if err.size else nan,
        outlier_rate=float((err > outlier_m).mean()) if err.size else nan,
        swap_rate=swaps / n_true_det if n_true_det else nan,
        effect_rates={k: v / total_kp for k, v in sorted(effects.items())} if total_kp else {},
    )


def describe(directory: str | Path, outlier_m: float = 0.3) -> SceneDescription:
    """Compute the statistics of the scene in ``directory``.

    Raises:
        FormatError: a missing or malformed file, or labels that do not match the
            measurements line for line.
    """
    d = Path(directory)
    for name in ("measurements.jsonl", "labels.jsonl", "groundtruth.jsonl"):
        if not (d / name).is_file():
            raise FormatError(
                f"missing {name} (is this a simulated scene directory?)", source=str(d)
            )
    scene: dict[str, Any] = {}
    if (d / "scene.json").is_file():
        scene = loads_strict((d / "scene.json").read_text(encoding="utf-8"))
    captures = {x["id"]: x.get("captures") for x in scene.get("devices", [])}
    skipped = {x["id"]: x.get("skipped") for x in scene.get("devices", [])}
    rates: dict[str, float] = {}
    if (d / "rig.json").is_file():
        rates = {dev.id: dev.rate_hz for dev in load_rig(d / "rig.json").devices}
    truth = _Truth(d / "groundtruth.jsonl")
    per: dict[str, list[dict[str, Any]]] = {}
    with open(d / "labels.jsonl", encoding="utf-8") as lf:
        for line_no, (msg, text) in enumerate(
            zip(read_measurements(d / "measurements.jsonl"), lf, strict=False), start=1
        ):
            lab = json.loads(text)
            if lab["device"] != msg.device or len(lab["person_ids"]) != len(msg.detections):
                raise FormatError(
                    "labels do not match the measurements", source=str(d), line=line_no
                )
            lab["keypoints"] = [det.keypoints_m for det in msg.detections]
            per.setdefault(msg.device, []).append(lab)
    cams = tuple(
        _stats(dev, per[dev], truth, captures.get(dev), skipped.get(dev), rates.get(dev), outlier_m)
        for dev in sorted(per, key=lambda s: (len(s), s))
    )
    all_recs = [r for dev in per for r in per[dev]]
    total = sum(c for c in captures.values() if c) or None
    total_skip = sum(c for c in skipped.values() if c) if skipped else None
    overall = _stats("all", all_recs, truth, total, total_skip, None, outlier_m)
    overall = CameraStats(**{**overall.__dict__, "rate_hz": float("nan"), "jitter_s": float("nan")})
    cfg = scene.get("config", {})
    return SceneDescription(
        d,
        scene.get("seed"),
        cfg.get("seconds"),
        truth.layout,
        int(truth.times.size),
        len(truth.pos),
        outlier_m,
        cams,
        overall,
    )


def _fmt(x: float, scale: float = 1.0, digits: int = 1) -> str:
    return "-" if x != x else f"{x * scale:.{digits}f}"


def format_description(desc: SceneDescription) -> str:
    """A readable report: one table row per device plus the whole rig."""
    head = (
        f"scene {desc.directory}: seed {desc.seed}, {desc.seconds} s, {desc.people} people, "
        f"{desc.truth_frames} truth frames, layout {desc.layout}"
    )
    cols = (
        "device",
        "msgs",
        "skip%",
        "drop%",
        "Hz",
        "jit ms",
        "offs ms",
        "lat50 ms",
        "lat90 ms",
        "err50 cm",
        "err90 cm",
        "mean cm",
        f">{desc.outlier_threshold_m:g}m %",
        "kp miss%",
        "det miss%",
        "swap%",
        "ghost/msg",
        "ghost%",
    )
    rows = []
    for c in (*desc.cameras, desc.overall):
        rows.append(
            (
                c.device,
                str(c.messages),
                _fmt(c.skip_rate, 100),
                _fmt(c.drop_rate, 100),
                _fmt(c.rate_hz),
                _fmt(c.jitter_s, 1e3, 2),
                _fmt(c.clock_offset_s, 1e3),
                _fmt(c.latency_median_s, 1e3),
                _fmt(c.latency_p90_s, 1e3),
                _fmt(c.error_median_m, 100),
                _fmt(c.error_p90_m, 100),
                _fmt(c.error_mean_m, 100),
                _fmt(c.outlier_rate, 100),
                _fmt(c.dropout_rate, 100),
                _fmt(c.miss_rate, 100),
                _fmt(c.swap_rate, 100),
                _fmt(c.ghosts_per_message, 1, 3),
                _fmt(c.ghost_fraction, 100),
            )
        )
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(cols)]
    lines = [head, "  ".join(h.rjust(w) for h, w in zip(cols, widths, strict=True))]
    lines += ["  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)) for r in rows]
    eff = desc.overall.effect_rates
    if eff:
        legend = {
            ".": "clean",
            "p": "partly occluded",
            "o": "hidden, reported",
            "f": "flying pixel",
            "b": "background depth",
            "n": "snapped",
            "m": "missing",
            "h": "hidden, missing",
        }
        parts = [f"{legend.get(k, k)} {v * 100:.1f}%" for k, v in eff.items()]
        lines.append("keypoint effects (true detections): " + ", ".join(parts))
    return "\n".join(lines)
