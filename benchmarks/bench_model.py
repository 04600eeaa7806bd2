"""Body-model timings per call: forward kinematics and point Jacobians for 1 and 7
bodies, rescaling, and the running height estimator.

Run: ``.venv/bin/python benchmarks/bench_model.py``. Prints medians and p90 over
repeated calls, and the mean thread CPU time (the machine may be shared); 12 body12
landmarks per body unless stated. Rows of an API the code
does not have yet print ``n/a`` (so the script also measures older commits).
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable

import numpy as np

from cometh.model import BodyModel, HeightEstimator, fk_many
from cometh.model.batch import fk_batch
from cometh.model.height import _combine


def timeit(fn: Callable[[], object], repeat: int = 2000) -> tuple[float, float, float]:
    """Median and p90 wall time and mean thread CPU time (µs) of ``fn()``, after 50
    warm-up calls."""
    for _ in range(50):
        fn()
    samples = np.empty(repeat)
    c0 = time.thread_time()
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples[i] = time.perf_counter() - t0
    cpu = (time.thread_time() - c0) / repeat
    return float(np.median(samples) * 1e6), float(np.percentile(samples, 90) * 1e6), cpu * 1e6


def noisy_skeletons(body: BodyModel, rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 12, 3) body12 keypoints (m) of random poses, 2 cm noise, 20 % missing."""
    out = []
    for _ in range(n):
        q = body.neutral()
        q[7:] = rng.uniform(body.lower_rad[6:], body.upper_rad[6:]) * 0.3
        out.append(body.keypoints(q, "body12"))
    kp = np.array(out) + rng.normal(scale=0.02, size=(n, 12, 3))
    kp[rng.random((n, 12)) < 0.2] = np.nan
    return kp


def main() -> None:
    rng = np.random.default_rng(0)
    bodies = [BodyModel(h) for h in rng.uniform(1.5, 1.95, 7)]
    qs = []
    for b in bodies:
        q = b.neutral()
        q[7:] = rng.uniform(b.lower_rad[6:], b.upper_rad[6:]) * 0.3
        qs.append(q)
    sets = [b.landmark_set("body12") for b in bodies]
    all_names = bodies[0].definition.landmark_names
    print(
        f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}"
    )

    # Height estimator: 5 detections a tick, a full window of 300 for estimate().
    skel = noisy_skeletons(bodies[0], rng, 400)
    five = skel[:5]
    est_add = HeightEstimator("body12", window=300)
    full = HeightEstimator("body12", window=300)
    full_noise = HeightEstimator("body12", window=300, noise_std_m=0.02)
    for e in (full, full_noise):
        for k in skel:
            e.add(k)
    props = {b.name: b.proportion for b in full.definition.bones}
    lengths = {n: h * props[n] for n, h in full.estimate().per_bone_m.items()}

    def add_one_by_one() -> None:
        for k in five:
            est_add.add(k)

    # Rescaling as the fuser does it: a new stature and every segment's scale.
    body = bodies[0]
    seg_names = list(body.segment_scales)
    scale_sets = [
        dict(zip(seg_names, rng.uniform(0.95, 1.05, len(seg_names)), strict=True)) for _ in range(8)
    ]
    heights = rng.uniform(1.6, 1.9, 8)
    counter = [0]

    def two_calls() -> None:
        i = counter[0] = (counter[0] + 1) % 8
        body.set_height(float(heights[i]))
        body.set_segment_scales(scale_sets[i])

    def one_call() -> None:
        i = counter[0] = (counter[0] + 1) % 8
        body.set_geometry(float(heights[i]), scale_sets[i])

    def one_segment() -> None:  # alternating, so that something changes each call
        i = counter[0] = (counter[0] + 1) % 8
        bodies[1].set_segment_scales({"femur_l": 1.01 + 0.01 * (i % 2)})

    def has(obj: object, name: str) -> bool:
        return hasattr(obj, name)

    qstack = np.stack(qs)
    fk_batch(bodies, qstack, sets[0], jacobians=True)  # compile (or load) the kernel
    rows: list[tuple[str, Callable[[], object] | None]] = [
        ("FK, 1 body, 12 landmarks", lambda: bodies[0].fk(qs[0], sets[0])),
        ("FK + Jacobians, 1 body, 12 landmarks",
         lambda: bodies[0].fk(qs[0], sets[0], jacobians=True)),
        (f"FK + Jacobians, 1 body, all {len(all_names)} landmarks",
         lambda: bodies[0].fk(qs[0], all_names, jacobians=True)),
        ("FK, 7 bodies, 12 landmarks each", lambda: fk_many(bodies, qs, sets)),
        ("FK + Jacobians, 7 bodies, 12 landmarks each",
         lambda: fk_many(bodies, qs, sets, jacobians=True)),
        ("compiled fk_batch, 7 bodies, 12 landmarks each",
         lambda: fk_batch(bodies, qstack, sets[0])),
        ("compiled fk_batch + Jacobians, 7 bodies, 12 landmarks each",
         lambda: fk_batch(bodies, qstack, sets[0], jacobians=True)),
        ("body copy (a birth) + set_height", lambda: bodies[0].copy().set_height(1.8)),
        ("rescale one segment", one_segment),
        ("rescale: set_height + set_segment_scales (all)", two_calls),
        ("rescale: set_geometry (all)", one_call if has(body, "set_geometry") else None),
        ("HeightEstimator.add x 5 skeletons", add_one_by_one),
        ("HeightEstimator.add_many (5 skeletons)",
         (lambda: est_add.add_many(five)) if has(est_add, "add_many") else None),
        ("HeightEstimator.estimate, window 300", full.estimate),
        ("HeightEstimator.estimate, window 300, noise 2 cm", full_noise.estimate),
        ("_combine (6 bones)",
         lambda: _combine(lengths, full.definition, full.plausible_m, full.rel_tol, full.clip)),
    ]  # fmt: skip
    print(f"{'case':<52} {'p50 us':>9} {'p90 us':>9} {'CPU us':>9}")
    for name, fn in rows:
        if fn is None:
            print(f"{name:<52} {'n/a':>9} {'n/a':>9} {'n/a':>9}")
            continue
        p50, p90, cpu = timeit(fn)
        print(f"{name:<52} {p50:9.1f} {p90:9.1f} {cpu:9.1f}")


if __name__ == "__main__":
    main()
