"""Batched, exact, warm-startable solver for small dense box-constrained QPs.

Each problem b of a batch is

    minimise  ½ xᵀ H x + gᵀ x   subject to   lower ≤ x ≤ upper,

with H (n, n) symmetric positive definite, so the minimiser is unique. With the gradient
r = H x + g, x is optimal iff (KKT), for every i,

    lower_i ≤ x_i ≤ upper_i,
    r_i = 0  where x_i is free (not held at a bound),
    r_i ≥ 0  where x_i is held at lower_i   (the lower-bound multiplier is μ_i = r_i),
    r_i ≤ 0  where x_i is held at upper_i   (the upper-bound multiplier is μ_i = −r_i).

Method: the primal-dual active set method of Kunisch & Rendl (2003, "An infeasible active
set method for quadratic problems with simple bounds", SIAM J. Optim. 14(1)), which is
block principal pivoting (Júdice & Pires 1994, "A block principal pivoting algorithm for
large-scale strictly monotone linear complementarity problems", Comput. Oper. Res. 21(5)).
Guess the fixed set A = A⁻ ∪ A⁺ (held at lower / upper), put x_A at those bounds and solve
the free block H_FF x_F = −(g_F + H_FA x_A) (by Cholesky; H_FF is a principal submatrix of
H, so positive definite). Then the sets are exchanged, for all problems at once: a free
variable beyond a bound becomes fixed at it, a fixed variable whose multiplier has the
wrong sign is freed. When no variable changes, x is the solution; the KKT conditions are
then checked explicitly at x clipped to the box, |r_F| and the wrong-sign parts of r_A
within 1e-9·(1 + max|g|). Block exchanges may cycle, so, as in Júdice & Pires, once the
number of infeasible variables has failed to drop below its best for three exchanges,
only the highest-index one is exchanged (Murty's rule) until it does. Only the problems
not yet converged are iterated. Infinite bounds are never fixed; a variable with
lower == upper is always fixed. From the previous tick's active set, one or two solves
usually suffice (cold, three to five on IK problems of n = 49).

The whole iteration runs in one compiled (numba) kernel, looping over the problems and
their iterations: the sets, the gather of the free block H_FF and of its right-hand side, a
hand-written Cholesky factorisation H_FF = LLᵀ and the two triangular solves, the
multipliers r_A (only the fixed rows of r are needed for the exchange), Murty's rule and the
final KKT check (where r is computed in full), all in work arrays allocated once per call.
On n = 49 every numpy or LAPACK call would cost more than the arithmetic itself.

A problem that does not converge within ``max_iterations`` solves, fails the KKT check or
meets a singular system is re-solved, cold, with DAQP (primal tolerance tightened from its
default 1e-6 to 1e-12); if DAQP fails too, its x is the clipped Newton step
clip(−H⁻¹g, lower, upper).
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["BoxQPBatch", "solve_box_qp_batch", "solve_box_qp_one"]

_EXCHANGE_TOL = 1e-10  # relative tolerance of the set exchange (bounds and multipliers)
_KKT_TOL = 1e-9  # relative tolerance of the final KKT check
_BLOCK_TRIES = 3  # block exchanges allowed without progress before single pivots
# DAQP's default primal_tol (1e-6, absolute) lets free variables overshoot a bound by up to
# 1e-6, which is not exact on small boxes; 1e-12 makes its answer exact.
_DAQP_PRIMAL_TOL = 1e-12
# Reassociated and contracted (FMA) arithmetic in the linear algebra only; NaN and inf keep
# their IEEE meaning (no "nnan"/"ninf"), so the checks on them stay valid.
_FAST = {"reassoc", "contract"}


@dataclass(frozen=True)
class BoxQPBatch:
    """Solutions of B box QPs of n variables.

    ``x`` (B, n) are the minimisers, in the units of the bounds, always within them.
    ``active`` (B, n) int8 marks the bound each variable is held at: −1 lower, +1 upper,
    0 free; a variable with lower == upper is marked by the sign of its multiplier (−1 if
    r ≥ 0). It is the ``warm`` argument of the next, similar solve. ``iterations`` (B,)
    counts the linear solves of the active-set iteration, and ``fallback`` (B,) marks the
    problems solved by DAQP (or the clipped Newton step) instead.
    """

    x: NDArray[np.float64]
    active: NDArray[np.int8]
    iterations: NDArray[np.int64]
    fallback: NDArray[np.bool_]


@numba.njit(cache=True, inline="always", fastmath=_FAST)
def _dot(
    a: NDArray[np.float64], b: NDArray[np.float64], m: int
) -> float:  # pragma: no cover - compiled
    """a[:m]·b[:m], with four partial sums (independent chains, for the FPU's pipelines)."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    p = 0
    while p + 4 <= m:
        s0 += a[p] * b[p]
        s1 += a[p + 1] * b[p + 1]
        s2 += a[p + 2] * b[p + 2]
        s3 += a[p + 3] * b[p + 3]
        p += 4
    while p < m:
        s0 += a[p] * b[p]
        p += 1
    return (s0 + s1) + (s2 + s3)


@numba.njit(cache=True, fastmath=_FAST)
def _cholesky(L: NDArray[np.float64], m: int) -> bool:  # pragma: no cover - compiled
    """In place, H = LLᵀ of the lower triangle of L[:m, :m], row by row (left-looking, so
    that every inner product runs over two contiguous rows); False if H is not positive
    definite (a pivot ≤ 0 or NaN)."""
    for i in range(m):
        Li = L[i]
        for j in range(i):
            Lj = L[j]
            Li[j] = (Li[j] - _dot(Li, Lj, j)) / Lj[j]
        d = Li[i] - _dot(Li, Li, i)
        if not d > 0.0:
            return False
        Li[i] = np.sqrt(d)
    return True


@numba.njit(cache=True, fastmath=_FAST)
def _cholesky_solve(
    L: NDArray[np.float64], m: int, c: NDArray[np.float64]
) -> None:  # pragma: no cover - compiled
    """In place, c[:m] ← (LLᵀ)⁻¹ c[:m] with L from :func:`_cholesky`."""
    for i in range(m):  # L y = c
        c[i] = (c[i] - _dot(L[i], c, i)) / L[i, i]
    for i in range(m - 1, -1, -1):  # Lᵀ x = y, by columns of Lᵀ (rows of L)
        x = c[i] / L[i, i]
        c[i] = x
        Li = L[i]
        for p in range(i):
            c[p] -= Li[p] * x


@numba.njit(cache=True, fastmath=_FAST)
def _active_set(
    H: NDArray[np.float64],
    g: NDArray[np.float64],
    lo: NDArray[np.float64],
    up: NDArray[np.float64],
    warm: NDArray[np.int8],
    max_iterations: int,
    block_tries: int,
    exchange_tol: float,
    kkt_tol: float,
) -> tuple[
    NDArray[np.float64], NDArray[np.int8], NDArray[np.int64], NDArray[np.bool_]
]:  # pragma: no cover - compiled
    """The active-set iteration of every problem (see the module docstring); returns x
    (clipped to the box), the active sets (pinned variables marked by their multipliers'
    signs), the numbers of solves and the mask of the problems solved (converged and passed
    the KKT check); the others' x and active are to be replaced by the fallback's."""
    B, n = g.shape
    x_out = np.zeros((B, n))
    active = np.zeros((B, n), dtype=np.int8)
    iterations = np.zeros(B, dtype=np.int64)
    solved = np.zeros(B, dtype=np.bool_)
    L = np.empty((n, n))
    x = np.empty(n)
    c = np.empty(n)
    free = np.empty(n, dtype=np.int64)
    nz = np.empty(n, dtype=np.int64)  # indices of the nonzero entries of x
    new = np.empty(n, dtype=np.int8)  # the new state of each exchanged variable, 2 if kept
    kkt_scale = kkt_tol / exchange_tol
    for b in range(B):
        A = active[b]
        Hb = H[b]
        gb = g[b]
        lob = lo[b]
        upb = up[b]
        # Tolerances: multipliers relative to 1 + max|g| (NaN propagates: NaN > a is False).
        g_max = 0.0
        for i in range(n):
            a = abs(gb[i])
            if a > g_max or a != a:
                g_max = a
        tol_r = exchange_tol * (1.0 + g_max)
        feasible = True
        for i in range(n):
            if not lob[i] <= upb[i]:  # NaN or crossed bounds: DAQP's problem
                feasible = False
            if lob[i] == upb[i]:
                A[i] = -1
            elif warm[b, i] > 0 and upb[i] < np.inf:
                A[i] = 1
            elif warm[b, i] < 0 and lob[i] > -np.inf:
                A[i] = -1
        if not feasible:
            continue
        best = n + 1
        tries = block_tries
        converged = False
        for k in range(1, max_iterations + 1):
            iterations[b] = k
            n_free = 0
            n_nz = 0
            for i in range(n):
                if A[i] == 0:
                    free[n_free] = i
                    n_free += 1
                    x[i] = 0.0
                else:
                    x[i] = lob[i] if A[i] < 0 else upb[i]
                    if x[i] != 0.0:  # only fixed variables off zero enter H_FA x_A
                        nz[n_nz] = i
                        n_nz += 1
            # The free block H_FF x_F = −(g_F + H_FA x_A), gathered into L and c.
            for p in range(n_free):
                i = free[p]
                Hi = Hb[i]
                t = gb[i]
                for a in range(n_nz):
                    t += Hi[nz[a]] * x[nz[a]]
                c[p] = -t
                for q in range(p + 1):
                    L[p, q] = Hi[free[q]]
            if not _cholesky(L, n_free):
                break
            _cholesky_solve(L, n_free, c)
            for p in range(n_free):
                x[free[p]] = c[p]
            n_nz = 0  # the variables off zero now, for the multipliers r = Hx + g
            for i in range(n):
                if x[i] != 0.0:
                    nz[n_nz] = i
                    n_nz += 1
            # The exchange: free variables beyond a bound, fixed ones with a wrong-sign
            # multiplier (r·active > 0: r < 0 at a lower bound, r > 0 at an upper one).
            n_inf = 0
            last = -1
            for i in range(n):
                new[i] = 2
                if A[i] == 0:
                    if x[i] > upb[i] + exchange_tol * (1.0 + abs(upb[i])):
                        new[i] = 1
                    elif x[i] < lob[i] - exchange_tol * (1.0 + abs(lob[i])):
                        new[i] = -1
                elif lob[i] != upb[i]:
                    r = gb[i]
                    Hi = Hb[i]
                    for a in range(n_nz):
                        r += Hi[nz[a]] * x[nz[a]]
                    if r * A[i] > tol_r:
                        new[i] = 0
                if new[i] != 2:
                    n_inf += 1
                    last = i
            if n_inf == 0:
                converged = True
                break
            improved = n_inf < best
            single = not improved and tries <= 0
            if improved:
                best = n_inf
                tries = block_tries
            else:
                tries = max(tries - 1, 0)
            if single:  # Murty's rule: exchange only the highest-index infeasible variable
                A[last] = new[last]
            else:
                for i in range(n):
                    if new[i] != 2:
                        A[i] = new[i]
        if not converged:
            continue
        # Explicit KKT check at x clipped to the box (NaN fails it).
        kkt = True
        for i in range(n):
            if x[i] < lob[i]:
                x[i] = lob[i]
            elif x[i] > upb[i]:
                x[i] = upb[i]
            x_out[b, i] = x[i]
        for i in range(n):
            r = gb[i] + _dot(Hb[i], x, n)
            if lob[i] == upb[i]:
                A[i] = -1 if r >= 0.0 else 1
            elif not (abs(r) if A[i] == 0 else r * A[i]) <= kkt_scale * tol_r:
                kkt = False
        solved[b] = kkt
    return x_out, active, iterations, solved


def _fallback(
    H: NDArray[np.float64], g: NDArray[np.float64], lo: NDArray[np.float64], up: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.int8]]:
    """One problem, cold, with DAQP (its multipliers give the active set); if DAQP fails,
    the clipped Newton step, with the bounds it was clipped to as the active set."""
    n = g.size
    try:
        sense = np.zeros(n, dtype=np.int32)
        x, _, flag, info = daqp.solve(
            H, g, np.zeros((0, n)), up, lo, sense, primal_tol=_DAQP_PRIMAL_TOL
        )
        if flag >= 1:
            active = np.sign(np.asarray(info["lam"], dtype=float)[:n]).astype(np.int8)
            x = np.where(active < 0, lo, np.where(active > 0, up, np.asarray(x, dtype=float)))
            return np.clip(x, lo, up), active
    except Exception:  # any failure of the external solver means "fall back"
        pass
    try:
        x = np.linalg.solve(H, -g)
    except np.linalg.LinAlgError:
        x = np.zeros(n)
    active = np.where(x < lo, -1, np.where(x > up, 1, 0)).astype(np.int8)
    return np.clip(x, lo, up), active


