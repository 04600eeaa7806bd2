"""Tests of the batched box-QP solver against DAQP, scipy's BVLS and the KKT conditions."""

from __future__ import annotations

import daqp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.optimize import lsq_linear

import cometh.fusion.boxqp as boxqp
from cometh.fusion.boxqp import BoxQPBatch, solve_box_qp_batch, solve_box_qp_one

Problems = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


def random_bounds(
    rng: np.random.Generator, n: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A mix of finite, one- and two-sided infinite, zero-sided, tiny and pinned boxes."""
    lo = -rng.uniform(0.01, 2.0, n)
    up = rng.uniform(0.01, 2.0, n)
    kind = rng.integers(0, 8, n)
    lo[kind == 1] = -np.inf
    up[kind == 2] = np.inf
    lo[kind == 3], up[kind == 3] = -np.inf, np.inf
    lo[kind == 4] = 0.0
    up[kind == 5] = 0.0
    tiny = kind == 6
    lo[tiny], up[tiny] = (
        -(10.0 ** rng.uniform(-7, -3, tiny.sum())),
        10.0 ** rng.uniform(-7, -3, tiny.sum()),
    )
    lo[kind == 7], up[kind == 7] = 0.0, 0.0
    return lo, up


def random_problems(rng: np.random.Generator, B: int, n: int, damping: float = 0.1) -> Problems:
    A = rng.standard_normal((B, n, n))
    H = A @ A.transpose(0, 2, 1) + damping * np.eye(n)
    g = rng.standard_normal((B, n)) * rng.uniform(0.1, 10.0, (B, 1))
    bounds = [random_bounds(rng, n) for _ in range(B)]
    lo = np.array([b[0] for b in bounds]).reshape(B, n)
    up = np.array([b[1] for b in bounds]).reshape(B, n)
    return H, g, lo, up


def ik_problems(rng: np.random.Generator, B: int = 7, n: int = 49) -> Problems:
    """H = 2(I + JᵀJ) from a (36, n) J with all-zero columns, velocity-like boxes."""
    H, g, lo, up = (np.empty((B, n, n)), np.empty((B, n)), np.empty((B, n)), np.empty((B, n)))
    for b in range(B):
        J = rng.standard_normal((36, n)) * 0.5
        J[:, rng.choice(n, 6, replace=False)] = 0.0
        H[b] = 2.0 * (np.eye(n) + J.T @ J)
        g[b] = -2.0 * J.T @ (rng.standard_normal(36) * 0.5)
        w = rng.uniform(0.05, 0.3, n)
        lo[b], up[b] = -w, w
        lo[b, rng.choice(n, 4, replace=False)] = 0.0
        up[b, rng.choice(n, 4, replace=False)] = 0.0
    return H, g, lo, up


def daqp_x(
    H: NDArray[np.float64], g: NDArray[np.float64], lo: NDArray[np.float64], up: NDArray[np.float64]
) -> NDArray[np.float64]:
    """DAQP, cold; its default primal_tol (1e-6) is not exact on tiny boxes, hence 1e-12."""
    n = g.size
    sense = np.zeros(n, dtype=np.int32)
    x, _, flag, _ = daqp.solve(H, g, np.zeros((0, n)), up, lo, sense, primal_tol=1e-12)
    assert flag >= 1
    return np.asarray(x)


def bvls_x(
    H: NDArray[np.float64], g: NDArray[np.float64], lo: NDArray[np.float64], up: NDArray[np.float64]
) -> NDArray[np.float64]:
    """½xᵀHx + gᵀx = ½‖Lᵀx + L⁻¹g‖² + c with H = LLᵀ; pinned variables are eliminated."""
    pinned = lo == up
    x = np.where(pinned, lo, 0.0)
    f = ~pinned
    if f.any():
        Hf = H[np.ix_(f, f)]
        gf = g[f] + H[np.ix_(f, pinned)] @ x[pinned]
        L = np.linalg.cholesky(Hf)
        res = lsq_linear(
            L.T, -np.linalg.solve(L, gf), bounds=(lo[f], up[f]), method="bvls", tol=1e-15
        )
        x[f] = res.x
    return x


def assert_kkt(
    res: BoxQPBatch,
    H: NDArray[np.float64],
    g: NDArray[np.float64],
    lo: NDArray[np.float64],
    up: NDArray[np.float64],
    tol: float = 1e-9,
) -> None:
    x, A = res.x, res.active
    assert np.all(x >= lo) and np.all(x <= up)
    r = np.einsum("bij,bj->bi", H, x) + g
    scale = (1.0 + np.abs(g).max(axis=1) + np.abs(H).max(axis=(1, 2)) * np.abs(x).max(axis=1))[
        :, None
    ]
    np.testing.assert_array_equal(x[A < 0], lo[A < 0])
    np.testing.assert_array_equal(x[A > 0], up[A > 0])
    assert np.all(np.abs(r[A == 0]) <= tol * np.broadcast_to(scale, r.shape)[A == 0])
    assert np.all(r[A < 0] >= -tol * np.broadcast_to(scale, r.shape)[A < 0])
    assert np.all(r[A > 0] <= tol * np.broadcast_to(scale, r.shape)[A > 0])
    assert np.all(np.isfinite(lo[A < 0])) and np.all(np.isfinite(up[A > 0]))


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    B=st.integers(1, 6),
    n=st.integers(1, 20),
    damping=st.sampled_from([1e-3, 0.1, 1.0, 10.0]),
)
def test_matches_daqp_and_bvls(seed: int, B: int, n: int, damping: float) -> None:
    rng = np.random.default_rng(seed)
    H, g, lo, up = random_problems(rng, B, n, damping)
    res = solve_box_qp_batch(H, g, lo, up)
    assert res.x.shape == (B, n) and res.x.dtype == np.float64
    assert res.active.shape == (B, n) and res.active.dtype == np.int8
    assert res.iterations.shape == (B,) and res.fallback.shape == (B,)
    assert not res.fallback.any()
    assert_kkt(res, H, g, lo, up)
    for b in range(B):
        np.testing.assert_allclose(res.x[b], daqp_x(H[b], g[b], lo[b], up[b]), rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.x[b], bvls_x(H[b], g[b], lo[b], up[b]), rtol=0, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), B=st.integers(1, 5), n=st.integers(1, 15))
def test_wrong_warm_start_still_exact(seed: int, B: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    H, g, lo, up = random_problems(rng, B, n)
    cold = solve_box_qp_batch(H, g, lo, up)
    warm = rng.integers(-1, 2, (B, n)).astype(np.int8)
    res = solve_box_qp_batch(H, g, lo, up, warm=warm)
    assert not res.fallback.any()
    assert_kkt(res, H, g, lo, up)
    np.testing.assert_allclose(res.x, cold.x, rtol=0, atol=1e-9)


def test_warm_start_from_previous_tick_is_cheap() -> None:
    rng = np.random.default_rng(1)
    H, g, lo, up = ik_problems(rng)
    first = solve_box_qp_batch(H, g, lo, up)
    g2 = g * (1.0 + 0.03 * rng.standard_normal(g.shape))
    cold = solve_box_qp_batch(H, g2, lo, up)
    warm = solve_box_qp_batch(H, g2, lo, up, warm=first.active)
    np.testing.assert_allclose(warm.x, cold.x, rtol=0, atol=1e-12)
    assert warm.iterations.sum() < cold.iterations.sum()
    again = solve_box_qp_batch(H, g2, lo, up, warm=cold.active)  # the exact active set
    assert np.all(again.iterations == 1)
    np.testing.assert_array_equal(again.active, cold.active)


@pytest.mark.parametrize("max_iterations", [0, 1])
def test_fallback_is_exact_and_flagged(max_iterations: int) -> None:
    rng = np.random.default_rng(2)
    H, g, lo, up = random_problems(rng, 6, 12)
    res = solve_box_qp_batch(H, g, lo, up, max_iterations=max_iterations)
    ref = solve_box_qp_batch(H, g, lo, up)
    constrained = (ref.active != 0).any(axis=1)
    assert constrained.all()
    assert res.fallback.all()
    assert np.all(res.iterations == max_iterations)
    np.testing.assert_allclose(res.x, ref.x, rtol=0, atol=1e-9)
    assert_kkt(res, H, g, lo, up)


def test_unconstrained_problem_needs_one_solve() -> None:
    rng = np.random.default_rng(3)
    H, g, _, _ = random_problems(rng, 3, 8, damping=1.0)
    inf = np.full(g.shape, np.inf)
    res = solve_box_qp_batch(H, g, -inf, inf, warm=np.ones(g.shape, dtype=np.int8))
    np.testing.assert_allclose(res.x, np.linalg.solve(H, -g[..., None])[..., 0], atol=1e-12)
    assert np.all(res.active == 0) and np.all(res.iterations == 1) and not res.fallback.any()
    one = solve_box_qp_batch(H, g, -inf, inf, max_iterations=1)  # converged on the first solve
    assert not one.fallback.any()


def test_empty_batch() -> None:
    z = np.zeros((0, 5))
    res = solve_box_qp_batch(np.zeros((0, 5, 5)), z, z, z)
    assert res.x.shape == (0, 5) and res.active.shape == (0, 5)
    assert res.iterations.shape == (0,) and res.fallback.shape == (0,)
    z = np.zeros((3, 0))
    res = solve_box_qp_batch(np.zeros((3, 0, 0)), z, z, z)  # no variables
    assert res.x.shape == (3, 0) and not res.fallback.any()


def test_pinned_and_zero_sided_bounds() -> None:
    H = np.eye(4)[None] * 2.0
    g = np.array([[3.0, -3.0, 1.0, -1.0]])
    lo = np.array([[0.0, 0.0, 0.0, -np.inf]])
    up = np.array([[0.0, 0.0, np.inf, 0.0]])
    for res in (
        solve_box_qp_batch(H, g, lo, up),
        solve_box_qp_batch(H, g, lo, up, max_iterations=0),
    ):
        np.testing.assert_array_equal(res.x, [[0.0, 0.0, 0.0, 0.0]])
        np.testing.assert_array_equal(res.active, [[-1, 1, -1, 1]])  # the multipliers' signs


def test_mixed_batch_equals_one_by_one() -> None:
    """Easy (unconstrained), hard (ill-conditioned, many bounds) and IK-like problems."""
    rng = np.random.default_rng(4)
    n = 10
    Hs, gs, los, ups = [], [], [], []
    for damping, scale in [(1.0, 0.01), (1e-6, 100.0), (1e-3, 10.0), (10.0, 1.0)]:
        H, g, lo, up = random_problems(rng, 2, n, damping)
        Hs.append(H)
        gs.append(g * scale)
        los.append(lo)
        ups.append(up)
    H, g, lo, up = (np.concatenate(a) for a in (Hs, gs, los, ups))
    res = solve_box_qp_batch(H, g, lo, up)
    assert_kkt(res, H, g, lo, up)
    for b in range(len(g)):
        one = solve_box_qp_one(H[b], g[b], lo[b], up[b])
        assert one.x.shape == (1, n)
        np.testing.assert_allclose(res.x[b], one.x[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.x[b], daqp_x(H[b], g[b], lo[b], up[b]), rtol=0, atol=1e-9)


def test_singular_problem_falls_back_alone() -> None:
    H = np.array([np.diag([1.0, 0.0]), 2.0 * np.eye(2)])
    g = np.array([[1.0, -1.0], [0.5, 0.1]])
    lo, up = -np.ones((2, 2)), np.ones((2, 2))
    res = solve_box_qp_batch(H, g, lo, up)
    np.testing.assert_array_equal(res.fallback, [True, False])
    np.testing.assert_allclose(res.x, [[-1.0, 1.0], [-0.25, -0.05]], atol=1e-9)
    assert res.active[0, 1] == 1


def test_single_pivots_break_a_block_pivoting_cycle(monkeypatch: pytest.MonkeyPatch) -> None:
    """Pure block exchanges cycle on this problem; Murty's single pivots end the cycle."""
    H = np.array([[1.84, -1.69, 2.68], [-1.69, 12.29, -6.07], [2.68, -6.07, 5.22]])
    g = np.array([-0.86, -10.69, 1.82])
    w = np.array([0.32, 0.61, 0.63])
    res = solve_box_qp_one(H, g, -w, w)
    assert not res.fallback[0]
    np.testing.assert_allclose(res.x[0], daqp_x(H, g, -w, w), rtol=0, atol=1e-12)
    monkeypatch.setattr(boxqp, "BLOCK_TRIES", 10**6)
    cycling = solve_box_qp_one(H, g, -w, w, max_iterations=60)
    assert cycling.fallback[0]
    np.testing.assert_allclose(cycling.x, res.x, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_ik_like_problems(seed: int) -> None:
    rng = np.random.default_rng(seed)
    H, g, lo, up = ik_problems(rng)
    res = solve_box_qp_batch(H, g, lo, up)
    assert not res.fallback.any()
    assert np.all(res.iterations <= 10)
    assert_kkt(res, H, g, lo, up, tol=1e-12)
    for b in range(len(g)):
        np.testing.assert_allclose(res.x[b], daqp_x(H[b], g[b], lo[b], up[b]), rtol=0, atol=1e-10)
        np.testing.assert_allclose(res.x[b], bvls_x(H[b], g[b], lo[b], up[b]), rtol=0, atol=1e-10)


def test_deterministic() -> None:
    rng = np.random.default_rng(5)
    H, g, lo, up = ik_problems(rng)
    a = solve_box_qp_batch(H, g, lo, up)
    b = solve_box_qp_batch(H.copy(), g.copy(), lo.copy(), up.copy())
    for field in ("x", "active", "iterations", "fallback"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    perm = rng.permutation(len(g))
    c = solve_box_qp_batch(H[perm], g[perm], lo[perm], up[perm])
    np.testing.assert_allclose(c.x, a.x[perm], rtol=0, atol=1e-13)
    np.testing.assert_array_equal(c.active, a.active[perm])


def test_inputs_are_not_modified_and_shapes_checked() -> None:
    rng = np.random.default_rng(6)
    H, g, lo, up = random_problems(rng, 2, 4)
    warm = np.ones((2, 4), dtype=np.int8)
    copies = [a.copy() for a in (H, g, lo, up, warm)]
    solve_box_qp_batch(H, g, lo, up, warm=warm)
    for a, c in zip((H, g, lo, up, warm), copies, strict=True):
        np.testing.assert_array_equal(a, c)
    with pytest.raises(ValueError):
        solve_box_qp_batch(H[0], g, lo, up)
    with pytest.raises(ValueError):
        solve_box_qp_batch(H, g, lo[:, :3], up)
    with pytest.raises(ValueError):
        solve_box_qp_batch(H, g, lo, up, warm=warm[0])


def test_other_layouts_and_dtypes_give_the_same_result() -> None:
    """Fortran-order, strided and float32 inputs and a non-int8 warm start are converted
    before the compiled kernel (which is compiled for C-contiguous float64 / int8 only)."""
    rng = np.random.default_rng(7)
    H, g, lo, up = ik_problems(rng, B=3, n=10)
    ref = solve_box_qp_batch(H, g, lo, up, warm=np.zeros(g.shape, dtype=np.int8))
    Hf = np.asfortranarray(H)
    g2 = np.repeat(g, 2, axis=1)[:, ::2]  # a strided view
    res = solve_box_qp_batch(Hf, g2, lo.tolist(), up, warm=np.zeros(g.shape))
    for field in ("x", "active", "iterations", "fallback"):
        np.testing.assert_array_equal(getattr(res, field), getattr(ref, field))
    warm_f = ref.active.astype(np.float64) * 0.5  # signs matter, not magnitudes
    a = solve_box_qp_batch(H, g, lo, up, warm=warm_f)
    b = solve_box_qp_batch(H, g, lo, up, warm=ref.active)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.iterations, b.iterations)
    f32 = solve_box_qp_batch(H.astype(np.float32), g.astype(np.float32), lo, up)
    assert f32.x.dtype == np.float64
    assert_kkt(f32, H.astype(np.float32).astype(np.float64), g.astype(np.float32), lo, up)


@pytest.mark.parametrize("m", [1, 2, 3, 4, 5, 8, 13, 22, 37])
def test_cholesky_kernel_factors_and_forward_substitutes(m: int) -> None:
    """The Crout kernel (four rows at a time, with remainders) gives numpy's factor, and on
    the extra row m the forward substitution L⁻¹c; it rejects indefinite and NaN blocks."""
    rng = np.random.default_rng(m)
    M = rng.standard_normal((m, m))
    H = M @ M.T + 0.1 * np.eye(m)
    c = rng.standard_normal(m)
    L = np.full((m + 1, m + 2), 7.0)  # wider than m, with garbage above the diagonal
    L[:m, :m] = np.tril(H) + np.triu(np.full((m, m), 7.0), 1)
    L[m, :m] = c
    d = np.zeros(m + 2)
    assert boxqp._cholesky(L, d, m)
    ref = np.linalg.cholesky(H)
    np.testing.assert_allclose(np.tril(L[:m, :m]), ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_allclose(d[:m], 1.0 / np.diag(ref), rtol=1e-13)
    np.testing.assert_allclose(L[m, :m], np.linalg.solve(ref, c), rtol=1e-10, atol=1e-12)
    for bad in (-1.0, np.nan):
        L[:m, :m] = np.tril(H)
        L[m - 1, m - 1] = bad
        assert not boxqp._cholesky(L, d, m)


def test_all_none_and_many_variables_pinned() -> None:
    rng = np.random.default_rng(8)
    H, g, lo, up = ik_problems(rng, B=3)
    n = g.shape[1]
    lo[0], up[0] = 0.0, 0.0  # all pinned: x = 0, no free block at all
    lo[1], up[1] = -np.inf, np.inf  # nothing can be fixed
    many = rng.choice(n, 40, replace=False)  # 40 of 49 pinned, some off zero
    lo[2, many] = up[2, many] = rng.uniform(-0.1, 0.1, 40)
    res = solve_box_qp_batch(H, g, lo, up)
    assert not res.fallback.any()
    assert np.all(res.iterations == [1, 1, res.iterations[2]])
    np.testing.assert_array_equal(res.x[0], 0.0)
    r0 = H[0] @ res.x[0] + g[0]
    np.testing.assert_array_equal(res.active[0], np.where(r0 >= 0, -1, 1))
    np.testing.assert_allclose(res.x[1], np.linalg.solve(H[1], -g[1]), rtol=0, atol=1e-12)
    assert np.all(res.active[1] == 0)
    np.testing.assert_array_equal(res.x[2, many], lo[2, many])
    assert_kkt(res, H, g, lo, up, tol=1e-12)
    for b in range(3):
        np.testing.assert_allclose(res.x[b], bvls_x(H[b], g[b], lo[b], up[b]), rtol=0, atol=1e-10)


@pytest.mark.parametrize("where", ["H", "g", "lower", "upper"])
def test_nan_problem_falls_back_alone(where: str) -> None:
    """A NaN anywhere in one problem sends that problem (only) to the fallback, without a
    crash or an endless loop; the others are solved as usual."""
    rng = np.random.default_rng(9)
    H, g, lo, up = ik_problems(rng, B=3, n=12)
    ref = solve_box_qp_batch(H, g, lo, up)
    arrays = {"H": H, "g": g, "lower": lo, "upper": up}
    bad = {k: v.copy() for k, v in arrays.items()}
    bad[where][1].flat[5] = np.nan
    res = solve_box_qp_batch(bad["H"], bad["g"], bad["lower"], bad["upper"])
    np.testing.assert_array_equal(res.fallback, [False, True, False])
    assert np.all(res.iterations <= 20)
    for b in (0, 2):
        np.testing.assert_array_equal(res.x[b], ref.x[b])
        np.testing.assert_array_equal(res.active[b], ref.active[b])


@pytest.mark.parametrize("seed", range(3))
def test_ill_conditioned_problems(seed: int) -> None:
    """Eigenvalues spread over 1e-2 … 1e6 (condition numbers ~1e8, beyond the fuser's
    ~1e6), unconstrained minimisers partly outside the box: solved without the fallback,
    to the accuracy the conditioning allows (x to ~cond·ε, the KKT residuals to 1e-9)."""
    rng = np.random.default_rng(seed)
    B, n = 4, 30
    Q = np.linalg.qr(rng.standard_normal((B, n, n)))[0]
    H = np.einsum("bij,bj,bkj->bik", Q, 10.0 ** rng.uniform(-2, 6, (B, n)), Q)
    H = 0.5 * (H + H.transpose(0, 2, 1))
    g = -np.einsum("bij,bj->bi", H, rng.standard_normal((B, n)) * 0.5)
    lo, up = -np.ones((B, n)), np.ones((B, n))
    res = solve_box_qp_batch(H, g, lo, up)
    assert not res.fallback.any()
    assert (res.active != 0).any()
    assert_kkt(res, H, g, lo, up)
    for b in range(B):
        np.testing.assert_allclose(res.x[b], daqp_x(H[b], g[b], lo[b], up[b]), rtol=0, atol=1e-6)


def test_compiled_callers_kernel_and_aliased_warm_start() -> None:
    """``active_set_kernel`` (for compiled callers) gives the batch solver's answer, and
    accepts its active-set output as its own warm start."""
    rng = np.random.default_rng(10)
    H, g, lo, up = ik_problems(rng, B=3)
    ref = solve_box_qp_batch(H, g, lo, up)
    warm = np.zeros(g.shape, dtype=np.int8)
    args = (H, g, lo, up, warm, 20, boxqp.BLOCK_TRIES, boxqp.EXCHANGE_TOL, boxqp.KKT_TOL)
    x, active = np.empty_like(g), np.empty(g.shape, dtype=np.int8)
    iterations, failed = np.empty(3, dtype=np.int64), np.empty(3, dtype=np.bool_)
    assert boxqp.active_set_kernel(*args, x, active, iterations, failed) == 0
    assert not failed.any()
    np.testing.assert_array_equal(x, ref.x)
    np.testing.assert_array_equal(active, ref.active)
    np.testing.assert_array_equal(iterations, ref.iterations)
    g2 = g * 1.01
    A = ref.active.copy()
    out = (np.empty_like(g), A, np.empty(3, dtype=np.int64), np.empty(3, dtype=np.bool_))
    assert boxqp.active_set_kernel(H, g2, lo, up, A, *args[5:], *out) == 0
    again = solve_box_qp_batch(H, g2, lo, up, warm=ref.active)
    np.testing.assert_array_equal(out[0], again.x)
    np.testing.assert_array_equal(A, again.active)
    np.testing.assert_array_equal(out[2], again.iterations)
