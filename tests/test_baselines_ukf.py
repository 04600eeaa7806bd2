"""The unscented Kalman filter of the OpenPTrack baseline against the linear Kalman filter."""

import numpy as np

from cometh.baselines.ukf import (
    UkfState,
    cv_process_noise,
    cv_transition,
    sigma_points,
    sigma_weights,
    ukf_predict,
    ukf_update,
)


def test_weights_sum_to_one_and_points_reproduce_moments() -> None:
    for alpha, kappa in ((1.0, 0.0), (0.5, 1.0)):
        w = sigma_weights(6, alpha=alpha, kappa=kappa)
        assert np.isclose(w.wm.sum(), 1.0)
        rng = np.random.default_rng(0)
        a = rng.normal(size=(6, 6))
        st = UkfState(rng.normal(size=6), a @ a.T + np.eye(6))
        pts = sigma_points(st, w)
        mean = w.wm @ pts
        d = pts - mean
        assert np.allclose(mean, st.x)
        assert np.allclose((w.wc[:, None, None] * d[:, :, None] * d[:, None, :]).sum(0), st.P)


def test_ukf_equals_kalman_filter_on_a_linear_model() -> None:
    rng = np.random.default_rng(1)
    dt = 1 / 30
    F, Q = cv_transition(dt), cv_process_noise(dt, 2.0)
    H = np.hstack([np.eye(3), np.zeros((3, 3))])
    R = 0.05**2 * np.eye(3)
    x, P = np.zeros(6), np.eye(6)
    st = UkfState(x.copy(), P.copy())
    w = sigma_weights(6)
    for _ in range(50):
        z = rng.normal(size=3)
        x, P = F @ x, F @ P @ F.T + Q  # Kalman predict
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x, P = x + K @ (z - H @ x), (np.eye(6) - K @ H) @ P
        st = ukf_predict(st, lambda s: s @ F.T, Q, w)
        st = ukf_update(st, z, lambda s: s[..., :3], R, w).state
        assert np.allclose(st.x, x, atol=1e-9)
        assert np.allclose(st.P, P, atol=1e-9)


def test_batched_states_are_independent() -> None:
    w = sigma_weights(6)
    st = UkfState(np.zeros((4, 6)), np.stack([np.eye(6) * (k + 1) for k in range(4)]))
    up = ukf_update(st, np.ones((4, 3)), lambda s: s[..., :3], np.eye(3), w)
    gains = up.state.x[:, 0]
    assert np.allclose(gains, [(k + 1) / (k + 2) for k in range(4)])
    assert up.S.shape == (4, 3, 3)


def test_cv_model_matrices_batch_over_dt() -> None:
    F = cv_transition(np.array([0.1, 0.2]))
    assert F.shape == (2, 6, 6) and np.isclose(F[1, 0, 3], 0.2) and F[0, 3, 0] == 0
    Q = cv_process_noise(0.1, 2.0)
    assert np.allclose(
        Q, 4.0 * np.kron([[0.1**4 / 4, 0.1**3 / 2], [0.1**3 / 2, 0.1**2]], np.eye(3))
    )
    assert np.allclose(cv_process_noise(np.array([0.1, 0.3]), 2.0)[0], Q)
