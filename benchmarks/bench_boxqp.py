"""Batched box-QP solver vs DAQP per problem, on IK-like problems (B = 7, n = 49).

Run: ``.venv/bin/python benchmarks/bench_boxqp.py``. Each problem is H = 2(λI + JᵀJ) with
a (36, 49) J with some all-zero columns, velocity-like boxes ±0.05..0.3 and a few bounds
at exactly 0, scaled to about 14 active bounds. "Warm" solves the problem with g perturbed
by 3 % from the active sets of the unperturbed one (the tick-to-tick situation). Prints
the median and p90 over repeated calls, per batch of 7, and the iteration counts.

The solver is a numba kernel: the first call of a process compiles it (or, with numba's
cache warm, loads it) and is timed separately; the timed calls exclude it. Run it with
``NUMBA_CACHE_DIR`` set to an empty directory to see the cold compile time.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import daqp
import numba
import numpy as np
from numpy.typing import NDArray

from cometh.fusion.boxqp import solve_box_qp_batch

B, N, M = 7, 49, 36
Arrays = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


def ik_problems(rng: np.random.Generator, residual_m: float) -> Arrays:
    H, g = np.empty((B, N, N)), np.empty((B, N))
    lo, up = np.empty((B, N)), np.empty((B, N))
    for b in range(B):
        J = rng.standard_normal((M, N)) * 0.5
        J[:, rng.choice(N, 6, replace=False)] = 0.0
        H[b] = 2.0 * (np.eye(N) + J.T @ J)
        g[b] = -2.0 * J.T @ (rng.standard_normal(M) * residual_m)
        w = rng.uniform(0.05, 0.3, N)
        lo[b], up[b] = -w, w
        lo[b, rng.choice(N, 4, replace=False)] = 0.0
        up[b, rng.choice(N, 4, replace=False)] = 0.0
    return H, g, lo, up


def timeit(cases: list[Callable[[], object]], repeat: int = 500) -> list[tuple[float, float]]:
    """Median and p90 (us) per case; the cases are interleaved, so that the load of a shared
    machine affects them alike."""
    for fn in cases:
        for _ in range(20):
            fn()
    samples = np.empty((len(cases), repeat))
    for i in range(repeat):
        for j, fn in enumerate(cases):
            t0 = time.perf_counter()
            fn()
            samples[j, i] = time.perf_counter() - t0
    return [(float(np.median(s) * 1e6), float(np.percentile(s, 90) * 1e6)) for s in samples]


def daqp_each(
    H: NDArray[np.float64],
    g: NDArray[np.float64],
    lo: NDArray[np.float64],
    up: NDArray[np.float64],
    sense: NDArray[np.int32],
) -> list[int]:
    """DAQP per problem, as the IK does it today; returns the iteration counts."""
    its = []
    for b in range(len(g)):
        _, _, _, info = daqp.solve(H[b], g[b], np.zeros((0, N)), up[b], lo[b], sense[b].copy())
        its.append(int(info["iterations"]))
    return its


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {0})
    rng = np.random.default_rng(0)
    H, g0, lo, up = ik_problems(rng, residual_m=0.4)
    g = g0 * (1.0 + 0.03 * rng.standard_normal(g0.shape))
    t0 = time.perf_counter()
    prev = solve_box_qp_batch(H, g0, lo, up)
    first_call = time.perf_counter() - t0
    cold = solve_box_qp_batch(H, g, lo, up)
    warm = solve_box_qp_batch(H, g, lo, up, warm=prev.active)
    ref = np.array([daqp.solve(H[b], g[b], np.zeros((0, N)), up[b], lo[b])[0] for b in range(B)])
    zeros = np.zeros((B, N), dtype=np.int32)
    sense = np.where(prev.active > 0, 1, np.where(prev.active < 0, 3, 0)).astype(np.int32)
    machine = platform.processor() or platform.machine()
    print(f"machine: {machine}, python {platform.python_version()}, numpy {np.__version__}")
    print(f"numba {numba.__version__}; first call (compile or cache load): {first_call:.2f} s")
    print(f"B = {B}, n = {N}; active bounds: {(cold.active != 0).sum(axis=1).tolist()}")
    changes = (prev.active != cold.active).sum(axis=1).tolist()
    print(f"active-set changes from the previous solve: {changes}")
    err_cold, err_warm = np.abs(cold.x - ref).max(), np.abs(warm.x - ref).max()
    print(f"max |x - x_daqp|: {err_cold:.1e} cold, {err_warm:.1e} warm")
    print(f"iterations (linear solves): cold {cold.iterations.tolist()}")
    print(f"                            warm {warm.iterations.tolist()}")
    print(f"DAQP iterations: cold {daqp_each(H, g, lo, up, zeros)}")
    print(f"                 warm {daqp_each(H, g, lo, up, sense)}")
    rows = [
        ("batch solver, cold", lambda: solve_box_qp_batch(H, g, lo, up)),
        ("batch solver, warm", lambda: solve_box_qp_batch(H, g, lo, up, warm=prev.active)),
        ("batch solver, warm from the exact active set",
         lambda: solve_box_qp_batch(H, g, lo, up, warm=cold.active)),
        ("DAQP per problem, cold", lambda: daqp_each(H, g, lo, up, zeros)),
        ("DAQP per problem, warm (sense)", lambda: daqp_each(H, g, lo, up, sense)),
    ]  # fmt: skip
    print(f"{'case (per batch of 7)':<48} {'p50 us':>9} {'p90 us':>9}")
    for (name, _), (p50, p90) in zip(rows, timeit([fn for _, fn in rows]), strict=True):
        print(f"{name:<48} {p50:9.1f} {p90:9.1f}")


if __name__ == "__main__":
    main()
