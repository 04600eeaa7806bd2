"""The compiled fuser kernels against the numpy functions they replace, on random inputs."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cometh.fusion.association import assign, association_cost
from cometh.fusion.config import FusionConfig
from cometh.fusion.kalman import KalmanState, initial_state, predict, update
from cometh.fusion.kernels import (
    assign_by_group,
    ca_predict,
    clean_rows,
    correct_states,
    hungarian,
    kalman_correct,
    kappa2_cost,
    qp_terms,
    quantile_cost,
    step_box,
)
from cometh.fusion.merge import merge_detections, undo_swaps
from cometh.fusion.outliers import BoneSet, remove_outliers_batch
from cometh.fusion.preprocess import preprocess_messages
from cometh.fusion.qp import build_qp_batch, step_bounds_batch
from cometh.fusion.swap import correct_swaps, swap_matrix, swap_permutations
from cometh.io import Detection, Device, Message
from cometh.layouts import get_layout
from cometh.model import BodyModel

NAMES = get_layout("body12").keypoints


def _scene(seed: int, n_bodies: int = 4, n_rows: int = 12) -> tuple[np.ndarray, ...]:
    """Bodies' predictions (B, K, 3) and noisy, swapped, holed detections of them."""
    rng = np.random.default_rng(seed)
    body = BodyModel(1.75)
    base = body.keypoints(body.neutral(), "body12")
    pred = base[None] + rng.normal(0, 1.0, (n_bodies, 1, 3)) * [1, 1, 0]
    owner = rng.integers(0, n_bodies, n_rows)
    x = pred[owner] + rng.normal(0, 0.03, (n_rows, len(NAMES), 3))
    perms = swap_permutations(NAMES)
    for r in range(n_rows):
        if rng.random() < 0.3:
            x[r] = x[r, perms[rng.choice(list(perms))]]
        x[r, rng.random(len(NAMES)) < 0.15] = np.nan
        if rng.random() < 0.4:  # a flying keypoint
            x[r, rng.integers(len(NAMES))] += rng.normal(0, 0.5, 3)
    return pred, owner, x


