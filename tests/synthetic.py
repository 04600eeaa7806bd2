"""A tiny deterministic stream of people walking past cameras, for fuser unit tests
(the simulator, ``cometh.sim``, is the full-fidelity source)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cometh.io import Detection, Device, Message, Rig
from cometh.model import BodyModel


@dataclass
class Stream:
    messages: list[Message]
    truth: list[list[np.ndarray]]  # per tick, per person: (12, 3)
    rig: Rig
    ticks: list[float]


def walking_pose(body: BodyModel, t: float, i: int) -> np.ndarray:
    heading = 0.4 * i
    start = np.array([-1.2 + 0.3 * i, -1.2 + 1.1 * i])
    velocity = 0.5 * np.array([np.cos(heading), np.sin(heading)])
    return walking_pose_at(body, t, i, start + t * velocity, velocity)


def walking_pose_at(
    body: BodyModel, t: float, i: int, xy_m: np.ndarray, velocity_mps: np.ndarray
) -> np.ndarray:
    """The body12 keypoints (12, 3) of ``body`` walking at ``xy_m`` (2,), facing along
    ``velocity_mps`` (2,) (or +x when still), gait phase from ``t`` and ``i``."""
    ph = 2 * np.pi * 0.9 * t + i
    ang = {
        "hip_flexion_l": 0.4 * np.sin(ph),
        "hip_flexion_r": -0.4 * np.sin(ph),
        "knee_flexion_l": 0.35 + 0.3 * np.sin(ph + 1),
        "knee_flexion_r": 0.35 - 0.3 * np.sin(ph + 1),
        "shoulder_flexion_l": -0.3 * np.sin(ph),
        "shoulder_flexion_r": 0.3 * np.sin(ph),
        "elbow_flexion_l": 0.4,
        "elbow_flexion_r": 0.4,
    }
    v = np.asarray(velocity_mps, dtype=float)
    heading = float(np.arctan2(v[1], v[0])) if np.hypot(*v) > 1e-9 else 0.0
    return body.keypoints(body.configuration(position_m=[*xy_m, 0.53 * body.height_m],
                                             yaw_rad=heading, angles=ang), "body12")  # fmt: skip


def make_stream(
    people: int = 2, cameras: int = 3, seconds: float = 4.0, noise_m: float = 0.02,
    dropout: float = 0.1, seed: int = 0, rate_hz: float = 30.0,
) -> Stream:  # fmt: skip
    rng = np.random.default_rng(seed)
    bodies = [BodyModel(h) for h in np.linspace(1.6, 1.9, people)]
    angles = np.linspace(0, 2 * np.pi, cameras, endpoint=False)
    devices = tuple(
        Device(f"cam{c}", np.array([3.5 * np.cos(a), 3.5 * np.sin(a), 2.2]), np.eye(3), rate_hz)
        for c, a in enumerate(angles)
    )
    msgs, truth, ticks = [], [], []
    for k in range(int(seconds * rate_hz)):
        t = k / rate_hz
        poses = [walking_pose(b, t, i) for i, b in enumerate(bodies)]
        truth.append(poses)
        ticks.append(t)
        for c in range(cameras):
            dets = []
            for p in poses:
                kp = p + rng.normal(scale=noise_m, size=p.shape)
                kp[rng.random(len(kp)) < dropout] = np.nan
                dets.append(Detection(kp, np.full(len(kp), 0.9)))
            msgs.append(Message(f"cam{c}", t - 0.004 * c, "body12", dets))
    return Stream(msgs, truth, Rig(devices), ticks)
