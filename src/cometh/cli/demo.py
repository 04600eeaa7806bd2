"""``cometh demo``: the main job on an embedded default, needing no file.

Until the fuser lands this demonstrates the body model: it builds people of three
statures, poses them, measures forward kinematics and Jacobian speed, and recovers
their stature from noisy, incomplete keypoints.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from cometh.model import BodyModel, estimate_height


def register(sub: Any) -> None:
    p = sub.add_parser("demo", help="run the main job on an embedded default", description=__doc__)
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    rng = np.random.default_rng(args.seed)
    print("cometh body model: 49 DOFs, 24 segments (Pinocchio)")
    print(f"{'stature':>8} {'pelvis z':>9} {'FK+J 12 kp':>11} {'height from noisy kp':>21}")
    for height in (1.55, 1.75, 1.95):
        body = BodyModel(height)
        ls = body.landmark_set("body12")
        q = body.neutral()
        n = 300
        t0 = time.perf_counter()
        for _ in range(n):
            body.fk(q, ls, jacobians=True)
        us = (time.perf_counter() - t0) / n * 1e6
        frames = []
        for _ in range(60):  # random everyday poses, 2 cm noise, 30 % of keypoints missing
            angles = {
                "hip_flexion_l": rng.uniform(-0.3, 1.2),
                "knee_flexion_l": rng.uniform(0, 1.5),
                "elbow_flexion_r": rng.uniform(0, 2.0),
                "shoulder_flexion_l": rng.uniform(0, 2.0),
            }
            kp = body.landmarks(body.configuration(yaw_rad=rng.uniform(-3, 3), angles=angles), ls)
            kp += rng.normal(scale=0.02, size=kp.shape)
            kp[rng.random(len(kp)) < 0.3] = np.nan
            frames.append(kp)
        est = estimate_height(np.array(frames), "body12")
        print(f"{height:8.2f} {q[2]:9.3f} {us:9.1f}us {est.height_m:14.3f} m "
              f"({len(est.used)} bones)")  # fmt: skip
    print("next: `cometh model info`, `cometh model pose --layout coco17`, `make test`")
    return 0
