"""One edge device end to end: what its pose estimator and depth back-projection output.

For every captured frame of a camera (its :class:`~cometh.sim.clock.Schedule`) and every
person, :func:`render_device` goes through the pipeline of an RGB-D edge node:

1. project the true landmarks with the camera's *true* pose; a keypoint can be detected
   if it is in the image, in the depth field of view and range;
2. visibility of each keypoint against every body's capsules (:mod:`~cometh.sim.occlusion`);
3. keypoints the estimator drops (by visibility), 2D noise (:mod:`~cometh.sim.noise`),
   snapping onto a neighbour and left/right swaps (:mod:`~cometh.sim.confusions`);
4. depth read at the 2D keypoint (surface, background, flying pixels) plus sensor noise;
5. back-projection with the camera's *nominal* (calibrated) pose;
6. detection-level decisions: too occluded or missed people are not reported,
   detections with fewer than ``min_keypoints`` valid keypoints are not sent;
   ghosts are added;
7. with ``descriptor_dim`` > 0, each detection gets an appearance descriptor, the
   person's clothing histogram seen with noise that grows with the unseen fraction of
   its keypoints, and each ghost a random one (:mod:`~cometh.sim.appearance`).

Each effect draws from its own stream ``("device", index, effect)``. Every keypoint of
every detection gets an *effect code* (:data:`EFFECTS`) for the evaluation labels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from cometh.layouts import get_layout
from cometh.sim.appearance import observe_appearance, person_appearance, random_appearance
from cometh.sim.clock import Schedule
from cometh.sim.config import DeviceConfig, RoomConfig
from cometh.sim.confusions import draw_ghosts, draw_swaps, snap_partners, swap_permutations
from cometh.sim.motion import PoseSamples
from cometh.sim.noise import (
    confidence,
    keypoint_sigmas,
    person_scale_px,
    read_depth,
    state_sigma_factor,
)
from cometh.sim.occlusion import (
    HIDDEN,
    PARTIAL,
    keypoint_visibility,
    project_capsules,
    query_surfaces,
)
from cometh.sim.processes import bursty, rng_for
from cometh.sim.rig import SimCamera, background_depth
from cometh.sim.shape import BodyShape

__all__ = ["EFFECTS", "DeviceOutput", "render_device"]

FloatArray = NDArray[np.float64]

EFFECTS = ".pofbnmhg"
"""Effect code characters by value: ``.`` clean, ``p`` partly occluded (larger noise),
``o`` hidden but reported (depth at its pixel, usually the occluder's), ``f`` flying
pixel (mixed depth at a silhouette edge), ``b`` background depth (pixel off the body),
``n`` snapped onto another person's keypoint, ``m`` missing (out of view or range,
dropped by the estimator, invalid depth), ``h`` missing because hidden, ``g`` a ghost's
keypoint. When several apply, the first of ``h m n f b o p`` wins."""
_OK, _PART, _OCC, _FLY, _BG, _SNAP, _MISS, _HMISS, _GHOST = range(9)
_CHUNK = 256


@dataclass(frozen=True)
class DeviceOutput:
    """Everything one device produced.

    Attributes:
        camera: the camera; schedule: its frames (F).
        frame: (n,) frame index of each detection, increasing.
        person: (n,) true person index, -1 for a ghost.
        keypoints_m: (n, K, 3) reported world positions (NaN missing), layout order.
        confidence: (n, K) scores (0 where missing).
        swap: (n,) bit mask of swaps (1 body, 2 arms, 4 legs).
        effects: (n, K) effect codes (indices into :data:`EFFECTS`).
        in_view: (F, P) whether each person could be seen (present, at least
            ``min_keypoints`` keypoints in the image and depth range), occlusion aside.
        descriptors: (n, D) appearance descriptors (histograms summing to 1), D =
            ``descriptor_dim``; (n, 0) when off.
    """

    camera: SimCamera
    schedule: Schedule
    frame: NDArray[np.intp]
    person: NDArray[np.intp]
    keypoints_m: FloatArray
    confidence: FloatArray
    swap: NDArray[np.uint8]
    effects: NDArray[np.uint8]
    in_view: NDArray[np.bool_]
    descriptors: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))


def _facing_cos(samples: list[PoseSamples], names: tuple[str, ...], cam: SimCamera) -> FloatArray:
    """cos of the angle between each person's facing and the direction to the camera (F, P)."""
    li, ri = names.index("left_hip"), names.index("right_hip")
    out = []
    for s in samples:
        lr = s.positions_m[:, li, :2] - s.positions_m[:, ri, :2]
        fwd = np.stack([lr[:, 1], -lr[:, 0]], axis=-1)
        to = cam.position_m[:2] - 0.5 * (s.positions_m[:, li, :2] + s.positions_m[:, ri, :2])
        with np.errstate(invalid="ignore", divide="ignore"):
            c = np.einsum("tj,tj->t", fwd, to) / (
                np.linalg.norm(fwd, axis=1) * np.linalg.norm(to, axis=1)
            )
        out.append(c)
    return np.stack(out, axis=1)