def solve_box_qp_batch(
    H: ArrayLike,
    g: ArrayLike,
    lower: ArrayLike,
    upper: ArrayLike,
    warm: ArrayLike | None = None,
    max_iterations: int = 20,
) -> BoxQPBatch:
    """Solve B problems min ½xᵀHx + gᵀx s.t. lower ≤ x ≤ upper; see the module docstring.

    ``H`` (B, n, n) symmetric positive definite, ``g``, ``lower``, ``upper`` (B, n) (bounds
    may be ∓inf), ``warm`` (B, n) an optional initial active set (the ``active`` of a
    previous solve; −1 lower, +1 upper, 0 free; entries at infinite bounds are ignored).
    ``max_iterations`` caps the linear solves per problem before the DAQP fallback.
    """
    H = np.ascontiguousarray(H, dtype=np.float64)
    g = np.ascontiguousarray(g, dtype=np.float64)
    lo = np.ascontiguousarray(lower, dtype=np.float64)
    up = np.ascontiguousarray(upper, dtype=np.float64)
    if H.ndim != 3 or g.ndim != 2 or H.shape != (*g.shape, g.shape[1]):
        raise ValueError(f"H must be (B, n, n) and g (B, n); got {H.shape} and {g.shape}")
    if lo.shape != g.shape or up.shape != g.shape:
        raise ValueError(f"lower and upper must be {g.shape}; got {lo.shape} and {up.shape}")
    B, n = g.shape
    if warm is None:
        w = np.zeros((B, n), dtype=np.int8)
    else:
        w = np.asarray(warm)
        if w.shape != g.shape:
            raise ValueError(f"warm must be {g.shape}; got {w.shape}")
        if w.dtype != np.int8:
            w = (w > 0).view(np.int8) - (w < 0).view(np.int8)
        w = np.ascontiguousarray(w)
    x, A, iterations, solved = _active_set(
        H, g, lo, up, w, int(max_iterations), int(_BLOCK_TRIES), _EXCHANGE_TOL, _KKT_TOL
    )
    fallback = ~solved
    if not solved.all():
        for b in np.nonzero(fallback)[0]:
            x[b], A[b] = _fallback(H[b], g[b], lo[b], up[b])
            pinned = lo[b] == up[b]
            if pinned.any():
                r = H[b] @ x[b] + g[b]
                A[b, pinned] = np.where(r[pinned] >= 0, -1, 1)
    return BoxQPBatch(x=x, active=A, iterations=iterations, fallback=fallback)


def solve_box_qp_one(
    H: ArrayLike,
    g: ArrayLike,
    lower: ArrayLike,
    upper: ArrayLike,
    warm: ArrayLike | None = None,
    max_iterations: int = 20,
) -> BoxQPBatch:
    """One problem: ``H`` (n, n), ``g``, ``lower``, ``upper``, ``warm`` (n,); a batch of B = 1."""
    return solve_box_qp_batch(
        np.asarray(H, dtype=np.float64)[None],
        np.asarray(g, dtype=np.float64)[None],
        np.asarray(lower, dtype=np.float64)[None],
        np.asarray(upper, dtype=np.float64)[None],
        None if warm is None else np.asarray(warm)[None],
        max_iterations,
    )
