"""Forward kinematics and point-Jacobian time per call, for 1 and 7 bodies.

Run: ``.venv/bin/python benchmarks/bench_model.py``. Prints medians and p90 over
repeated calls (12 body12 landmarks per body unless stated).
"""

from __future__ import annotations

import platform
import time

import numpy as np

from cometh.model import BodyModel, fk_many


def timeit(fn, repeat: int = 2000) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    for _ in range(50):
        fn()
    samples = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples[i] = time.perf_counter() - t0
    return float(np.median(samples) * 1e6), float(np.percentile(samples, 90) * 1e6)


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
    rows = [
        ("FK, 1 body, 12 landmarks", lambda: bodies[0].fk(qs[0], sets[0])),
        ("FK + Jacobians, 1 body, 12 landmarks",
         lambda: bodies[0].fk(qs[0], sets[0], jacobians=True)),
        (f"FK + Jacobians, 1 body, all {len(all_names)} landmarks",
         lambda: bodies[0].fk(qs[0], all_names, jacobians=True)),
        ("FK, 7 bodies, 12 landmarks each", lambda: fk_many(bodies, qs, sets)),
        ("FK + Jacobians, 7 bodies, 12 landmarks each",
         lambda: fk_many(bodies, qs, sets, jacobians=True)),
        ("rescale one segment", lambda: bodies[0].set_segment_scales({"femur_l": 1.01})),
    ]  # fmt: skip
    print(f"{'case':<48} {'p50 us':>9} {'p90 us':>9}")
    for name, fn in rows:
        p50, p90 = timeit(fn)
        print(f"{name:<48} {p50:9.1f} {p90:9.1f}")


if __name__ == "__main__":
    main()
