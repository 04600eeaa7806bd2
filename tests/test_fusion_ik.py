"""QP inverse kinematics: the QP against an independent bounded least-squares solver,
bounds, and convergence of the iteration on clean targets."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import cometh.fusion.ik as ik_module
from cometh.fusion.ik import build_qp, solve_box_qp, solve_ik, solve_ik_batch, step_bounds
from cometh.fusion.kernels.fit import FIT_QP_FAILED
from cometh.model import BodyModel
from cometh.model.batch import fk_batch


@pytest.mark.parametrize("seed", range(8))
def test_box_qp_matches_bounded_least_squares(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, nv = 12, 49
    J = rng.normal(scale=0.3, size=(n, 3, nv))
    J[:, :, rng.choice(nv, 10, replace=False)] = 0.0  # unobserved DOFs
    r = rng.normal(scale=0.1, size=(n, 3))
    w = rng.uniform(10, 1000, n)
    lam, prior = 0.5, 2.0
    taken = rng.normal(scale=0.05, size=nv)
    lo = -rng.uniform(0.0, 0.05, nv)
    hi = rng.uniform(0.0, 0.05, nv)
    sol = solve_box_qp(build_qp(J, r, w, lam, lo, hi, prior, taken))
    # Independent: min Σ w‖J dq − r‖² + λ‖dq‖² + prior‖taken + dq‖² as stacked least squares.
    sw = np.sqrt(w)
    A = np.vstack([(J * sw[:, None, None]).reshape(3 * n, nv), np.sqrt(lam) * np.eye(nv),
                   np.sqrt(prior) * np.eye(nv)])  # fmt: skip
    b = np.concatenate([(r * sw[:, None]).ravel(), np.zeros(nv), -np.sqrt(prior) * taken])
    ref = lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-14)
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-8)
    assert np.all(sol.x >= lo - 1e-12) and np.all(sol.x <= hi + 1e-12)
    assert set(np.unique(sol.active)) <= {-1, 0, 1}


def test_warm_start_gives_the_same_solution() -> None:
    rng = np.random.default_rng(9)
    J = rng.normal(size=(12, 3, 49))
    prob = build_qp(
        J, rng.normal(size=(12, 3)), np.ones(12), 1.0, -0.01 * np.ones(49), 0.01 * np.ones(49)
    )
    cold = solve_box_qp(prob)
    warm = solve_box_qp(prob, cold.active)
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-10)


def test_step_bounds_combine_barrier_and_velocity() -> None:
    body = BodyModel(1.75)
    q = body.neutral()
    i = body.dof_index("knee_flexion_l")
    q[i + 1] = body.upper_rad[i] - 0.01  # 0.01 rad below the upper limit
    box = step_bounds(body, q, np.zeros(body.nv), 0.1, gamma=0.5, velocity_scale=1.0)
    lo, hi = box.lower, box.upper
    assert hi[i] == pytest.approx(0.5 * 0.01)
    assert lo[i] == pytest.approx(body.velocity_lower[i] * 0.1)
    box2 = step_bounds(body, q, np.zeros(body.nv), None, gamma=1.0, velocity_scale=1.0)
    lo2, hi2 = box2.lower, box2.upper
    assert np.isinf(lo2[:6]).all() and hi2[i] == pytest.approx(0.01)
    assert np.all(lo <= 0) and np.all(hi >= 0)


def test_ik_recovers_a_pose_from_clean_targets() -> None:
    body = BodyModel(1.8)
    ls = body.landmark_set("coco17")
    truth = body.configuration(
        position_m=[0.4, -0.3, 0.9], yaw_rad=0.5,
        angles={"hip_flexion_l": 0.5, "knee_flexion_l": 0.8, "shoulder_flexion_r": 0.9,
                "elbow_flexion_r": 1.0, "lumbar_flexion": 0.1},
    )  # fmt: skip
    targets = body.landmarks(truth, ls)
    start = body.configuration(position_m=[0.3, -0.2, 0.95], yaw_rad=0.3)
    res = solve_ik(body, start, ls, targets, np.full(len(ls.names), 1e4), dt_s=None,
                   damping=1.0, max_iterations=100, tolerance_m=1e-6)  # fmt: skip
    err = np.linalg.norm(body.landmarks(res.q, ls) - targets, axis=1)
    assert err.max() < 1e-3 and res.residual < res.initial_residual
    assert res.iterations > 1


def test_ik_respects_velocity_limits() -> None:
    body = BodyModel(1.75)
    ls = body.landmark_set("body12")
    q0 = body.neutral()
    far = body.configuration(angles={"knee_flexion_l": 1.5, "hip_flexion_l": 1.0})
    dt = 0.05
    res = solve_ik(body, q0, ls, body.landmarks(far, ls), np.full(12, 1e4), dt_s=dt,
                   velocity_scale=1.0, max_iterations=50)  # fmt: skip
    moved = body.difference(q0, res.q)
    assert np.all(moved <= body.velocity_upper * dt + 1e-9)
    assert np.all(moved >= body.velocity_lower * dt - 1e-9)
    assert moved[body.dof_index("knee_flexion_l")] == pytest.approx(
        body.velocity_upper[body.dof_index("knee_flexion_l")] * dt
    )


def test_ik_keeps_joints_inside_position_limits() -> None:
    body = BodyModel(1.75)
    ls = body.landmark_set("body12")
    q0 = body.neutral()
    target = body.landmarks(q0, ls)
    # Ask for a wrist far behind the back: the elbow cannot hyper-extend past its limit.
    target[ls.names.index("left_wrist")] += [-0.5, 0.0, 0.3]
    res = solve_ik(body, q0, ls, target, np.full(12, 1e4), dt_s=None, max_iterations=100)
    angles = res.q[7:]
    assert np.all(angles >= body.lower_rad[6:] - 1e-9) and np.all(
        angles <= body.upper_rad[6:] + 1e-9
    )


@pytest.mark.parametrize("solver", ["active-set", "daqp"])
def test_a_batch_fits_each_body_as_alone(solver: str) -> None:
    rng = np.random.default_rng(4)
    bodies = [BodyModel(h) for h in (1.6, 1.75, 1.9)]
    ls = bodies[0].landmark_set("body12")
    q0 = np.stack([b.configuration(position_m=[i, 0.0, 0.95]) for i, b in enumerate(bodies)])
    targets, weights = [], []
    for b, q in zip(bodies, q0, strict=True):
        moved = q.copy()
        moved[7:] += rng.normal(0, 0.15, len(moved) - 7)
        targets.append(b.landmarks(moved, ls) + rng.normal(0, 0.01, (12, 3)))
        w = rng.uniform(100, 5000, 12)
        w[rng.random(12) < 0.2] = 0.0
        weights.append(w)
    dt = np.array([0.033, 0.05, 0.2])
    batch = solve_ik_batch(bodies, q0, ls, np.stack(targets), np.stack(weights), dt_s=dt,
                           velocity_scale=3.0, solver=solver)  # fmt: skip
    for i, b in enumerate(bodies):
        one = solve_ik(b, q0[i], ls, targets[i], weights[i], dt_s=float(dt[i]),
                       velocity_scale=3.0, solver=solver)  # fmt: skip
        np.testing.assert_allclose(batch.q[i], one.q, atol=1e-10)
        assert batch.iterations[i] == one.iterations
        np.testing.assert_allclose(batch.positions_m[i], b.landmarks(batch.q[i], ls), atol=1e-10)


def test_both_qp_solvers_give_the_same_fit() -> None:
    body = BodyModel(1.75)
    ls = body.landmark_set("body12")
    q0 = body.neutral()
    far = body.configuration(angles={"knee_flexion_l": 1.2, "elbow_flexion_r": 1.0})
    targets = body.landmarks(far, ls)
    fits = [
        solve_ik(body, q0, ls, targets, np.full(12, 1e3), dt_s=0.05, solver=s)
        for s in ("active-set", "daqp")
    ]
    np.testing.assert_allclose(fits[0].q, fits[1].q, atol=1e-9)


def _batch_problem(seed: int) -> tuple[list[BodyModel], np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    bodies = [BodyModel(h) for h in (1.6, 1.7, 1.8, 1.9)]
    q0 = np.stack([b.configuration(position_m=[i, 0.0, 0.95]) for i, b in enumerate(bodies)])
    ls = bodies[0].landmark_set("body12")
    targets, weights = [], []
    for b, q in zip(bodies, q0, strict=True):
        moved = q.copy()
        moved[7:] += rng.normal(0, 0.2, len(moved) - 7)
        targets.append(b.landmarks(moved, ls) + rng.normal(0, 0.02, (12, 3)))
        weights.append(np.where(rng.random(12) < 0.25, 0.0, rng.uniform(100, 5000, 12)))
    return bodies, q0, np.stack(targets), np.stack(weights)


@pytest.mark.parametrize(
    ("seed", "prior", "dt", "cap"),
    [(0, 0.0, True, 100), (1, 0.0, False, 100), (2, 5.0, True, 100), (3, 0.0, True, 1)],
)
def test_compiled_fit_equals_the_python_loop(seed: int, prior: float, dt: bool, cap: int) -> None:
    """The one-call kernel (``ik_fit``) against the loop over batched kernels."""
    bodies, q0, targets, weights = _batch_problem(seed)
    ls = bodies[0].landmark_set("body12")
    dt_s = np.array([0.033, 0.05, 0.1, 0.02]) if dt else None
    kw = dict(damping=1.0, prior=prior, gamma=1.0, velocity_scale=2.0, max_iterations=cap,
              tolerance_m=1e-3, model_stop=True)  # fmt: skip
    fast = solve_ik_batch(bodies, q0, ls, targets, weights, dt_s=dt_s, **kw)  # type: ignore[arg-type]
    kin = fk_batch(bodies, q0, ls, jacobians=True)
    placed = np.stack([b.placements_m for b in bodies])
    ref = ik_module._fit_loop(bodies, q0, ls, targets, weights, dt_s, kin, None, placed,
                              "active-set", *kw.values())  # type: ignore[arg-type]  # fmt: skip
    for name in ("q", "residual", "initial_residual", "information", "positions_m"):
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), rtol=1e-12, atol=1e-12)
    for name in ("iterations", "converged", "active"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name))
    assert (fast.iterations <= cap).all()


def test_a_body_whose_qp_fails_is_refitted_by_the_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    """A body the kernel hands back (its QP unsolved) gets the DAQP path's fit; the others
    keep the kernel's."""
    bodies, q0, targets, weights = _batch_problem(5)
    ls = bodies[0].landmark_set("body12")
    dt_s = np.full(4, 0.05)
    expected = solve_ik_batch(bodies, q0, ls, targets, weights, dt_s=dt_s, solver="daqp")
    real = ik_module.ik_fit

    def fail_body_two(q: np.ndarray, *args: object) -> None:
        q_in = q.copy()
        real(q, *args)
        q[2] = q_in[2]  # as the kernel leaves a failed body
        status = args[-1]
        assert isinstance(status, np.ndarray)
        status[2] = FIT_QP_FAILED

    monkeypatch.setattr(ik_module, "ik_fit", fail_body_two)
    got = solve_ik_batch(bodies, q0, ls, targets, weights, dt_s=dt_s)
    np.testing.assert_allclose(got.q, expected.q, atol=1e-9)
    np.testing.assert_array_equal(got.iterations, expected.iterations)


def test_an_empty_batch_gives_an_empty_result() -> None:
    body = BodyModel()
    ls = body.landmark_set("body12")
    res = solve_ik_batch([], np.zeros((0, body.nq)), ls, np.zeros((0, 12, 3)), np.zeros((0, 12)),
                         dt_s=np.zeros(0))  # fmt: skip
    assert res.q.shape == (0, body.nq) and res.iterations.shape == (0,)
