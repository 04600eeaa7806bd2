"""Keypoint-level errors on generated scenes: 2D noise, depth noise, surface depth,
occlusion and flying pixels, each present at its configured rate and magnitude."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from cometh.layouts import get_layout
from cometh.sim.config import preset
from cometh.sim.detector import EFFECTS, DeviceOutput
from cometh.sim.noise import keypoint_sigmas, person_scale_px, read_depth
from cometh.sim.occlusion import SurfaceQuery
from cometh.sim.overrides import apply_overrides
from cometh.sim.scene import Scene, build_scene
from sim_helpers import truth_of


def make(name: str, seed: int = 1, **over: Any) -> Scene:
    base = {"people": 4, "seconds": 8.0, "cameras": 3}
    cfg = apply_overrides(
        preset(name), {**base, **{k.replace("__", "."): v for k, v in over.items()}}
    )
    return build_scene(cfg, seed)


def code(ch: str) -> int:
    return EFFECTS.index(ch)


def along_ray(out: DeviceOutput, truth: np.ndarray) -> np.ndarray:
    """Signed error along the camera ray (positive: behind the true point)."""
    ray = truth - out.camera.position_m
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    return np.einsum("nkj,nkj->nk", out.keypoints_m - truth, ray)


def test_depth_noise_grows_quadratically_with_distance() -> None:
    sc = make(
        "clean",
        device__depth_noise_scale=10.0,
        device__kp2d_sigma_scale=0.0,
        device__kp2d_sigma_min_px=0.0,
        people=5,
        seconds=10.0,
    )
    r_all, z_all, dz_all = [], [], []
    for out in sc.outputs:
        truth = truth_of(sc, out)
        ok = np.isfinite(out.keypoints_m[..., 0]) & (out.person[:, None] >= 0)
        z_true = out.camera.to_camera(truth)[..., 2][ok]
        z_meas = out.camera.to_camera(out.keypoints_m)[..., 2][ok]
        sigma = 10.0 * out.camera.model.depth_sigma(z_true)
        r_all.append((z_meas - z_true) / sigma)
        z_all.append(z_true)
        dz_all.append(z_meas - z_true)
    r, z, dz = np.concatenate(r_all), np.concatenate(z_all), np.concatenate(dz_all)
    assert r.size > 5000
    assert np.std(r) == pytest.approx(1.0, abs=0.05)  # exactly the configured model
    near, far = dz[(z > 1.5) & (z < 2.5)], dz[(z > 4.0) & (z < 5.0)]
    assert near.size > 300 and far.size > 300
    # sigma = a + b z^2: about 3.5x from 2 m to 4.5 m (linear growth would give 2.25x).
    assert np.std(far) / np.std(near) > 3.0
    for lo, hi in ((1.0, 2.5), (2.5, 4.0), (4.0, 6.0)):
        sel = (z >= lo) & (z < hi)
        assert np.std(r[sel]) == pytest.approx(1.0, abs=0.08), (lo, hi)


def test_2d_noise_in_pixels_as_configured() -> None:
    sc = make("clean", device__depth_noise_scale=0.0, device__kp2d_sigma_scale=0.8)
    lay = get_layout("body12")
    kappa = keypoint_sigmas(lay.keypoints)
    norm, lateral = [], []
    for out in sc.outputs:
        truth = truth_of(sc, out)
        true = out.person >= 0
        cam = out.camera
        uv_true = cam.project(truth[true]).uv
        uv_meas = cam.project(out.keypoints_m[true]).uv
        hips = cam.to_camera(truth[true][:, [lay.index("left_hip"), lay.index("right_hip")]])
        stature = np.array([sc.motions[p].stature_m for p in out.person[true]])
        s = person_scale_px(cam.model.fx, stature, hips[..., 2].mean(axis=1))
        sigma = np.maximum(1.0, 0.8 * kappa[None] * s[:, None])
        e = (uv_meas - uv_true) / sigma[..., None]
        ok = np.isfinite(e[..., 0])
        norm.append(e[ok])
        lateral.append(np.linalg.norm(out.keypoints_m[true] - truth[true], axis=-1)[ok])
    e = np.concatenate(norm)
    assert e.shape[0] > 3000
    assert np.std(e[:, 0]) == pytest.approx(1.0, abs=0.05)
    assert np.std(e[:, 1]) == pytest.approx(1.0, abs=0.05)
    assert abs(np.mean(e)) < 0.05
    lat = np.concatenate(lateral)
    assert 0.02 < np.median(lat) < 0.09  # a few centimetres, scale-relative like real estimators


def test_surface_depth_biases_toward_camera_and_off_body_pixels_read_the_background() -> None:
    sc = make("panoptic", seed=2)
    along = {ch: [] for ch in ".bof"}
    for out in sc.outputs:
        truth = truth_of(sc, out)
        a = along_ray(out, truth)
        for ch in along:
            sel = (out.effects == code(ch)) & np.isfinite(a)
            along[ch].append(a[sel])
    res = {ch: np.concatenate(v) for ch, v in along.items()}
    assert res["."].size > 1000
    assert -0.12 < np.median(res["."]) < -0.03  # limb surface is in front of the joint
    assert res["b"].size > 20 and np.median(res["b"]) > 0.3  # floor/wall behind the body
    assert res["f"].size > 20 and np.median(res["f"]) > 0.15  # mixed pixels: along the ray
    assert res["o"].size > 50


def test_hidden_keypoints_are_missing_or_take_the_occluders_depth() -> None:
    over = {
        "device__flying_pixel_prob": 0.0,
        "device__depth_patch_px": 100.0,
        "device__snap_prob": 0.0,
        "device__visible_missing_prob": 0.0,
        "device__partial_missing_prob": 0.0,
        "device__swap_body_prob": 0.0,
        "device__swap_arms_prob": 0.0,
        "device__swap_legs_prob": 0.0,
        "device__occluded_missing_prob": 0.4,
    }
    sc = make("panoptic", seed=3, people=5, **over)
    counts = {"h": 0, "o": 0}
    along = []
    for out in sc.outputs:
        true = out.person >= 0
        counts["h"] += int((out.effects[true] == code("h")).sum())
        counts["o"] += int((out.effects[true] == code("o")).sum())
        a = along_ray(out, truth_of(sc, out))
        along.append(a[(out.effects == code("o")) & np.isfinite(a)])
    n = counts["h"] + counts["o"]
    assert n > 400
    assert counts["h"] / n == pytest.approx(0.4, abs=0.05)  # missing at the configured rate
    a = np.concatenate(along)
    assert np.median(a) < -0.15  # reported ones are pulled toward the camera (occluder depth)
    assert np.mean(a < 0) > 0.85
    # Self-occlusion: one person alone still hides keypoints from some views.
    alone = make("panoptic", seed=3, people=1, device__occluded_missing_prob=0.0)
    hidden = sum(int((o.effects == code("o")).sum()) for o in alone.outputs)
    total = sum(o.effects.size for o in alone.outputs)
    assert 0.01 < hidden / total < 0.3
    none = make("panoptic", seed=3, people=5, device__occluded_missing_prob=1.0)
    assert sum(int((o.effects == code("o")).sum()) for o in none.outputs) == 0


def test_flying_pixels_on_edges_at_the_configured_rate() -> None:
    n = 20000
    rng = np.random.default_rng(0)
    shape = (1, n)
    edge = rng.uniform(0, 6, shape)  # distance inside the silhouette edge (px)
    surf = SurfaceQuery(
        z_front=np.full(shape, 3.0),
        front_person=np.zeros(shape, dtype=np.intp),
        front_edge_px=edge,
        same_depth_cover=np.zeros(shape, dtype=bool),
        z_behind=np.full(shape, np.inf),
        out_gap_px=np.full(shape, np.inf),
        out_z=np.full(shape, np.nan),
        out_person=np.full(shape, -1, dtype=np.intp),
        occluder_gap_px=np.full(shape, np.inf),
    )
    bg = np.full(shape, 6.0)
    rd = read_depth(surf, bg, 4.0, 3.0, 0.3, rng.random(shape), rng.random(shape))
    band = edge < 3.0
    assert rd.flying[band].mean() == pytest.approx(0.3, abs=0.02)
    assert not rd.flying[~band].any()
    assert np.all((rd.depth_m[rd.flying] >= 4.5) & (rd.depth_m[rd.flying] <= 6.0))
    assert np.all(rd.depth_m[~rd.flying] == 3.0)
    # No discontinuity where another surface at similar depth also covers the pixel.
    same = SurfaceQuery(**{**surf.__dict__, "same_depth_cover": np.ones(shape, dtype=bool)})
    assert not read_depth(
        same, bg, 4.0, 3.0, 1.0, rng.random(shape), rng.random(shape)
    ).flying.any()
    # On a scene the rate follows the parameter.
    rates = []
    for p in (0.0, 1.0):
        sc = make("panoptic", seed=4, device__flying_pixel_prob=p)
        rates.append(np.mean(np.concatenate([o.effects.ravel() for o in sc.outputs]) == code("f")))
    assert rates[0] == 0.0 and rates[1] > 0.03


def _lag1(sc: Scene) -> float:
    """Correlation of a keypoint's pixel error between consecutive frames."""
    pairs = []
    for out in sc.outputs:
        truth = truth_of(sc, out)
        err = out.camera.project(out.keypoints_m).uv - out.camera.project(truth).uv
        for p in range(len(sc.motions)):
            rows = np.flatnonzero(out.person == p)
            frames = out.frame[rows]
            nxt = np.flatnonzero(np.diff(frames) == 1)
            a, b = err[rows[nxt], :, 0], err[rows[nxt + 1], :, 0]
            ok = np.isfinite(a) & np.isfinite(b)
            pairs.append(np.stack([a[ok], b[ok]], axis=1))
    x = np.concatenate(pairs)
    return float(np.corrcoef(x[:, 0], x[:, 1])[0, 1])


def test_2d_noise_is_correlated_over_frames_as_configured() -> None:
    base = {"device__depth_noise_scale": 0.0, "people": 2, "cameras": 2}
    rho = np.exp(-(1 / 30) / 0.1)
    assert _lag1(make("clean", **base, device__kp2d_noise_tau_s=0.1)) == pytest.approx(
        rho, abs=0.06
    )
    assert abs(_lag1(make("clean", **base, device__kp2d_noise_tau_s=0.0))) < 0.08