@pytest.mark.parametrize("seed", range(6))
def test_kappa2_cost_matches_association_cost(seed: int) -> None:
    pred, _, x = _scene(seed)
    full = swap_permutations(NAMES)["full"]
    plain = kappa2_cost(x, pred, np.zeros(0, dtype=np.int64))
    np.testing.assert_allclose(plain, association_cost(x, pred), rtol=0, atol=1e-12)
    both = kappa2_cost(x, pred, full.astype(np.int64))
    ref = np.minimum(association_cost(x, pred), association_cost(x[:, full], pred))
    np.testing.assert_allclose(both, ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("q", [0.35, 0.5, 1.0])
def test_quantile_cost_matches_association_cost(seed: int, q: float) -> None:
    pred, _, x = _scene(seed)
    full = swap_permutations(NAMES)["full"]
    plain = quantile_cost(x, pred, np.zeros(0, dtype=np.int64), q)
    ref = association_cost(x, pred, "quantile", q)
    np.testing.assert_allclose(plain, ref, rtol=0, atol=1e-12)
    both = quantile_cost(x, pred, full.astype(np.int64), q)
    swapped = association_cost(x[:, full], pred, "quantile", q)
    np.testing.assert_allclose(both, np.minimum(ref, swapped), rtol=0, atol=1e-12)
    if q == 0.5:  # the median, computed here directly for each pair
        for b in range(pred.shape[0]):
            for j in range(x.shape[0]):
                d = np.linalg.norm(pred[b] - x[j], axis=1)
                d = d[np.isfinite(d)]
                assert plain[b, j] == pytest.approx(np.median(d) if d.size else np.inf)


def _bones() -> BoneSet:
    body = BodyModel(1.0)
    idx = {n: i for i, n in enumerate(NAMES)}
    return BoneSet.build(
        [
            (idx[a], idx[b], bone.proportion)
            for bone in body.definition.bones
            for a, b in bone.pairs
            if a in idx and b in idx
        ],
        len(NAMES),
    )


@pytest.mark.parametrize("seed", range(8))
def test_clean_rows_matches_swaps_then_outliers(seed: int) -> None:
    pred, owner, x = _scene(seed)
    rng = np.random.default_rng(100 + seed)
    confirmed = rng.random(pred.shape[0]) < 0.7
    heights = rng.uniform(1.6, 1.9, pred.shape[0])
    bones = _bones()
    # Each body's own bone lengths (a calibration), not only its stature's.
    lengths = heights[:, None] * bones.length_m * rng.uniform(0.9, 1.1, (len(heights), 1))
    lengths = lengths * rng.uniform(0.95, 1.05, lengths.shape)
    cfg = FusionConfig()
    conf = confirmed[owner]
    ref = x.copy()
    if conf.any():
        ref[conf] = correct_swaps(ref[conf], pred[owner][conf], NAMES, cfg.swap_margin).keypoints_m
    ref_res = remove_outliers_batch(
        ref, bones, rel=cfg.bone_tolerance, abs_m=cfg.bone_tolerance_m, predicted_m=pred[owner],
        gate_m=np.where(conf, cfg.keypoint_gate_m, np.inf), lengths_m=lengths[owner],
    )  # fmt: skip
    perms = swap_permutations(NAMES)
    out = x.copy()
    removed = np.zeros(x.shape[:2], dtype=bool)
    swapped = np.zeros(len(x), dtype=np.int64)
    gated = np.full_like(x, -1.0)
    clean_rows(
        out, np.ascontiguousarray(pred[owner]), conf,
        np.array([perms[k] for k in perms], dtype=np.int64), cfg.swap_margin,
        cfg.keypoint_gate_m, bones.a, bones.b, np.ascontiguousarray(lengths[owner]),
        cfg.bone_tolerance, cfg.bone_tolerance_m, removed, swapped, gated,
    )  # fmt: skip
    np.testing.assert_array_equal(out, ref_res.keypoints_m)
    # The rows before the bone test: swaps undone and the gate only (no bones).
    ref_gated = remove_outliers_batch(
        ref, BoneSet.build([], x.shape[1]), rel=cfg.bone_tolerance, abs_m=cfg.bone_tolerance_m,
        predicted_m=pred[owner], gate_m=np.where(conf, cfg.keypoint_gate_m, np.inf),
    )  # fmt: skip
    np.testing.assert_array_equal(gated, ref_gated.keypoints_m)
    np.testing.assert_array_equal(removed, ref_res.removed)
    merged = merge_detections(
        x, np.ones(x.shape[:2]), owner, pred, confirmed, lengths, NAMES, bones, cfg
    )
    np.testing.assert_array_equal(merged.cleaned_m, ref_res.keypoints_m)
    for b in range(pred.shape[0]):  # the weighted mean of what is left
        rows = ref_res.keypoints_m[owner == b]
        ok = np.isfinite(rows).all(axis=2)
        n = ok.sum(axis=0)
        mean = np.where(ok[:, :, None], rows, 0).sum(axis=0) / np.maximum(n, 1)[:, None]
        np.testing.assert_allclose(merged.weights[b], n, atol=0)
        np.testing.assert_allclose(merged.targets_m[b][n > 0], mean[n > 0], atol=1e-12)
    # The swap step alone, then the merge without it: the same as the merge with it.
    unswapped, swap = undo_swaps(x, owner, pred, confirmed, NAMES, cfg)
    np.testing.assert_array_equal(unswapped, ref)  # correct_swaps on the confirmed rows
    assert int((swap >= 0).sum()) == merged.swaps
    matrix = swap_matrix(NAMES)
    for r in np.flatnonzero(swap >= 0):  # the permutation it names is the one applied
        np.testing.assert_array_equal(unswapped[r], x[r][matrix[swap[r]]])
    after = merge_detections(unswapped, np.ones(x.shape[:2]), owner, pred, confirmed, lengths,
                             NAMES, bones, cfg, swaps_undone=True)  # fmt: skip
    assert after.swaps == 0
    for field in ("targets_m", "weights", "cleaned_m", "gated_m"):
        np.testing.assert_array_equal(getattr(after, field), getattr(merged, field))


@pytest.mark.parametrize("seed", range(4))
def test_qp_terms_match_build_qp_batch(seed: int) -> None:
    body = BodyModel()
    lset = body.landmark_set("body12")
    rng = np.random.default_rng(seed)
    n_b, n, nv = 3, len(NAMES), body.nv
    J = rng.normal(size=(n_b, n, 3, nv)) * lset.support[None, :, None, :]
    r = rng.normal(size=(n_b, n, 3))
    w = rng.uniform(0, 100, (n_b, n)) * (rng.random((n_b, n)) > 0.2)
    taken = rng.normal(size=(n_b, nv))
    lo, hi = -np.ones((n_b, nv)), np.ones((n_b, nv))
    ref = build_qp_batch(J, r, w, 1.5, lo, hi, 0.3, taken)
    rows, cols = np.nonzero(lset.support)
    ptr = np.searchsorted(rows, np.arange(n + 1)).astype(np.int64)
    H, g = np.empty((n_b, nv, nv)), np.empty((n_b, nv))
    qp_terms(J, r, w, ptr, cols.astype(np.int64), 1.8, 0.3, taken, H, g)
    np.testing.assert_allclose(H, ref.H, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(g, ref.g, rtol=1e-12, atol=1e-9)


def test_kalman_kernels_match_predict_and_update() -> None:
    rng = np.random.default_rng(5)
    n_b, n = 3, 49
    x = rng.normal(size=(n_b, n, 3))
    P = np.stack([initial_state(np.zeros(n), v).P for v in (0.5, 1.0, 2.0)])
    dt = rng.uniform(0.01, 0.1, n_b)
    noise = rng.uniform(0.5, 3.0, n_b)
    ref = predict(KalmanState(x, P), dt, noise[:, None])
    xk, Pk = x.copy(), P.copy()
    ca_predict(xk, Pk, dt, noise)
    np.testing.assert_allclose(xk, ref.x, atol=1e-12)
    np.testing.assert_allclose(Pk, ref.P, atol=1e-12)
    z, r = rng.normal(size=(n_b, n)), rng.uniform(0.1, 2.0, (n_b, n))
    ref2 = update(ref, z, r)
    kalman_correct(xk, Pk, z, r)
    np.testing.assert_allclose(xk, ref2.x, atol=1e-12)
    np.testing.assert_allclose(Pk, ref2.P, atol=1e-12)


@pytest.mark.parametrize("layouts", [["body12", "coco17"], ["coco17"]])
def test_preprocess_filters_and_weights_each_keypoint(layouts: list[str]) -> None:
    """Mixed layout sizes (padded) and one size (stacked at once), devices known or not,
    confidences given or not."""
    rng = np.random.default_rng(2)
    cfg = FusionConfig(min_keypoints=4, min_confidence=0.2)
    dev = Device("cam", np.zeros(3), np.eye(3), rate_hz=30.0, max_range_m=3.0)
    msgs, devs, maps = [], [], []
    internal = list(dict.fromkeys(get_layout("body12").keypoints + get_layout("coco17").keypoints))
    for i in range(4):
        lay = get_layout(layouts[i % len(layouts)])
        dets = []
        for _ in range(3):
            kp = rng.uniform(-3, 3, (len(lay), 3))
            kp[rng.random(len(lay)) < 0.2] = np.nan
            given = rng.random() < 0.8
            dets.append(Detection(kp, rng.uniform(0, 1, len(lay)) if given else None))
        msgs.append(Message(device="cam", timestamp=0.0, layout=lay.name, detections=dets))
        devs.append(dev if i < 3 else None)
        maps.append(np.array([internal.index(n) for n in lay.keypoints]))
    obs = preprocess_messages(msgs, devs, cfg, maps, len(internal))
    row = 0
    dropped = 0
    for m, d, li in zip(msgs, devs, maps, strict=True):
        for det in m.detections:
            dist = np.linalg.norm(det.keypoints_m, axis=1)
            conf = np.ones(len(dist)) if det.confidence is None else np.asarray(det.confidence)
            ok = np.isfinite(det.keypoints_m).all(axis=1) & (conf >= 0.2)
            if d is not None:
                ok &= dist <= 3.0 * cfg.range_scale
            if ok.sum() < 4:
                dropped += 1
                continue
            sigma = cfg.noise_sigma0_m + cfg.noise_k_per_m * (dist if d is not None else 0) ** 2
            w = np.zeros(len(internal))
            w[li[ok]] = (conf / sigma**2)[ok]
            np.testing.assert_allclose(obs.weights[row], w, rtol=1e-12)
            assert np.isfinite(obs.keypoints_m[row][li[ok]]).all()
            assert np.isnan(obs.keypoints_m[row][w == 0]).all()
            row += 1
    assert row == len(obs.devices) and obs.dropped == dropped


@pytest.mark.parametrize("with_dt", [True, False])
def test_step_box_matches_step_bounds_and_pins_unobserved_dofs(with_dt: bool) -> None:
    body = BodyModel()
    lset = body.landmark_set("body12")
    rng = np.random.default_rng(8)
    n_b = 3
    q = np.stack([body.neutral() for _ in range(n_b)])
    q[:, 7:] += rng.normal(0, 0.6, (n_b, body.nq - 7))  # some joints beyond their limits
    taken = rng.normal(0, 0.05, (n_b, body.nv))
    dt = rng.uniform(0.02, 0.1, n_b)
    ref = step_bounds_batch(body, q, taken, dt if with_dt else None, 0.8, 2.0)
    w = rng.uniform(1, 10, (n_b, len(NAMES)))
    w[0, :] = 0.0
    w[0, NAMES.index("left_wrist")] = 5.0  # body 0 sees one wrist only
    rows, cols = np.nonzero(lset.support)
    ptr = np.searchsorted(rows, np.arange(len(NAMES) + 1)).astype(np.int64)
    for pin_still in (False, True):
        lo, hi = np.empty((n_b, body.nv)), np.empty((n_b, body.nv))
        step_box(
            q, taken, dt if with_dt else np.zeros(0), body.lower_rad, body.upper_rad,
            body.velocity_lower, body.velocity_upper, 0.8, 2.0, w, ptr, cols.astype(np.int64),
            pin_still, lo, hi,
        )  # fmt: skip
        moving = (w > 0).astype(float) @ lset.support.astype(float) > 0
        keep = moving | (not pin_still)
        np.testing.assert_array_equal(lo[keep], ref.lower[keep])
        np.testing.assert_array_equal(hi[keep], ref.upper[keep])
        assert np.all(lo[~keep] == 0) and np.all(hi[~keep] == 0)
    assert not moving[0, body.dof_index("knee_flexion_r")]
    assert moving[0, body.dof_index("elbow_flexion_l")]


@pytest.mark.parametrize("shape", [(1, 1), (3, 5), (7, 7), (6, 12), (12, 20)])
@pytest.mark.parametrize("seed", range(5))
def test_hungarian_matches_scipy(shape: tuple[int, int], seed: int) -> None:
    from scipy.optimize import linear_sum_assignment

    rng = np.random.default_rng(seed)
    cost = rng.uniform(0, 1, shape)
    cost[rng.random(shape) < 0.3] = 1e9  # forbidden pairs, as assign() masks them
    cols = hungarian(cost)
    rows_ref, cols_ref = linear_sum_assignment(cost)
    assert len(set(cols.tolist())) == shape[0]
    assert cost[np.arange(shape[0]), cols].sum() == pytest.approx(
        cost[rows_ref, cols_ref].sum(), rel=1e-12
    )


@pytest.mark.parametrize("seed", range(6))
def test_assign_by_group_is_assign_per_device(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_b, n_m, n_g = int(rng.integers(0, 8)), int(rng.integers(1, 30)), 4
    cost = rng.uniform(0, 1.2, (n_b, n_m))
    cost[rng.random(cost.shape) < 0.1] = np.inf
    group = rng.integers(0, n_g, n_m).astype(np.int64)
    got = assign_by_group(cost, group, n_g, 0.6)
    want = np.full(n_m, -1)
    for gi in range(n_g):
        cols = np.flatnonzero(group == gi)
        for b, a in assign(cost[:, cols], 0.6).pairs:
            want[cols[a]] = b
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("adaptive", [False, True])
def test_correct_states_is_the_measurement_step(adaptive: bool) -> None:
    """Against Pinocchio's difference and integrate, :func:`update` and a clip, on the
    rows fitted (the others untouched)."""
    body = BodyModel()
    tree = body.tree
    rng = np.random.default_rng(12)
    n_b, nv = 4, body.nv
    q = np.stack([body.configuration(position_m=[i, 0.0, 1.0]) for i in range(n_b)])
    q[:, 7:] += rng.normal(0, 0.3, (n_b, q.shape[1] - 7))
    x = rng.normal(0, 0.1, (n_b, nv, 3))
    x[:, :, 0] = 0.0
    P = np.stack([initial_state(np.zeros(nv), v).P for v in rng.uniform(0.1, 1.0, n_b)])
    active = rng.integers(-1, 2, (n_b, nv)).astype(np.int8)
    rows = np.array([2, 0])
    q_fit = np.stack([pin.integrate(body.model, q[b], rng.normal(0, 0.4, nv)) for b in rows])
    act_fit = rng.integers(-1, 2, (2, nv)).astype(np.int8)
    info = rng.uniform(0.0, 50.0, (2, nv))
    info[rng.random(info.shape) < 0.2] = 0.0  # DOFs the fit did not observe
    ref_q, ref_x, ref_P = q.copy(), x.copy(), P.copy()
    for i, b in enumerate(rows):
        z = pin.difference(body.model, q[b], q_fit[i])
        r = 0.02 / np.maximum(info[i], 1e-6) if adaptive else np.full(nv, 0.02)
        r[info[i] == 0.0] = 1e30  # no measurement of an unobserved DOF ...
        st = update(KalmanState(x[b], P[b]), z, r)
        qb = pin.integrate(body.model, q[b], st.x[:, 0])
        qb[7:] = np.clip(qb[7:], body.lower_rad[6:], body.upper_rad[6:])
        ref_q[b], ref_x[b], ref_P[b] = qb, st.x, st.P
        ref_x[b, :, 0] = 0.0
        ref_x[b, info[i] == 0.0, 1:] = 0.0  # ... and it holds still
    ref_active = active.copy()
    ref_active[rows] = act_fit
    correct_states(q, x, P, active, rows, q_fit, act_fit, info, 0.02, adaptive,
                   body.lower_rad, body.upper_rad, tree.free, tree.idx_q, tree.idx_v)  # fmt: skip
    np.testing.assert_allclose(q, ref_q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(x, ref_x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(P, ref_P, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(active, ref_active)
    assert np.array_equal(q[[1, 3]], ref_q[[1, 3]])
