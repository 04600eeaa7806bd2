"""The compiled batch kinematics against Pinocchio, and the tree it is built from."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cometh.errors import ModelError
from cometh.model import BodyModel
from cometh.model.batch import difference_batch, fk_batch, fk_batch_pinocchio, integrate_batch


def _bodies() -> list[BodyModel]:
    bodies = [BodyModel(1.55 + 0.1 * i) for i in range(4)]
    bodies[1].set_segment_scales({"femur_l": 1.04, "humerus_r": 0.96, "thorax": 1.02})
    bodies[3].set_geometry(1.9, {"tibia_r": 0.97, "head": 1.05})
    return bodies


def _configurations(bodies: list[BodyModel], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    qs = np.stack([b.neutral() for b in bodies])
    qs[:, :3] += rng.normal(0.0, 2.0, (len(bodies), 3))
    quat = rng.normal(size=(len(bodies), 4))
    qs[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    qs[:, 7:] += rng.normal(0.0, 0.5, (len(bodies), qs.shape[1] - 7))
    return qs


@pytest.mark.parametrize("layout", ["body12", "coco17", "body25"])
@pytest.mark.parametrize("seed", range(3))
def test_kernel_matches_pinocchio(layout: str, seed: int) -> None:
    bodies = _bodies()
    lset = bodies[0].landmark_set(layout)
    qs = _configurations(bodies, seed)
    fast = fk_batch(bodies, qs, lset, jacobians=True)
    ref = fk_batch_pinocchio(bodies, qs, lset, jacobians=True)
    assert fast.jacobians is not None and ref.jacobians is not None
    np.testing.assert_allclose(fast.positions_m, ref.positions_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.jacobians, ref.jacobians, rtol=0, atol=1e-12)
    no_jac = fk_batch(bodies, qs, lset)
    assert no_jac.jacobians is None
    np.testing.assert_array_equal(no_jac.positions_m, fast.positions_m)
    for b, body in enumerate(bodies):  # and the one-body Pinocchio path
        one = body.fk(qs[b], lset, jacobians=True)
        np.testing.assert_allclose(fast.positions_m[b], one.positions_m, atol=1e-12)


def test_jacobian_against_finite_differences() -> None:
    bodies = _bodies()[:2]
    lset = bodies[0].landmark_set("body12")
    qs = _configurations(bodies, 7)
    J = fk_batch(bodies, qs, lset, jacobians=True).jacobians
    assert J is not None
    eps = 1e-6
    for i in range(bodies[0].nv):
        dq = np.zeros((len(bodies), bodies[0].nv))
        dq[:, i] = eps
        plus = fk_batch(bodies, integrate_batch(bodies, qs, dq), lset).positions_m
        minus = fk_batch(bodies, integrate_batch(bodies, qs, -dq), lset).positions_m
        np.testing.assert_allclose((plus - minus) / (2 * eps), J[..., i], atol=1e-7)


def test_rescaling_reaches_the_kernel() -> None:
    body = BodyModel(1.7)
    lset = body.landmark_set("body12")
    q = body.neutral()[None]
    before = fk_batch([body], q, lset).positions_m
    body.set_height(1.9)
    after = fk_batch([body], q, lset).positions_m
    np.testing.assert_allclose(after, fk_batch_pinocchio([body], q, lset).positions_m, atol=1e-12)
    assert not np.allclose(before, after)


def test_shapes_are_checked_and_empty_batches_work() -> None:
    body = BodyModel()
    lset = body.landmark_set("body12")
    with pytest.raises(ModelError, match="shape"):
        fk_batch([body], np.zeros((1, 3)), lset)
    bad = body.neutral()[None].copy()
    bad[0, 9] = np.nan
    with pytest.raises(ModelError, match="finite"):
        fk_batch([body], bad, lset)
    empty = fk_batch([], np.zeros((0, body.nq)), lset, jacobians=True)
    assert empty.positions_m.shape == (0, 12, 3)


@pytest.mark.parametrize("scale", [0.0, 1e-9, 1e-5, 3e-3, 6e-3, 0.1, 0.29, 0.35, 1.0, 3.0])
def test_integrate_and_difference_match_pinocchio(scale: float) -> None:
    """Every step size (θ ≈ 1.7 × scale), through the series and closed forms, across
    their switches (θ = 0.5, 0.6), and beyond θ = π."""
    bodies = _bodies()
    rng = np.random.default_rng(11)
    for seed in range(5):
        qs = _configurations(bodies, seed)
        dq = rng.normal(size=(len(bodies), bodies[0].nv)) * scale
        q1 = integrate_batch(bodies, qs, dq)
        ref = np.stack([pin.integrate(b.model, qs[i], dq[i]) for i, b in enumerate(bodies)])
        np.testing.assert_allclose(q1, ref, rtol=0, atol=1e-13)
        back = difference_batch(bodies, qs, q1)
        ref_back = np.stack([pin.difference(b.model, qs[i], q1[i]) for i, b in enumerate(bodies)])
        np.testing.assert_allclose(back, ref_back, rtol=0, atol=1e-13)
        short = np.linalg.norm(dq[:, 3:6], axis=1) < 3.0  # below π: q ⊕ v ⊖ q = v
        np.testing.assert_allclose(back[short], dq[short], rtol=0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1.5, 1.5), min_size=6, max_size=6),
    st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
        lambda u: sum(x * x for x in u) > 1e-3
    ),
)
def test_root_step_is_the_se3_exponential(v: list[float], quat: list[float]) -> None:
    """The root moves as M₁ = M₀ exp(v): checked against Pinocchio's exp6 and SE(3)
    product, with the quaternion unit and on q₀'s side (q₀ · q₁ ≥ 0)."""
    body = BodyModel()
    q = body.neutral()
    q[:3] = [0.3, -1.2, 0.9]
    q[3:7] = np.asarray(quat) / np.linalg.norm(quat)
    dq = np.zeros(body.nv)
    dq[:6] = v
    q1 = integrate_batch([body], q[None], dq[None])[0]
    M0 = pin.XYZQUATToSE3(q[:7])
    M1 = M0 * pin.exp6(pin.Motion(np.asarray(v)))
    np.testing.assert_allclose(q1[:3], M1.translation, atol=1e-12)
    np.testing.assert_allclose(pin.XYZQUATToSE3(q1[:7]).rotation, M1.rotation, atol=1e-12)
    assert abs(np.linalg.norm(q1[3:7]) - 1.0) < 1e-14
    assert np.dot(q1[3:7], q[3:7]) >= -1e-12
    np.testing.assert_array_equal(q1[7:], q[7:])
    back = difference_batch([body], q[None], q1[None])[0]
    np.testing.assert_allclose(back[:6], pin.log6(M0.actInv(M1)).vector, atol=1e-11)


