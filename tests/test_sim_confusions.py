"""Detection-level mistakes at their configured rates: swaps, snapping, misses, ghosts."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest

from cometh.layouts import get_layout
from cometh.sim.config import preset
from cometh.sim.confusions import swap_permutations, view_factor
from cometh.sim.detector import EFFECTS
from cometh.sim.noise import person_scale_px
from cometh.sim.overrides import apply_overrides
from cometh.sim.processes import bursty, rng_for
from cometh.sim.scene import Scene, build_scene
from sim_helpers import truth_of


def make(seed: int = 1, **over: Any) -> Scene:
    base = {"people": 3, "seconds": 10.0, "cameras": 3}
    cfg = apply_overrides(
        preset("clean"), {**base, **{k.replace("__", "."): v for k, v in over.items()}}
    )
    return build_scene(cfg, seed)


def test_bursty_process_has_the_stationary_rate_and_episode_length() -> None:
    rng = rng_for(0, "test")
    x = bursty(rng, 0.2, 10.0, (20000, 4))
    assert x.mean() == pytest.approx(0.2, abs=0.02)
    starts = (x[1:] & ~x[:-1]).sum()
    assert x[1:].sum() / starts == pytest.approx(10.0, rel=0.15)  # mean episode length
    y = bursty(rng, 0.2, 0.0, (20000, 4))
    assert y.mean() == pytest.approx(0.2, abs=0.01)
    assert y[1:].sum() / (y[1:] & ~y[:-1]).sum() < 1.5


def test_view_factor_keeps_the_mean_and_prefers_back_views() -> None:
    theta = np.linspace(-np.pi, np.pi, 100001)
    f = view_factor(np.cos(theta), 3.0)
    assert f.mean() == pytest.approx(1.0, abs=1e-3)
    assert view_factor(np.array([-1.0]), 3.0)[0] / view_factor(np.array([1.0]), 3.0)[0] == 3.0
    perms = swap_permutations("body12").perms
    lay = get_layout("body12")
    assert perms[0][lay.index("left_shoulder")] == lay.index("right_shoulder")
    assert perms[1][lay.index("left_shoulder")] == lay.index("left_shoulder")  # arms: not shoulders
    assert perms[1][lay.index("left_wrist")] == lay.index("right_wrist")
    assert perms[2][lay.index("left_ankle")] == lay.index("right_ankle")


def test_swaps_at_the_configured_rate_exchange_left_and_right() -> None:
    sc = make(
        device__swap_body_prob=0.2,
        device__swap_legs_prob=0.1,
        device__swap_back_factor=1.0,
        device__swap_burst_s=0.0,
    )
    lay = get_layout("body12")
    ls, rs = lay.index("left_shoulder"), lay.index("right_shoulder")
    body = legs = n = 0
    closer = []
    for out in sc.outputs:
        true = out.person >= 0
        n += int(true.sum())
        body += int((out.swap[true] & 1).astype(bool).sum())
        legs += int((out.swap[true] & 4).astype(bool).sum())
        truth = truth_of(sc, out)
        sel = true & ((out.swap & 1) > 0) & ((out.swap & 2) == 0)
        d_same = np.linalg.norm(out.keypoints_m[sel, ls] - truth[sel, ls], axis=-1)
        d_other = np.linalg.norm(out.keypoints_m[sel, ls] - truth[sel, rs], axis=-1)
        ok = np.isfinite(d_same)
        closer.append(d_other[ok] < d_same[ok])
    assert n > 1500
    assert body / n == pytest.approx(0.2, abs=0.03)
    assert legs / n == pytest.approx(0.1, abs=0.025)
    assert np.mean(np.concatenate(closer)) > 0.9  # left shoulder reported on the right one
    none = make(device__swap_body_prob=0.0)
    assert all(not o.swap.any() for o in none.outputs)


def test_swaps_are_likelier_from_behind() -> None:
    sc = make(
        seed=2,
        seconds=20.0,
        device__swap_body_prob=0.2,
        device__swap_back_factor=6.0,
        device__swap_burst_s=0.0,
    )
    lay = get_layout("body12")
    front, back = [], []
    for out in sc.outputs:
        truth = truth_of(sc, out)
        true = out.person >= 0
        lr = truth[true][:, lay.index("left_hip"), :2] - truth[true][:, lay.index("right_hip"), :2]
        fwd = np.stack([lr[:, 1], -lr[:, 0]], axis=1)
        mid = 0.5 * (
            truth[true][:, lay.index("left_hip"), :2] + truth[true][:, lay.index("right_hip"), :2]
        )
        to = out.camera.position_m[:2] - mid
        cos = (
            np.einsum("nj,nj->n", fwd, to)
            / np.linalg.norm(fwd, axis=1)
            / np.linalg.norm(to, axis=1)
        )
        swapped = (out.swap[true] & 1) > 0
        front.append(swapped[cos > 0.5])
        back.append(swapped[cos < -0.5])
    f, b = np.concatenate(front).mean(), np.concatenate(back).mean()
    assert b > 2.5 * f


def test_snapping_moves_keypoints_onto_the_neighbour() -> None:
    sc = make(
        people=4, device__snap_prob=0.3, device__snap_radius=0.5, device__kp2d_sigma_scale=0.2
    )
    lay = get_layout("body12")
    hips = [lay.index("left_hip"), lay.index("right_hip")]
    snapped = eligible = 0
    dist_other = []
    for out in sc.outputs:
        cam = out.camera
        tt = out.schedule.true_time_s[out.frame]
        allp = np.stack([m.sample(tt).positions_m[:, : len(lay)] for m in sc.motions], axis=1)
        proj = cam.project(allp)  # (n, P, K)
        inview = cam.in_image(proj.uv) & (proj.depth > 0.5) & (proj.depth < 8.0)
        for i in np.flatnonzero(out.person >= 0):
            p = out.person[i]
            s_px = person_scale_px(
                cam.model.fx, np.array(sc.motions[p].stature_m), proj.depth[i, p, hips].mean()
            )
            d = np.linalg.norm(proj.uv[i] - proj.uv[i, p], axis=-1)  # (P, K)
            d[p] = np.inf
            d[~inview[i]] = np.inf
            near = d.min(axis=0) <= 0.5 * s_px
            reported = out.effects[i] != EFFECTS.index("m")
            eligible += int((near & reported).sum())
            is_n = out.effects[i] == EFFECTS.index("n")
            snapped += int(is_n.sum())
            assert not (is_n & ~near).any()  # only near keypoints snap
            for k in np.flatnonzero(is_n):
                q = int(np.argmin(d[:, k]))
                dist_other.append(np.linalg.norm(out.keypoints_m[i, k] - allp[i, q, k]))
    assert eligible > 300
    assert snapped / eligible == pytest.approx(0.3, abs=0.05)
    assert np.median(dist_other) < 0.1  # the keypoint now lies on the neighbour's


def test_missed_detections_at_the_configured_rate() -> None:
    sc = make(device__miss_prob=0.2, device__miss_burst_s=0.0)
    in_view = detected = 0
    for out in sc.outputs:
        in_view += int(out.in_view.sum())
        true = out.person >= 0
        detected += int(out.in_view[out.frame[true], out.person[true]].sum())
    assert in_view > 1500
    assert 1 - detected / in_view == pytest.approx(0.2, abs=0.03)
    burst = make(device__miss_prob=0.2, device__miss_burst_s=0.5)
    runs = []
    for out in burst.outputs:
        for p in range(3):
            det = np.zeros(out.in_view.shape[0], dtype=bool)
            det[out.frame[out.person == p]] = True
            miss = out.in_view[:, p] & ~det
            starts = (miss[1:] & ~miss[:-1]).sum()
            if starts:
                runs.append(miss[1:].sum() / starts)
    assert np.mean(runs) > 5  # episodes of several frames (0.5 s at 30 Hz = 15)


def test_ghosts_at_the_configured_rate_and_persistent() -> None:
    sc = make(device__ghost_rate=0.3, device__ghost_duration_s=0.0, seconds=15.0)
    frames = ghosts = 0
    for out in sc.outputs:
        frames += out.schedule.true_time_s.size
        g = out.person < 0
        ghosts += int(g.sum())
        assert np.all(out.effects[g] >= EFFECTS.index("m"))
        pts = out.keypoints_m[g]
        assert np.nanmax(np.abs(pts[..., :2])) < 3.0 and np.nanmin(pts[..., 2]) > -0.2
    assert ghosts / frames == pytest.approx(0.3, abs=0.05)
    lasting = make(device__ghost_rate=0.2, device__ghost_duration_s=1.0, seconds=15.0)
    steps = []
    for out in lasting.outputs:
        g = np.flatnonzero(out.person < 0)
        for a, b in itertools.pairwise(g):
            if out.frame[b] == out.frame[a] + 1:
                ca, cb = np.nanmean(out.keypoints_m[a], 0), np.nanmean(out.keypoints_m[b], 0)
                steps.append(np.linalg.norm(ca[:2] - cb[:2]))
    assert len(steps) > 50 and np.median(steps) < 0.1  # a ghost stays where it appeared