@np.errstate(invalid="ignore", divide="ignore")  # NaN landmarks of absent people propagate
def render_device(
    camera: SimCamera,
    dev: DeviceConfig,
    sched: Schedule,
    samples: list[PoseSamples],
    shapes: list[BodyShape],
    statures_m: FloatArray,
    person_factor: FloatArray,
    layout: str,
    room: RoomConfig,
    ghost_template: FloatArray,
    seed: int,
) -> DeviceOutput:
    """Simulate one device over its schedule.

    Args:
        camera: the camera (true and nominal pose).
        dev: its effective device configuration.
        sched: its capture schedule (F frames).
        samples: per person, the landmarks at ``sched.true_time_s`` (shared name list,
            layout keypoints first).
        shapes: per person, the body capsules.
        statures_m: (P,) statures; person_factor: (P,) per-person noise factors.
        layout: keypoint layout of the detections.
        room: the room (background depth, ghost placement).
        ghost_template: (K, 3) neutral keypoints for ghosts.
        seed: scene seed.
    """
    names = samples[0].names
    lay = get_layout(layout)
    K, P, F = len(lay), len(samples), sched.true_time_s.size
    idx = camera.index
    streams = {
        k: rng_for(seed, "device", idx, k)
        for k in (
            "miss",
            "swap",
            "ghost",
            "drop_kp",
            "noise2d",
            "snap",
            "flying",
            "depth",
            "confidence",
        )
    }
    rate = camera.rate_hz
    miss = bursty(streams["miss"], dev.miss_prob, dev.miss_burst_s * rate, (F, P))
    swaps = draw_swaps(dev, _facing_cos(samples, names, camera), rate, streams["swap"])
    perms = swap_permutations(layout).perms
    kappa = keypoint_sigmas(lay.keypoints)
    ends = np.stack([s.ends for s in shapes])
    radii = np.stack([s.radius_m for s in shapes])
    kp_r = np.stack([s.keypoint_radius_m for s in shapes])
    pel = [names.index("left_hip"), names.index("right_hip")]
    m, fx = camera.model, camera.model.fx
    zmax = m.limit_depth_m if dev.report_beyond_range else m.max_depth_m
    det: dict[str, list[NDArray[np.generic]]] = {k: [] for k in ("f", "p", "x", "c", "s", "e", "u")}
    in_view_all = np.zeros((F, P), dtype=bool)
    ar_state = np.zeros((P, K, 2))  # the 2D noise of the previous frame
    t_prev = 0.0
    for a in range(0, F, _CHUNK):
        b = min(F, a + _CHUNK)
        n = b - a
        X = np.stack([s.positions_m[a:b] for s in samples], axis=1)  # (n, P, L, 3)
        present = np.stack([s.present[a:b] for s in samples], axis=1)
        proj = camera.project(X)
        uv, z = proj.uv, proj.depth
        caps = project_capsules(uv, z, present, ends, radii, fx)
        uvk, zk = uv[:, :, :K], z[:, :, :K]
        inview = (
            present[..., None]
            & np.isfinite(zk)
            & camera.in_image(uvk)
            & camera.in_depth_fov(uvk)
            & (zk >= m.min_depth_m)
            & (zk <= zmax)
        )
        person_in_view = inview.sum(-1) >= dev.min_keypoints
        in_view_all[a:b] = person_in_view
        if dev.occlusion:
            state = keypoint_visibility(caps, uvk, zk, kp_r, dev.occlusion_margin_m, fx).state
        else:
            state = np.zeros((n, P, K), dtype=np.int8)
        scale = person_scale_px(fx, statures_m[None], z[:, :, pel].mean(axis=-1))
        sigma = np.maximum(dev.kp2d_sigma_min_px, dev.kp2d_sigma_scale * kappa * scale[..., None])
        sigma = sigma * person_factor[None, :, None]
        sigma2 = sigma * state_sigma_factor(
            state, dev.partial_sigma_factor, dev.occluded_sigma_factor
        )
        u = streams["drop_kp"].random((n, P, K))
        drop_p = np.where(
            state == HIDDEN,
            dev.occluded_missing_prob,
            np.where(state == PARTIAL, dev.partial_missing_prob, dev.visible_missing_prob),
        )
        missing = ~inview | (u < drop_p)
        hid_drop = inview & (state == HIDDEN) & (u < drop_p)
        noise = streams["noise2d"].standard_normal((n, P, K, 2))
        if dev.kp2d_noise_tau_s > 0:  # AR(1) over frames, unit stationary variance
            t_chunk = sched.true_time_s[a:b]
            dts = np.diff(
                np.concatenate([[t_chunk[0] - 1.0 / rate if a == 0 else t_prev], t_chunk])
            )
            rho = np.exp(-dts / dev.kp2d_noise_tau_s)
            for i in range(n):
                if a + i > 0:
                    noise[i] = rho[i] * ar_state + np.sqrt(1.0 - rho[i] ** 2) * noise[i]
                ar_state = noise[i]
            t_prev = float(t_chunk[-1])
        uvn = uvk + sigma2[..., None] * noise
        zsrc = zk.copy()
        partner = snap_partners(uvk, inview, scale, dev.snap_radius)
        snapped = (streams["snap"].random((n, P, K)) < dev.snap_prob) & (partner >= 0) & ~missing
        if snapped.any():
            fi, pi, ki = np.nonzero(snapped)
            qi = partner[fi, pi, ki]
            uvn[fi, pi, ki] = uvk[fi, qi, ki] + sigma[fi, qi, ki][:, None] * noise[fi, pi, ki]
            zsrc[fi, pi, ki] = zk[fi, qi, ki]
        sw = swaps[a:b]
        for j, perm in enumerate(perms):
            mask = sw[:, :, j]
            if not mask.any():
                continue
            uvn = np.where(mask[..., None, None], uvn[:, :, perm], uvn)
            missing, state, snapped, zsrc, hid_drop = (
                np.where(mask[..., None], arr[:, :, perm], arr)
                for arr in (missing, state, snapped, zsrc, hid_drop)
            )
        u_fly = streams["flying"].random((n, P * K))
        u_mix = streams["flying"].random((n, P * K))
        flying = background = np.zeros((n, P, K), dtype=bool)
        if dev.surface_depth:
            reach = max(dev.depth_patch_px, dev.flying_edge_band_px) + 1.0
            surf = query_surfaces(caps, uvn.reshape(n, P * K, 2), reach_px=reach)
            bg = background_depth(camera, uvn.reshape(n, P * K, 2), room)
            rd = read_depth(
                surf,
                bg,
                dev.depth_patch_px,
                dev.flying_edge_band_px,
                dev.flying_pixel_prob,
                u_fly,
                u_mix,
            )
            depth = rd.depth_m.reshape(n, P, K)
            flying = rd.flying.reshape(n, P, K)
            background = rd.background.reshape(n, P, K) & ~flying
        else:
            depth = zsrc
        dn = streams["depth"].standard_normal((n, P, K))
        zmeas = (
            depth + m.depth_sigma(depth) * dev.depth_noise_scale * person_factor[None, :, None] * dn
        )
        valid = (
            ~missing
            & camera.in_image(uvn)
            & camera.in_depth_fov(uvn)
            & np.isfinite(zmeas)
            & (zmeas >= m.min_depth_m)
            & (zmeas <= zmax)
        )
        world = camera.backproject(uvn, zmeas)
        world[~valid] = np.nan
        conf = np.where(valid, confidence(state, streams["confidence"]), 0.0)
        eff = np.full((n, P, K), _OK, dtype=np.uint8)
        eff[state == PARTIAL] = _PART
        eff[state == HIDDEN] = _OCC
        eff[background] = _BG
        eff[flying] = _FLY
        eff[snapped] = _SNAP
        eff[~valid] = _MISS
        eff[hid_drop] = _HMISS
        visible_frac = (inview & (state != HIDDEN)).sum(-1) / K
        detected = (
            person_in_view
            & ~miss[a:b]
            & (visible_frac >= dev.min_visible_fraction)
            & (valid.sum(-1) >= dev.min_keypoints)
        )
        fi, pi = np.nonzero(detected)
        det["f"].append(fi + a)
        det["p"].append(pi)
        det["x"].append(world[fi, pi])
        det["c"].append(conf[fi, pi])
        det["s"].append((sw[fi, pi] * np.array([1, 2, 4])).sum(-1).astype(np.uint8))
        det["e"].append(eff[fi, pi])
        det["u"].append(1.0 - visible_frac[fi, pi])
    ghosts = draw_ghosts(camera, dev, F, ghost_template, lay.keypoints, room, streams["ghost"])
    det["f"].append(ghosts.frame)
    det["p"].append(np.full(ghosts.frame.size, -1, dtype=np.intp))
    det["x"].append(ghosts.keypoints_m)
    det["c"].append(ghosts.confidence)
    det["s"].append(np.zeros(ghosts.frame.size, dtype=np.uint8))
    det["e"].append(np.where(np.isnan(ghosts.keypoints_m[..., 0]), _MISS, _GHOST).astype(np.uint8))
    frame = np.concatenate(det["f"]).astype(np.intp)
    kps = np.concatenate(det["x"]).reshape(-1, K, 3).astype(float, copy=False)
    # Order within a frame: left to right in the image (as estimators list people).
    u_img = camera.project(kps).uv[..., 0]
    ok = np.isfinite(u_img)
    u_mean = np.where(ok, u_img, 0.0).sum(axis=1) / np.maximum(ok.sum(axis=1), 1)
    order = np.lexsort((u_mean, frame))
    person = np.concatenate(det["p"]).astype(np.intp)
    desc = _descriptors(dev, seed, idx, P, person, np.concatenate(det["u"]))
    return DeviceOutput(
        camera,
        sched,
        frame[order],
        person[order],
        kps[order],
        np.concatenate(det["c"]).reshape(-1, K).astype(float, copy=False)[order],
        np.concatenate(det["s"]).astype(np.uint8, copy=False)[order],
        np.concatenate(det["e"]).reshape(-1, K).astype(np.uint8)[order],
        in_view_all,
        desc[order],
    )


def _descriptors(
    dev: DeviceConfig,
    seed: int,
    index: int,
    n_people: int,
    person: NDArray[np.intp],
    unseen: FloatArray,
) -> FloatArray:
    """(n, D) descriptors of the detections (true people first, in ``unseen`` order, then
    ghosts, ``person`` -1), from their own streams; (n, 0) when ``descriptor_dim`` is 0."""
    dim = dev.descriptor_dim
    if dim == 0:
        return np.zeros((person.size, 0))
    n_true = unseen.size
    bases = np.stack([person_appearance(seed, i, dim) for i in range(n_people)])
    out = np.empty((person.size, dim))
    out[:n_true] = observe_appearance(
        bases[person[:n_true]],
        unseen,
        dev.descriptor_noise_sd,
        dev.descriptor_occlusion_factor,
        rng_for(seed, "device", index, "appearance"),
    )
    ghost_rng = rng_for(seed, "device", index, "ghost_appearance")
    out[n_true:] = random_appearance(ghost_rng, person.size - n_true, dim)
    return out
