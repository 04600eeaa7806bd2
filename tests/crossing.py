"""Constructed identity scenes for fuser tests: people on straight walks who pass close,
cross, or leave the cameras' view and come back, seen by cameras with plain noise.

Unlike the simulator (:mod:`cometh.sim`), the paths are given exactly, so a test can
place an encounter at a known time and distance and check the ids around it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cometh.fusion.swap import swap_permutations
from cometh.io import Detection, Device, Message, Rig
from cometh.model import BodyModel
from synthetic import walking_pose_at


@dataclass(frozen=True)
class Walker:
    """A person walking from ``start_xy`` at ``velocity_xy`` (m, m/s), present while
    ``present(t)``: between ``enter_s`` and ``leave_s`` and outside every ``away`` span."""

    height_m: float
    start_xy: tuple[float, float]
    velocity_xy: tuple[float, float]
    enter_s: float = 0.0
    leave_s: float = float("inf")
    away: tuple[tuple[float, float], ...] = ()

    def present(self, t: float) -> bool:
        return self.enter_s <= t < self.leave_s and not any(a <= t < b for a, b in self.away)

    def xy(self, t: float) -> NDArray[np.float64]:
        return np.asarray(self.start_xy) + t * np.asarray(self.velocity_xy)


@dataclass
class IdentityScene:
    messages: list[Message]
    truth: list[dict[int, NDArray[np.float64]]]  # per tick: person -> (12, 3)
    rig: Rig
    ticks: list[float]


def make_scene(
    walkers: list[Walker],
    cameras: int = 3,
    seconds: float = 6.0,
    rate_hz: float = 30.0,
    noise_m: float = 0.02,
    offset_m: float = 0.03,
    missing: float = 0.1,
    swap_prob: float = 0.0,
    seed: int = 0,
) -> IdentityScene:
    """Messages of ``cameras`` devices (a ring of radius 4 m, 2.3 m up) seeing every
    present walker: each detection is the truth plus per-keypoint noise (SD ``noise_m``),
    a whole-detection offset (SD ``offset_m``), keypoints missing with probability
    ``missing`` and the whole skeleton left/right swapped with probability
    ``swap_prob``; detections come in a random order."""
    rng = np.random.default_rng(seed)
    bodies = [BodyModel(w.height_m) for w in walkers]
    swap = swap_permutations("body12")["full"]
    angles = np.linspace(0, 2 * np.pi, cameras, endpoint=False) + 0.3
    devices = tuple(
        Device(f"cam{c}", np.array([4 * np.cos(a), 4 * np.sin(a), 2.3]), np.eye(3), rate_hz)
        for c, a in enumerate(angles)
    )
    msgs, truth, ticks = [], [], []
    for k in range(int(seconds * rate_hz)):
        t = k / rate_hz
        poses = {
            i: walking_pose_at(b, t, i, w.xy(t), np.asarray(w.velocity_xy))
            for i, (b, w) in enumerate(zip(bodies, walkers, strict=True))
            if w.present(t)
        }
        truth.append(poses)
        ticks.append(t)
        for c in range(cameras):
            dets = []
            for p in poses.values():
                kp = (
                    p + rng.normal(scale=noise_m, size=p.shape) + rng.normal(scale=offset_m, size=3)
                )
                kp[rng.random(len(kp)) < missing] = np.nan
                if rng.random() < swap_prob:
                    kp = kp[swap]
                dets.append(Detection(kp, np.full(len(kp), 0.9)))
            order = rng.permutation(len(dets))
            msgs.append(Message(f"cam{c}", t - 0.004 * c, "body12", [dets[o] for o in order]))
    return IdentityScene(msgs, truth, Rig(devices), ticks)