def test_exponential_coefficients_against_60_digit_arithmetic() -> None:
    """a = (1 − cos θ)/θ², b = (θ − sin θ)/θ³, c = (1 − (θ/2)cot(θ/2))/θ² of the SE(3)
    exp and log, against Taylor sums in 60-digit decimals, on both sides of each switch."""
    from decimal import Decimal, localcontext

    from cometh.model.kernels import _coef_b, _coef_c, _sinc_half

    def sin_cos(x: Decimal) -> tuple[Decimal, Decimal]:
        out = []
        for start in (x, Decimal(1)):
            total, term, n = Decimal(0), start, 1 if start is x else 0
            while abs(term) > Decimal(10) ** -58:
                total += term
                term = -term * x * x / ((n + 1) * (n + 2))
                n += 2
            out.append(total)
        return out[0], out[1]

    with localcontext() as ctx:
        ctx.prec = 60
        for th in [*np.geomspace(1e-9, 3.1, 300), 0.5 - 1e-12, 0.5, 0.6 - 1e-12, 0.6]:
            x, t2 = Decimal(float(th)), float(th) ** 2
            s, c = sin_cos(x)
            sh, ch = sin_cos(x / 2)
            ref = ((1 - c) / (x * x), (x - s) / (x * x * x), (1 - x / 2 * ch / sh) / (x * x))
            got = (0.5 * _sinc_half(th) ** 2, _coef_b(th, t2), _coef_c(th, t2))
            for g, r in zip(got, ref, strict=True):
                assert abs((Decimal(g) - r) / r) < Decimal("1e-14"), (th, g, r)
