"""Detection-level mistakes of a pose estimator: swaps, snapping, misses and ghosts.

These follow the error taxonomy of Ruggero Ronchi & Perona (ICCV 2017), who found that
beyond small *jitter* multi-person estimators make *inversions* (left/right confusion
within a person), *swaps* (a keypoint put on another person) and *misses*, plus false
detections. Here:

- **left/right swaps** of the whole skeleton, of the arms or of the legs, each a bursty
  process per camera and person (:func:`~cometh.sim.processes.bursty`, mean episode
  ``swap_burst_s``) whose probability is ``swap_*_prob`` on average over viewing
  directions and ``swap_back_factor`` times likelier from behind than from the front;
- **snapping**: a keypoint whose same-named keypoint of another person lies within
  ``snap_radius`` person scales in the image moves onto it with ``snap_prob``;
- **missed detections**: bursty with ``miss_prob`` (mean ``miss_burst_s``), besides the
  people too occluded to detect;
- **ghosts**: false skeletons that appear at a rate that keeps ``ghost_rate`` of them
  alive per frame on average, each lasting a geometric number of frames of mean
  ``ghost_duration_s`` at a fixed spot on the floor in the camera's view (like clutter
  mistaken for a person): a standing skeleton of random stature and heading, whole or
  only its upper or lower half, with 3 cm jitter, random missing keypoints and low
  confidences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cometh.layouts import get_layout
from cometh.sim.config import DeviceConfig, RoomConfig
from cometh.sim.processes import bursty
from cometh.sim.rig import SimCamera

__all__ = [
    "SWAP_KINDS",
    "Ghosts",
    "SwapPermutations",
    "draw_ghosts",
    "draw_swaps",
    "snap_partners",
    "swap_permutations",
    "view_factor",
]

FloatArray = NDArray[np.float64]
SWAP_KINDS = ("body", "arms", "legs")
_ARMS = ("elbow", "wrist", "hand")
_LEGS = ("knee", "ankle", "heel", "big_toe", "small_toe")
_LOWER = ("hip", "knee", "ankle", "heel", "toe")


@dataclass(frozen=True)
class SwapPermutations:
    """Keypoint permutations (K,) of each swap kind, in :data:`SWAP_KINDS` order."""

    perms: tuple[NDArray[np.intp], ...]


def swap_permutations(layout: str) -> SwapPermutations:
    """The left/right exchanges of a layout: whole body, arms, legs."""
    lay = get_layout(layout)
    out = []
    for parts in (None, _ARMS, _LEGS):
        perm = np.arange(len(lay))
        for k, name in enumerate(lay.keypoints):
            if not name.startswith("left_"):
                continue
            part = name[len("left_") :]
            other = "right_" + part
            if other in lay and (parts is None or part in parts):
                j = lay.index(other)
                perm[k], perm[j] = j, k
        out.append(perm)
    return SwapPermutations(tuple(out))


def view_factor(cos_front: FloatArray, back_factor: float) -> FloatArray:
    """Relative swap likelihood at ``cos_front`` (1: facing the camera, -1: back to it),
    normalised to mean 1 over uniformly distributed viewing directions."""
    raw = 1.0 + (back_factor - 1.0) * (1.0 - cos_front) / 2.0
    return raw / ((1.0 + back_factor) / 2.0)


def draw_swaps(
    dev: DeviceConfig, cos_front: FloatArray, rate_hz: float, rng: np.random.Generator
) -> NDArray[np.bool_]:
    """Swap episodes (F, P, 3) of the kinds :data:`SWAP_KINDS` for one camera."""
    factor = view_factor(np.nan_to_num(cos_front, nan=0.0), dev.swap_back_factor)
    frames = dev.swap_burst_s * rate_hz
    probs = (dev.swap_body_prob, dev.swap_arms_prob, dev.swap_legs_prob)
    return np.stack([bursty(rng, p * factor, frames, factor.shape) for p in probs], axis=-1)


def snap_partners(
    uv: FloatArray, usable: NDArray[np.bool_], scale_px: FloatArray, radius: float
) -> NDArray[np.intp]:
    """For each keypoint (F, P, K) the nearest other person whose same keypoint lies
    within ``radius * scale_px`` (F, P) in the image, or -1."""
    F, P, K = usable.shape
    if P < 2 or radius <= 0:
        return np.full((F, P, K), -1, dtype=np.intp)
    d = np.linalg.norm(uv[:, :, None] - uv[:, None, :], axis=-1)  # (F, P, P, K)
    ok = usable[:, :, None] & usable[:, None, :]
    ok &= ~np.eye(P, dtype=bool)[None, :, :, None]
    d = np.where(ok, d, np.inf)
    best = np.argmin(d, axis=2)
    dmin = np.take_along_axis(d, best[:, :, None], axis=2)[:, :, 0]
    return np.where(dmin <= radius * scale_px[..., None], best, -1).astype(np.intp)


@dataclass(frozen=True)
class Ghosts:
    """False detections of one camera.

    Attributes:
        frame: (n,) frame index of each ghost detection.
        keypoints_m: (n, K, 3) world positions (NaN missing).
        confidence: (n, K) scores (0 where missing).
    """

    frame: NDArray[np.intp]
    keypoints_m: FloatArray
    confidence: FloatArray


def draw_ghosts(
    camera: SimCamera,
    dev: DeviceConfig,
    n_frames: int,
    template: FloatArray,
    names: tuple[str, ...],
    room: RoomConfig,
    rng: np.random.Generator,
) -> Ghosts:
    """Ghost skeletons over ``n_frames`` frames.

    Args:
        template: (K, 3) keypoints of a neutral standing 1.75 m body, feet at z = 0,
            facing +x, centred on the origin.
    """
    K = len(names)
    life = max(1.0, dev.ghost_duration_s * camera.rate_hz)
    births = np.flatnonzero(rng.random(n_frames) < min(1.0, dev.ghost_rate / life))
    lower = np.array([any(p in n for p in _LOWER) for n in names])
    frames, kps, confs = [], [], []
    fwd = camera.R_world_camera[:2, 2]
    bearing0 = np.arctan2(fwd[1], fwd[0])
    half_fov = np.arctan(camera.model.width / 2 / camera.model.fx)
    half = np.array([room.width_m, room.depth_m]) / 2 - 0.2
    for f0 in births:
        n = min(int(rng.geometric(1.0 / life)), n_frames - int(f0))
        b = bearing0 + rng.uniform(-0.8, 0.8) * half_fov
        dist = rng.uniform(1.0, min(camera.model.max_depth_m, 5.0))
        xy = np.clip(camera.position_m[:2] + dist * np.array([np.cos(b), np.sin(b)]), -half, half)
        yaw, scale = rng.uniform(-np.pi, np.pi), rng.uniform(1.5, 1.9) / 1.75
        c, s = np.cos(yaw), np.sin(yaw)
        base = template * scale
        rotated = np.stack(
            [c * base[:, 0] - s * base[:, 1], s * base[:, 0] + c * base[:, 1], base[:, 2]], axis=1
        )
        base = rotated + np.array([xy[0], xy[1], 0.0])
        kind = rng.choice(3, p=[0.4, 0.3, 0.3])
        keep = np.ones(K, bool) if kind == 0 else (~lower if kind == 1 else lower)
        for f in range(int(f0), int(f0) + n):
            pts = base + 0.03 * rng.standard_normal((K, 3))
            ok = keep & (rng.random(K) >= 0.2)
            pts[~ok] = np.nan
            frames.append(f)
            kps.append(pts)
            confs.append(np.where(ok, rng.uniform(0.1, 0.5, K), 0.0))
    if not frames:
        return Ghosts(np.zeros(0, np.intp), np.zeros((0, K, 3)), np.zeros((0, K)))
    return Ghosts(np.array(frames, dtype=np.intp), np.array(kps), np.array(confs))
