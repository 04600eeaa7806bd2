"""Kalman filter (eqs. 6-11) against closed forms and textbook matrix algebra."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cometh.fusion.kalman import KalmanState, ca_transition, initial_state, predict, update


def test_transition_is_the_constant_acceleration_model() -> None:
    F = ca_transition(0.1)
    x = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(F @ x, [1 + 0.2 + 0.5 * 3 * 0.01, 2 + 0.3, 3.0])
    np.testing.assert_allclose(ca_transition(0.1) @ ca_transition(0.2), ca_transition(0.3))


def test_first_update_closed_form() -> None:
    # From P = p I, one update with R = r gives K = [p / (p + r), 0, 0].
    p, r, z = 4.0, 1.0, 2.5
    s = initial_state(np.zeros(3), variance=p)
    s2 = update(s, np.full(3, z), r)
    np.testing.assert_allclose(s2.x[:, 0], p / (p + r) * z)
    np.testing.assert_allclose(s2.x[:, 1:], 0.0)
    np.testing.assert_allclose(s2.P[:, 0, 0], p * r / (p + r))


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.001, 0.5),
    st.floats(1e-4, 10.0),
    st.floats(1e-4, 10.0),
    st.integers(0, 2**31 - 1),
)
def test_matches_textbook_matrix_form(dt: float, q: float, r: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 4
    A = rng.normal(size=(n, 3, 3))
    P0 = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(3)
    x0 = rng.normal(size=(n, 3))
    z = rng.normal(size=n)
    got = update(predict(KalmanState(x0, P0), dt, q), z, r)
    F, H = ca_transition(dt), np.array([[1.0, 0.0, 0.0]])
    for i in range(n):
        xm = F @ x0[i]
        Pm = F @ P0[i] @ F.T + q * np.eye(3)
        K = Pm @ H.T @ np.linalg.inv(H @ Pm @ H.T + r)
        xp = xm + (K @ (z[i] - H @ xm)).ravel()
        Pp = (np.eye(3) - K @ H) @ Pm
        np.testing.assert_allclose(got.x[i], xp, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(got.P[i], Pp, rtol=1e-9, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(0.5 * (got.P[i] + got.P[i].T)) > -1e-9)


def test_mask_keeps_unmeasured_prediction() -> None:
    s = predict(initial_state(np.array([1.0, 2.0])), 0.1, 0.5)
    out = update(s, np.array([5.0, 5.0]), 1.0, mask=np.array([True, False]))
    assert out.x[0, 0] != s.x[0, 0]
    np.testing.assert_array_equal(out.x[1], s.x[1])


def test_tracks_a_quadratic_trajectory_exactly_with_tiny_noise() -> None:
    dt = 1 / 30
    s = initial_state(np.zeros(1), variance=100.0)
    for k in range(1, 200):
        t = k * dt
        s = update(predict(s, dt, 1e-10), np.array([0.3 + 0.5 * t + 0.7 * t * t]), 1e-8)
    t = 199 * dt
    np.testing.assert_allclose(s.x[0], [0.3 + 0.5 * t + 0.7 * t * t, 0.5 + 1.4 * t, 1.4], rtol=1e-4)


def test_batch_matches_one_filter_bank_at_a_time() -> None:
    rng = np.random.default_rng(3)
    n_b, n = 4, 5
    dts = rng.uniform(0.01, 0.2, n_b)
    noise = rng.uniform(0.1, 2.0, n_b)
    states = [KalmanState(rng.normal(size=(n, 3)), initial_state(np.zeros(n), 0.5).P)
              for _ in range(n_b)]  # fmt: skip
    batch = KalmanState(np.stack([s.x for s in states]), np.stack([s.P for s in states]))
    pred = predict(batch, dts, noise[:, None])
    z = rng.normal(size=(n_b, n))
    upd = update(pred, z, 0.3)
    for b, s in enumerate(states):
        one = update(predict(s, float(dts[b]), float(noise[b])), z[b], 0.3)
        np.testing.assert_allclose(upd.x[b], one.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(upd.P[b], one.P, rtol=0, atol=1e-12)
