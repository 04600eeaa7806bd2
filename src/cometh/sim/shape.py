"""The body's volume for occlusion and surface depth: capsules between landmarks.

Each person is a set of capsules (a segment between two landmarks with a radius):
head, a central and two lateral torso capsules, upper arms, forearms, hands, thighs,
shanks and feet. Radii are fractions of stature times a per-person girth factor
(*build*); a 1.75 m person of build 1 has a 0.11 m torso, 0.045 m upper arms,
0.074 m thighs (rounded anthropometric girths, estimate). Capsules name their
landmarks, with alternatives, so a motion-capture skeleton with other joints (e.g.
H36M's ``LFoot`` instead of heel and toe) still gets a body.

All people of a scene share one landmark list (:func:`landmark_names`): the layout's
keypoints and every capsule end. A person lacking a landmark leaves it NaN and the
capsules that need it are disabled.
"""

from __future__ import annotations

from collections.abc import Set
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cometh.layouts import get_layout

__all__ = ["CAPSULES", "BodyShape", "CapsuleSpec", "body_shape", "landmark_names"]


@dataclass(frozen=True)
class CapsuleSpec:
    """A capsule between landmark pairs (first available alternative), radius / stature."""

    name: str
    ends: tuple[tuple[str, str], ...]
    radius: float


def _lr(name: str, ends: tuple[tuple[str, str], ...], radius: float) -> list[CapsuleSpec]:
    out = []
    for side in ("left", "right"):
        sided = tuple((f"{side}_{a}", f"{side}_{b}") for a, b in ends)
        out.append(CapsuleSpec(f"{side}_{name}", sided, radius))
    return out


CAPSULES: tuple[CapsuleSpec, ...] = (
    CapsuleSpec("head", (("neck", "head_top"), ("neck", "head")), 0.05),
    CapsuleSpec("torso", (("mid_hip", "neck"),), 0.063),
    *_lr("flank", (("hip", "shoulder"),), 0.04),
    *_lr("upper_arm", (("shoulder", "elbow"),), 0.026),
    *_lr("forearm", (("elbow", "wrist"),), 0.02),
    *_lr("hand", (("wrist", "hand"),), 0.017),
    *_lr("thigh", (("hip", "knee"),), 0.042),
    *_lr("shank", (("knee", "ankle"),), 0.028),
    *_lr("foot", (("heel", "big_toe"), ("ankle", "foot")), 0.02),
)
"""The capsules of a body (radius as a fraction of stature, build 1)."""

SURFACE_KEYPOINT_RADIUS = 0.012
"""Own radius (fraction of stature) of keypoints on no capsule end (face points)."""


def landmark_names(layout: str) -> tuple[str, ...]:
    """The shared landmark list: the layout's keypoints, then every capsule end."""
    names = list(get_layout(layout).keypoints)
    for spec in CAPSULES:
        for pair in spec.ends:
            for n in pair:
                if n not in names:
                    names.append(n)
    return tuple(names)


@dataclass(frozen=True)
class BodyShape:
    """One person's capsules over the shared landmark list.

    Attributes:
        ends: (C, 2) landmark indices of each capsule (any valid pair when disabled).
        radius_m: (C,) capsule radii; 0 for a disabled capsule.
        keypoint_radius_m: (K,) the radius of each layout keypoint's own limb surface: the
            largest capsule ending at it (a surface point radius otherwise).
    """

    ends: NDArray[np.intp]
    radius_m: NDArray[np.float64]
    keypoint_radius_m: NDArray[np.float64]


def body_shape(
    names: tuple[str, ...], available: Set[str], stature_m: float, build: float, layout: str
) -> BodyShape:
    """The capsules of a person who has the landmarks ``available`` among ``names``."""
    index = {n: i for i, n in enumerate(names)}
    ends = np.zeros((len(CAPSULES), 2), dtype=np.intp)
    radius = np.zeros(len(CAPSULES))
    for c, spec in enumerate(CAPSULES):
        for a, b in spec.ends:
            if a in available and b in available:
                ends[c] = (index[a], index[b])
                radius[c] = spec.radius * stature_m * build
                break
    keypoints = get_layout(layout).keypoints
    kp_r = np.full(len(keypoints), SURFACE_KEYPOINT_RADIUS * stature_m * build)
    for k, n in enumerate(keypoints):
        i = index[n]
        touching = radius[(ends[:, 0] == i) | (ends[:, 1] == i)]
        touching = touching[touching > 0]
        if touching.size:
            kp_r[k] = touching.max()
    return BodyShape(ends, radius, kp_r)
