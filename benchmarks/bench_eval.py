"""Benchmark of ``cometh.eval.evaluate`` on a 60 s, 30 Hz, 7-person body12 scene.

The scene is synthetic and seeded (no simulator needed): seven people walk smooth paths
in a 6 m × 6 m room with swinging limbs; the "tracker output" is the truth plus 3 cm
noise, 5 % missing keypoints, 2 % missed people, short dropouts, a false-positive ghost
now and then, two identity swaps, one re-identification with a new id, ±2 ms timestamp
jitter and a few dropped output frames.

Prints the time of ``evaluate`` (in memory, best of several runs) for the standard and
the paper metric, and of reading both files and evaluating. Goal: standard under 2 s.

Run: ``python benchmarks/bench_eval.py``
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from cometh.eval import evaluate
from cometh.io.tracks import Body, Frame, write_tracks

RATE_HZ = 30.0
DURATION_S = 60.0
PEOPLE = 7
REPEATS = 5

# body12 (COCO 5..16) standing template, metres, z up, facing +x: (forward, left, up).
_TEMPLATE = np.array([
    [0.00, 0.19, 1.43], [0.00, -0.19, 1.43],  # shoulders
    [0.00, 0.22, 1.12], [0.00, -0.22, 1.12],  # elbows
    [0.02, 0.23, 0.86], [0.02, -0.23, 0.86],  # wrists
    [0.00, 0.10, 0.93], [0.00, -0.10, 0.93],  # hips
    [0.02, 0.11, 0.50], [0.02, -0.11, 0.50],  # knees
    [0.00, 0.11, 0.08], [0.00, -0.11, 0.08],  # ankles
])  # fmt: skip
_SWING = np.array([0, 0, 1, -1, 1.6, -1.6, 0, 0, -1, 1, -1.8, 1.8]) * 0.12  # forward swing


@dataclass(frozen=True)
class Scene:
    """Truth and output frames of the benchmark scene."""

    truth: list[Frame]
    output: list[Frame]


def _skeletons(rng: np.random.Generator, times: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, P, 12, 3) truth keypoints of PEOPLE walkers at ``times``."""
    n = times.size
    centre = rng.uniform(-1.5, 1.5, size=(PEOPLE, 2))
    radius = rng.uniform(0.8, 2.0, size=(PEOPLE, 2))
    omega = rng.uniform(0.1, 0.3, size=(PEOPLE, 2)) * rng.choice([-1, 1], size=(PEOPLE, 2))
    phase0 = rng.uniform(0, 2 * np.pi, size=(PEOPLE, 2))
    arg = omega[None] * times[:, None, None] + phase0[None]  # (N, P, 2)
    pos = centre[None] + radius[None] * np.sin(arg)
    vel = radius[None] * omega[None] * np.cos(arg)
    heading = np.arctan2(vel[..., 1], vel[..., 0])  # (N, P)
    scale = rng.uniform(0.9, 1.1, size=PEOPLE)
    gait = np.sin(2 * np.pi * 0.9 * times[:, None] + rng.uniform(0, 6, size=PEOPLE)[None])
    local = np.broadcast_to(_TEMPLATE, (n, PEOPLE, 12, 3)).copy() * scale[None, :, None, None]
    local[..., 0] += _SWING[None, None, :] * gait[..., None]
    c, s = np.cos(heading)[..., None], np.sin(heading)[..., None]
    world = np.empty_like(local)
    world[..., 0] = c * local[..., 0] - s * local[..., 1] + pos[..., 0:1]
    world[..., 1] = s * local[..., 0] + c * local[..., 1] + pos[..., 1:2]
    world[..., 2] = local[..., 2]
    return world


def make_scene(seed: int = 0) -> Scene:
    """The seeded benchmark scene (truth at exact 30 Hz, output jittered and noisy)."""
    rng = np.random.default_rng(seed)
    n = round(DURATION_S * RATE_HZ)
    times = np.arange(n) / RATE_HZ
    truth_kp = _skeletons(rng, times)
    truth = [
        Frame(float(t), "body12", [Body(pid, truth_kp[k, pid]) for pid in range(PEOPLE)])
        for k, t in enumerate(times)
    ]
    out_ids = np.tile(np.arange(PEOPLE), (n, 1))  # output id of each truth person per frame
    a, b = rng.choice(PEOPLE, size=2, replace=False)
    out_ids[n // 3 :, [a, b]] = out_ids[n // 3 :, [b, a]]  # swap two ids at 20 s
    c, d = rng.choice(PEOPLE, size=2, replace=False)
    out_ids[2 * n // 3 :, [c, d]] = out_ids[2 * n // 3 :, [d, c]]  # and two more at 40 s
    out_ids[n // 2 :, PEOPLE - 1] += 100  # a re-identification with a new id at 30 s
    present = rng.random((n, PEOPLE)) > 0.02
    for _ in range(6):  # short dropouts of 5-20 frames
        who, start = rng.integers(PEOPLE), rng.integers(n - 20)
        present[start : start + rng.integers(5, 20), who] = False
    noisy = truth_kp + rng.normal(0.0, 0.03, size=truth_kp.shape)
    noisy[rng.random(noisy.shape[:3]) < 0.05] = np.nan
    dropped_frames = set(rng.choice(n, size=10, replace=False).tolist())
    output = []
    for k, t in enumerate(times):
        if k in dropped_frames:
            continue
        bodies = [
            Body(int(out_ids[k, pid]), noisy[k, pid]) for pid in range(PEOPLE) if present[k, pid]
        ]
        if rng.random() < 0.03:  # a ghost
            ghost = _TEMPLATE + np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), 0.0])
            bodies.append(Body(1000 + k, ghost))
        output.append(Frame(float(t + rng.uniform(-0.002, 0.002)), "body12", bodies))
    return Scene(truth, output)


def _best(fn: Callable[[], object], repeats: int = REPEATS) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    scene = make_scene()
    persons = sum(len(f.bodies) for f in scene.truth)
    print(
        f"scene: {DURATION_S:g} s at {RATE_HZ:g} Hz, {PEOPLE} people, {len(scene.truth)} truth "
        f"frames ({persons} person-frames), {len(scene.output)} output frames"
    )
    for metric in ("standard", "paper"):
        res = evaluate(scene.output, scene.truth, metric=metric)
        secs = _best(lambda m=metric: evaluate(scene.output, scene.truth, metric=m))
        print(
            f"evaluate metric={metric:<8} {secs:6.3f} s (best of {REPEATS})  "
            f"HOTA {res.hota.hota:.4f} DetA {res.hota.deta:.4f} AssA {res.hota.assa:.4f} "
            f"LocA {res.hota.loca:.4f} IDSW {res.clear.idsw} IDF1 {res.identity.idf1:.4f} "
            f"MPJPE {100 * res.pose.mpjpe_m:.2f} cm"
        )
    with tempfile.TemporaryDirectory() as tmp:
        tracks, gt = Path(tmp) / "tracks.jsonl", Path(tmp) / "groundtruth.jsonl"
        write_tracks(tracks, scene.output)
        write_tracks(gt, scene.truth)
        secs = _best(lambda: evaluate(tracks, gt), repeats=2)
        print(f"read both files + evaluate standard: {secs:6.3f} s (best of 2)")


if __name__ == "__main__":
    main()
