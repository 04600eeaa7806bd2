"""Keypoint-level errors of an edge device: 2D noise, depth reading, depth noise, confidence.

**2D keypoints.** The pose estimator's error on a keypoint is Gaussian in pixels with SD

    sigma_px = max(kp2d_sigma_min_px, kp2d_sigma_scale * kappa_k * s_px) * f_state * f_person

where ``kappa_k`` is the COCO per-keypoint sigma (Lin et al. 2014: the SD of human
annotators relative to object scale; shoulders 0.079, elbows 0.072, wrists 0.062, hips
0.107, knees 0.087, ankles 0.089), ``s_px = 0.45 f H / z`` approximates the COCO object
scale ``sqrt(area)`` of a standing person of stature ``H`` at depth ``z``, ``f_state`` is
1, ``partial_sigma_factor`` or ``occluded_sigma_factor`` by visibility and ``f_person`` a
per-person log-normal factor. Relative to the person's scale, so the 3D lateral error
is about the same at every distance (as for real estimators). The unit-variance noise is
a first-order autoregressive process over a device's frames, correlation
``exp(-dt / kp2d_noise_tau_s)``: consecutive images give similar errors.

**Depth.** The device reads the depth map at its (noisy) 2D keypoint, as in the paper's
pipeline (section 4.3): with ``surface_depth`` the value is the body surface seen at that
pixel (:mod:`cometh.sim.occlusion`), so it is biased toward the camera by the limb's
radius and, for hidden keypoints, takes the occluder's depth; pixels that fall off the
silhouette by more than ``depth_patch_px`` read the background (floor, walls), and on a
band of ``flying_edge_band_px`` along silhouette edges the depth is, with probability
``flying_pixel_prob``, a mix ``z + u (z_behind - z)``, ``u ~ U(0.5, 1)`` of the surface
and what lies behind it (time-of-flight mixed pixels; Wasenmüller & Stricker 2016).
Then sensor noise of SD ``a + b z^2`` (camera model, times ``depth_noise_scale`` and the
person factor) is added; depths outside the model's range or field of view are invalid.

**Confidence.** Scores mimic an estimator's heat-map peaks: about 0.85 visible, 0.6
partly occluded, 0.3 hidden (SD 0.1), clipped to [0.01, 1].
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from cometh.sim.occlusion import HIDDEN, PARTIAL, SurfaceQuery

__all__ = [
    "COCO_SIGMAS",
    "DepthReading",
    "confidence",
    "keypoint_sigmas",
    "person_scale_px",
    "read_depth",
]

FloatArray = NDArray[np.float64]

COCO_SIGMAS: Mapping[str, float] = MappingProxyType(
    {
        "nose": 0.026,
        "left_eye": 0.025,
        "right_eye": 0.025,
        "left_ear": 0.035,
        "right_ear": 0.035,
        "left_shoulder": 0.079,
        "right_shoulder": 0.079,
        "left_elbow": 0.072,
        "right_elbow": 0.072,
        "left_wrist": 0.062,
        "right_wrist": 0.062,
        "left_hip": 0.107,
        "right_hip": 0.107,
        "left_knee": 0.087,
        "right_knee": 0.087,
        "left_ankle": 0.089,
        "right_ankle": 0.089,
    }
)
"""COCO keypoint-evaluation sigmas (Lin et al. 2014; cocoapi ``sigmas``)."""

_OTHER_SIGMAS: Mapping[str, float] = MappingProxyType(
    {"neck": 0.079, "mid_hip": 0.107, "spine": 0.107, "head": 0.035, "head_top": 0.035}
)
_FEET_SIGMA = 0.089  # COCO-WholeBody foot sigmas are 0.066-0.094 (Jin et al. 2020)
_SCALE_FRACTION = 0.45  # sqrt(silhouette area) / stature of a standing person (estimate)
_CONF_MEAN = (0.85, 0.6, 0.3)  # visible, partly occluded, hidden


def keypoint_sigmas(names: tuple[str, ...]) -> FloatArray:
    """Per-keypoint COCO-style sigma (K,) for layout keypoint names."""
    return np.array([COCO_SIGMAS.get(n, _OTHER_SIGMAS.get(n, _FEET_SIGMA)) for n in names])


def person_scale_px(focal_px: float, stature_m: FloatArray, depth_m: FloatArray) -> FloatArray:
    """COCO-like object scale ``sqrt(area)`` in pixels of a person at ``depth_m``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return _SCALE_FRACTION * focal_px * stature_m / depth_m


def confidence(state: NDArray[np.int8], rng: np.random.Generator) -> FloatArray:
    """Estimator confidences for keypoints in visibility ``state`` (any shape)."""
    noise = 0.1 * rng.standard_normal(state.shape)
    return np.clip(np.array(_CONF_MEAN)[state] + noise, 0.01, 1.0)


@dataclass(frozen=True)
class DepthReading:
    """Depth read at the estimator's 2D keypoints (arrays of the query shape).

    Attributes:
        depth_m: the value before sensor noise (m).
        background: the value came from the room, not a body (off the silhouette).
        flying: the value is a flying (mixed) pixel.
        person: whose surface was read (-1 for the background).
    """

    depth_m: FloatArray
    background: NDArray[np.bool_]
    flying: NDArray[np.bool_]
    person: NDArray[np.intp]


def read_depth(
    surf: SurfaceQuery,
    background_m: FloatArray,
    patch_px: float,
    band_px: float,
    flying_prob: float,
    u_fly: FloatArray,
    u_mix: FloatArray,
) -> DepthReading:
    """Read the depth map at pixels queried in ``surf``.

    Args:
        surf: z-buffer answers at the estimator's pixels (F, Q).
        background_m: (F, Q) room depth at the same pixels.
        patch_px: uncovered pixels this close to a silhouette read its rim depth.
        band_px: width of the mixed-pixel band along silhouette edges.
        flying_prob: probability that a pixel in the band is a flying pixel.
        u_fly, u_mix: (F, Q) uniform draws (flying or not, mixing fraction).
    """
    covered = np.isfinite(surf.z_front)
    near = ~covered & (surf.out_gap_px <= patch_px)
    depth = np.where(covered, surf.z_front, np.where(near, surf.out_z, background_m))
    person = np.where(covered, surf.front_person, np.where(near, surf.out_person, -1))
    background = ~covered & ~near
    edge_in = covered & (surf.front_edge_px < band_px) & ~surf.same_depth_cover
    edge_out = near & (surf.out_gap_px < band_px)
    behind = np.where(edge_in & np.isfinite(surf.z_behind), surf.z_behind, background_m)
    flying = (edge_in | edge_out) & (u_fly < flying_prob)
    mix = 0.5 + 0.5 * u_mix
    depth = np.where(flying, depth + mix * (behind - depth), depth)
    return DepthReading(depth, background, flying, np.asarray(person, dtype=np.intp))


def state_sigma_factor(state: NDArray[np.int8], partial: float, hidden: float) -> FloatArray:
    """The 2D noise factor of each visibility state (any shape)."""
    return np.where(state == HIDDEN, hidden, np.where(state == PARTIAL, partial, 1.0))
